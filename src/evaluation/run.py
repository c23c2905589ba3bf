"""The evaluate stage's work (App. D.3): load every trained model, score it on the whole val split,
and write metrics/segmentation.json, metrics/roughness.json and evaluation/ (schemas: src.evaluation)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from src.atomic import atomic_directory, write_bytes, write_json
from src.data.torch_datasets import RoughnessDataset, TerrainSegmentationDataset
from src.errors import ConfigError, DataError
from src.evaluation import roughness, segmentation
from src.evaluation.files import npz_bytes, rounded
from src.evaluation.models import ROUGHNESS_GRID, load_models
from src.models.terrain_model import TerrainModel
from src.params import require
from src.train.roughness import mean_baseline
from src.train.validation import MODES, roughness_predictions, segmentation_confusions


@dataclass(frozen=True)
class Paths:
    """Where the stage reads and writes (the repository's layout by default)."""

    terrain: Path = Path("data/terrain")
    roughness: Path = Path("data/roughness")
    models: Path = Path("models")
    metrics: Path = Path("metrics")
    evaluation: Path = Path("evaluation")


@dataclass
class Results:
    """What evaluate() computed, ready to write."""

    segmentation: dict = field(default_factory=dict)       # metrics/segmentation.json
    roughness: dict = field(default_factory=dict)          # metrics/roughness.json
    confusion: dict = field(default_factory=dict)          # evaluation/confusion_matrices.json
    segmentation_samples: dict = field(default_factory=dict)
    roughness_samples: dict = field(default_factory=dict)


def _settings(params: dict) -> tuple[float, int, str]:
    threshold = require(params, "inference.confidence_threshold")
    if isinstance(threshold, bool) or not isinstance(threshold, int | float) or not 0.0 <= threshold <= 1.0:
        raise ConfigError("inference.confidence_threshold", f"{threshold!r} must be a number within 0..1")
    samples = require(params, "evaluate.samples")
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 0:
        raise ConfigError("evaluate.samples", f"{samples!r} must be an integer >= 0")
    selected = (require(params, "optimizer"), require(params, "loss"))
    if selected not in ROUGHNESS_GRID:
        grid = ", ".join(f"{o}-{lo}" for o, lo in ROUGHNESS_GRID)
        raise ConfigError("optimizer", f"'{selected[0]}-{selected[1]}' is not in the trained grid ({grid})")
    return float(threshold), samples, f"{selected[0]}-{selected[1]}"


def _uint8_images(images: torch.Tensor) -> np.ndarray:
    """(N, 3, H, W) float in [0, 1] (pixel / 255) -> (N, H, W, 3) uint8, exactly the stored pixels."""
    return (images.permute(0, 2, 3, 1) * 255.0).round().to(torch.uint8).numpy()


def _first(dataset: torch.utils.data.Dataset, count: int) -> list[torch.Tensor]:
    """The first `count` items of `dataset` (count >= 0), each field stacked."""
    items = [dataset[i] for i in range(max(count, 1))]
    return [torch.stack(column)[:count] for column in zip(*items, strict=True)]


def evaluate_segmentation(params: dict, terrain_dir: Path, networks: dict[str, nn.Module], results: Results) -> None:
    """One confusion matrix per network over data/terrain/val, with and without the threshold (Fig. 2)."""
    threshold, samples, _ = _settings(params)
    val = TerrainSegmentationDataset(terrain_dir, "val")
    count = min(samples, len(val))
    images, truth = _first(val, count)
    results.segmentation_samples = {"names": np.array(val.names[:count], dtype=str), "images": _uint8_images(images),
                                    "truth": truth.numpy().astype(np.uint8)}
    models, matrices = {}, {}
    for network, model in networks.items():
        matrices[network], predicted = segmentation_confusions(model, val, threshold, count)
        models[network] = {mode: segmentation.scores(matrices[network][mode]) for mode in MODES}
        results.segmentation_samples[f"predicted_{network}"] = predicted
    ground_truth = next(iter(matrices.values()))["without_threshold"]     # its row sums: the same for all
    labelled, absent = int(ground_truth.sum()), segmentation.absent_classes(ground_truth)
    if labelled == 0:
        raise DataError(Path(terrain_dir) / "val", "no labelled pixel (every label is 6, unlabelled)")
    results.segmentation = {"threshold": threshold, "val_images": len(val), "labelled_pixels": labelled,
                            "models": models, "absent_classes": segmentation.absent_note(absent)}
    results.confusion = {"classes": list(segmentation.CLASSES), "columns": list(segmentation.COLUMNS),
                         "models": {network: {mode: matrices[network][mode].astype(int).tolist()
                                              for mode in MODES} for network in matrices}}


def evaluate_roughness(params: dict, roughness_dir: Path, grid: dict[tuple[str, str], TerrainModel],
                       results: Results) -> None:
    """RMSE / RMSLE of every model of the optimizer x loss grid over data/roughness/val (Table B.4),
    beside the predict-the-training-mean baseline."""
    _, samples, selected = _settings(params)
    val = RoughnessDataset(roughness_dir, "val")
    count = min(samples, len(val))
    first = _first(val, count)
    models, arrays = {}, {}
    truth = valid = None
    for (optimizer, loss), model in grid.items():
        name = f"{optimizer}-{loss}"
        predicted, truth, valid = roughness_predictions(model, val)
        if not valid.any():
            raise DataError(Path(roughness_dir) / "val", "no valid roughness pixel to evaluate")
        models[name] = {"optimizer": optimizer, "loss": loss, **roughness.summary(predicted, truth, valid)}
        arrays[f"predicted_{name}"] = predicted[:count].astype(np.float32)
    baseline = mean_baseline(RoughnessDataset(roughness_dir, "train"), val)
    results.roughness = {"val_patches": len(val), "valid_pixels": int(valid.sum()),
                         "ground_truth_range_cm": roughness.value_range(truth, valid),
                         "baseline": {"mean_cm": baseline["mean_cm"], "rmse": baseline["val_rmse"],
                                      "rmsle": baseline["val_rmsle"]},
                         "selected": selected, "models": models}
    results.roughness_samples = {
        "names": np.array(val.names[:count], dtype=str),
        "images": _uint8_images(first[0]),
        "truth": truth[:count].astype(np.float32), "valid": valid[:count].astype(bool), **arrays}


def evaluate(params: dict, paths: Paths = Paths()) -> Results:
    """Score every model; nothing is written (see write_outputs)."""
    _settings(params)
    networks, grid = load_models(params, paths.models)
    results = Results()
    evaluate_segmentation(params, paths.terrain, networks, results)
    evaluate_roughness(params, paths.roughness, grid, results)
    return results


def write_outputs(results: Results, paths: Paths = Paths()) -> None:
    """The two metrics files (each atomic) and evaluation/ (one atomic folder), deterministic bytes."""
    write_json(paths.metrics / "segmentation.json", rounded(results.segmentation))
    write_json(paths.metrics / "roughness.json", rounded(results.roughness))
    with atomic_directory(paths.evaluation) as staging:
        write_json(staging / "confusion_matrices.json", results.confusion)
        write_bytes(staging / "segmentation_samples.npz", npz_bytes(results.segmentation_samples))
        write_bytes(staging / "roughness_samples.npz", npz_bytes(results.roughness_samples))
