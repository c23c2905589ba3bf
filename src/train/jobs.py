"""One training from settings to its output folder: what a DVC stage and a sweep job both run.

The folder gets, in one atomic step, the weights (model.pt, with the metadata that rebuilds the
network) of the epoch the checkpoint rule selected, the per-epoch curves (history.tsv) and a summary
of that epoch (summary.json). A
finished training is kept by its fingerprint, and a training of the same fingerprint is a copy of it
(src/train/reuse.py)."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

from torch import nn

from src.core import paths
from src.core.atomic import atomic_directory, write_text
from src.core.config import Params
from src.core.outputs import (
    RoughnessEpoch,
    RoughnessSummary,
    SegmentationEpoch,
    SegmentationSummary,
    check,
    write_output,
)
from src.models.pretrained import pretrained_source
from src.train import distributed
from src.train.checkpoint import save_weights
from src.train.history import history_tsv
from src.train.loop import train_epochs
from src.train.reuse import SWITCH, copy_training, keep_training, kept_summary, kept_training
from src.train.roughness import RoughnessTask, roughness_fingerprint
from src.train.segmentation import SegmentationTask, segmentation_fingerprint


def write_training_outputs(directory: Path, model: nn.Module, history: list[dict], selected: dict, metadata: dict,
                           schemas: tuple[type, type], summary: dict | None = None) -> None:
    """directory/{model.pt (weights + metadata), history.tsv, summary.json (metadata, the `selected`
    epoch's record, and `summary`)}; `schemas` are (one epoch, the summary) of src/core/outputs.py."""
    epoch_schema, summary_schema = schemas
    for record in history:
        check(epoch_schema, record, directory / "history.tsv")
    with atomic_directory(directory) as staging:
        save_weights(staging / "model.pt", model, **metadata)
        write_text(staging / "history.tsv", history_tsv(history))
        write_output(staging / "summary.json", summary_schema, {**metadata, **selected, **(summary or {})})


def segmentation_job(network: str, params: Params, terrain_dir: Path, output: Path, checkpoint: Path,
                     progress: bool = True, cache: Path = paths.RUN_CACHE) -> dict:
    """Train `network` on terrain_dir into `output` (models/seg/<network>/), or copy the kept training
    of the same fingerprint (src/train/reuse.py); returns the selected epoch's record."""
    key = segmentation_fingerprint(network, params, terrain_dir)
    if (kept := kept_training(key, cache)) is not None:
        return reuse(kept, output, network, progress)
    task = SegmentationTask(network, params, terrain_dir, checkpoint)
    history = train_epochs(task, progress)
    selected = history[task.run.checkpoint_rule.selected(history)]
    if distributed.is_main_process():
        settings = params.segmentation_training
        metadata = {"network": network, "num_classes": task.model.num_classes,
                    "model_settings": params.models.of(network),
                    "pretrained": pretrained_source(settings.pretrained_for(network)),
                    "checkpoint_rule": settings.checkpoint_rule, "lr_schedule": settings.lr_schedule}
        write_training_outputs(output, task.model, history, selected, metadata,
                               (SegmentationEpoch, SegmentationSummary))
        keep_training(key, output, cache)
    return selected


def roughness_job(optimizer: str, loss: str, params: Params, roughness_dir: Path, segmentation_weights: Path,
                  output: Path, checkpoint: Path, progress: bool = True, cache: Path = paths.RUN_CACHE
                  ) -> tuple[dict, dict]:
    """Train the `optimizer` x `loss` branch on the network at segmentation_weights into `output`
    (models/rough/<optimizer>-<loss>/), or copy the kept training of the same fingerprint; returns
    the selected epoch's record and the mean baseline."""
    key = roughness_fingerprint(optimizer, loss, params, roughness_dir, segmentation_weights)
    if (kept := kept_training(key, cache)) is not None:
        summary = reuse(kept, output, f"{optimizer}-{loss}", progress)
        return summary, summary["mean_baseline"]
    task = RoughnessTask(optimizer, loss, params, roughness_dir, segmentation_weights, checkpoint)
    history = train_epochs(task, progress)
    selected = history[task.run.checkpoint_rule.selected(history)]
    if distributed.is_main_process():
        settings = params.roughness_training
        write_training_outputs(output, task.model, history, selected,
                               {"network": settings.network, "optimizer": optimizer, "loss": loss,
                                "branch": asdict(params.roughness_branch), "checkpoint_rule": settings.checkpoint_rule,
                                "lr_schedule": settings.lr_schedule},
                               (RoughnessEpoch, RoughnessSummary), {"mean_baseline": task.baseline})
        keep_training(key, output, cache)
    return selected, task.baseline


def reuse(kept: Path, output: Path, label: str, progress: bool) -> dict:
    """The kept training copied into `output` (by the main process); returns its summary."""
    if distributed.is_main_process():
        copy_training(kept, output)
        if progress:
            print(f"{label}: reused the finished training {kept} (same settings, data, initial weights, seed, "
                  f"device and code; {SWITCH}=0 trains again)", flush=True)
    distributed.synchronise()
    return kept_summary(kept)
