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
from src.core.config import Params, as_params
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
from src.train.checkpoint_rule import checkpoint_rule
from src.train.history import history_tsv
from src.train.reuse import SWITCH, copy_training, keep_training, kept_summary, kept_training
from src.train.roughness import roughness_fingerprint, train_roughness
from src.train.segmentation import segmentation_fingerprint, train_segmentation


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


def segmentation_job(network: str, params: Params | dict, terrain_dir: Path, output: Path, checkpoint: Path,
                     progress: bool = True, cache: Path = paths.RUN_CACHE) -> dict:
    """Train `network` on terrain_dir into `output` (models/seg/<network>/), or copy the kept training
    of the same fingerprint (src/train/reuse.py); returns the selected epoch's record."""
    params = as_params(params)
    key = segmentation_fingerprint(network, params, terrain_dir)
    if (kept := kept_training(key, cache)) is not None:
        return reuse(kept, output, network, progress)
    model, history = train_segmentation(network, params, terrain_dir, checkpoint, progress=progress)
    rule = params.segmentation_training.checkpoint_rule
    selected = history[checkpoint_rule("segmentation", rule).selected(history)]
    if distributed.is_main_process():
        metadata = {"network": network, "num_classes": model.num_classes, "model_settings": params.models.of(network),
                    "pretrained": pretrained_source(params.segmentation_training.pretrained_for(network)),
                    "checkpoint_rule": rule, "lr_schedule": params.segmentation_training.lr_schedule}
        write_training_outputs(output, model, history, selected, metadata, (SegmentationEpoch, SegmentationSummary))
        keep_training(key, output, cache)
    return selected


def roughness_job(optimizer: str, loss: str, params: Params | dict, roughness_dir: Path, segmentation_weights: Path,
                  output: Path, checkpoint: Path, progress: bool = True, cache: Path = paths.RUN_CACHE
                  ) -> tuple[dict, dict]:
    """Train the `optimizer` x `loss` branch on the network at segmentation_weights into `output`
    (models/rough/<optimizer>-<loss>/), or copy the kept training of the same fingerprint; returns
    the selected epoch's record and the mean baseline."""
    params = as_params(params)
    key = roughness_fingerprint(optimizer, loss, params, roughness_dir, segmentation_weights)
    if (kept := kept_training(key, cache)) is not None:
        summary = reuse(kept, output, f"{optimizer}-{loss}", progress)
        return summary, summary["mean_baseline"]
    model, history, baseline = train_roughness(optimizer, loss, params, roughness_dir, segmentation_weights,
                                               checkpoint, progress=progress)
    rule = params.roughness_training.checkpoint_rule
    selected = history[checkpoint_rule("roughness", rule).selected(history)]
    if distributed.is_main_process():
        write_training_outputs(output, model, history, selected,
                               {"network": params.roughness_training.network, "optimizer": optimizer, "loss": loss,
                                "branch": asdict(params.roughness_branch), "checkpoint_rule": rule,
                                "lr_schedule": params.roughness_training.lr_schedule},
                               (RoughnessEpoch, RoughnessSummary), {"mean_baseline": baseline})
        keep_training(key, output, cache)
    return selected, baseline


def reuse(kept: Path, output: Path, label: str, progress: bool) -> dict:
    """The kept training copied into `output` (by the main process); returns its summary."""
    if distributed.is_main_process():
        copy_training(kept, output)
        if progress:
            print(f"{label}: reused the finished training {kept} (same settings, data, initial weights, seed, "
                  f"device and code; {SWITCH}=0 trains again)", flush=True)
    distributed.synchronise()
    return kept_summary(kept)
