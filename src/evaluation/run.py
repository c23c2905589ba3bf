"""The evaluate stage's work (App. D.3): load every trained model, score it on the whole val split,
and write metrics/segmentation.json, metrics/roughness.json and evaluation/ (shapes: src/core/outputs.py)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from src.core import outputs
from src.core import paths as pipeline
from src.core.atomic import atomic_directory, write_bytes
from src.core.config import Params
from src.core.config.models import TRAINED_NETWORKS
from src.core.config.training import LOSSES, OPTIMIZERS
from src.core.errors import DataError
from src.core.outputs import write_output
from src.data.datasets import RoughnessDataset, TerrainSegmentationDataset
from src.evaluation.baseline import mean_baseline
from src.evaluation.files import npz_bytes, rounded
from src.evaluation.metrics import (
    CONFUSION_COLUMNS,
    CONFUSION_ROWS,
    absent_classes,
    absent_note,
    roughness_scores,
    segmentation_scores,
    value_range,
)
from src.evaluation.predictions import MODES, roughness_predictions, segmentation_confusions
from src.models.terrain_model import TerrainModel
from src.models.trained import (
    load_segmentation,
    load_terrain_model,
    require_file,
    roughness_weights,
    segmentation_weights,
)

ROUGHNESS_GRID = tuple((optimizer, loss) for optimizer in OPTIMIZERS for loss in LOSSES)   # dvc.yaml's matrix


@dataclass(frozen=True)
class Paths:
    """Where the stage reads and writes (the repository's layout by default)."""

    terrain: Path = pipeline.TERRAIN
    roughness: Path = pipeline.ROUGHNESS
    models: Path = pipeline.MODELS
    metrics: Path = pipeline.METRICS
    evaluation: Path = pipeline.EVALUATION


@dataclass
class Results:
    """What evaluate() computed, ready to write."""

    segmentation: dict = field(default_factory=dict)       # metrics/segmentation.json
    roughness: dict = field(default_factory=dict)          # metrics/roughness.json
    confusion: dict = field(default_factory=dict)          # evaluation/confusion_matrices.json
    segmentation_samples: dict = field(default_factory=dict)
    roughness_samples: dict = field(default_factory=dict)


def load_models(params: Params, models_dir: Path
                ) -> tuple[dict[str, nn.Module], dict[tuple[str, str], TerrainModel]]:
    """Every trained model the stage scores, all checked (present, of the right network) before any work."""
    seg = [(network, segmentation_weights(models_dir, network)) for network in TRAINED_NETWORKS]
    rough = [((optimizer, loss), roughness_weights(models_dir, optimizer, loss)) for optimizer, loss in ROUGHNESS_GRID]
    for _, path in seg:
        require_file(path, "train_segmentation")
    for _, path in rough:
        require_file(path, "train_roughness")
    network, branch = params.roughness_training.network, params.roughness_branch
    return ({name: load_segmentation(name, params.models, path, params.seed) for name, path in seg},
            {key: load_terrain_model(network, *key, params.models, branch, path, params.seed) for key, path in rough})


def _uint8_images(images: torch.Tensor) -> np.ndarray:
    """(N, 3, H, W) float in [0, 1] (pixel / 255) -> (N, H, W, 3) uint8, exactly the stored pixels."""
    return (images.permute(0, 2, 3, 1) * 255.0).round().to(torch.uint8).numpy()


def _first(dataset: torch.utils.data.Dataset, count: int) -> list[torch.Tensor]:
    """The first `count` items of `dataset` (count >= 0), each field stacked."""
    items = [dataset[i] for i in range(max(count, 1))]
    return [torch.stack(column)[:count] for column in zip(*items, strict=True)]


def evaluate_segmentation(params: Params, terrain_dir: Path, networks: dict[str, nn.Module],
                          results: Results) -> None:
    """One confusion matrix per network over data/terrain/val, with and without the threshold (Fig. 2)."""
    threshold = params.inference.confidence_threshold
    val = TerrainSegmentationDataset(terrain_dir, "val")
    count = min(params.evaluate.samples, len(val))
    images, truth = _first(val, count)
    results.segmentation_samples = {"names": np.array(val.names[:count], dtype=str), "images": _uint8_images(images),
                                    "truth": truth.numpy().astype(np.uint8)}
    models, matrices = {}, {}
    for network, model in networks.items():
        matrices[network], predicted = segmentation_confusions(model, val, threshold, count)
        models[network] = {mode: segmentation_scores(matrices[network][mode]) for mode in MODES}
        results.segmentation_samples[f"predicted_{network}"] = predicted
    ground_truth = next(iter(matrices.values()))["without_threshold"]     # its row sums: the same for all
    labelled, absent = int(ground_truth.sum()), absent_classes(ground_truth)
    if labelled == 0:
        raise DataError(Path(terrain_dir) / "val", "no labelled pixel (every label is 6, unlabelled)")
    results.segmentation = {"threshold": threshold, "val_images": len(val), "labelled_pixels": labelled,
                            "models": models, "absent_classes": absent_note(absent)}
    results.confusion = {"classes": list(CONFUSION_ROWS), "columns": list(CONFUSION_COLUMNS),
                         "models": {network: {mode: matrices[network][mode].astype(int).tolist()
                                              for mode in MODES} for network in matrices}}


def evaluate_roughness(params: Params, roughness_dir: Path, grid: dict[tuple[str, str], TerrainModel],
                       results: Results) -> None:
    """RMSE / RMSLE of every model of the optimizer x loss grid over data/roughness/val (Table B.4),
    beside the predict-the-training-mean baseline."""
    val = RoughnessDataset(roughness_dir, "val")
    count = min(params.evaluate.samples, len(val))
    first = _first(val, count)
    models, arrays = {}, {}
    truth = valid = None
    for (optimizer, loss), model in grid.items():
        name = f"{optimizer}-{loss}"
        predicted, truth, valid = roughness_predictions(model, val)
        if not valid.any():
            raise DataError(Path(roughness_dir) / "val", "no valid roughness pixel to evaluate")
        models[name] = {"optimizer": optimizer, "loss": loss, **roughness_scores(predicted, truth, valid)}
        arrays[f"predicted_{name}"] = predicted[:count].astype(np.float32)
    baseline = mean_baseline(RoughnessDataset(roughness_dir, "train"), val)
    results.roughness = {"val_patches": len(val), "valid_pixels": int(valid.sum()),
                         "ground_truth_range_cm": value_range(truth, valid),
                         "baseline": {"mean_cm": baseline["mean_cm"], "rmse": baseline["val_rmse"],
                                      "rmsle": baseline["val_rmsle"]},
                         "selected": f"{params.optimizer}-{params.loss}", "models": models}
    results.roughness_samples = {
        "names": np.array(val.names[:count], dtype=str),
        "images": _uint8_images(first[0]),
        "truth": truth[:count].astype(np.float32), "valid": valid[:count].astype(bool), **arrays}


def evaluate(params: Params, paths: Paths = Paths()) -> Results:
    """Score every model; nothing is written (see write_outputs)."""
    networks, grid = load_models(params, paths.models)
    results = Results()
    evaluate_segmentation(params, paths.terrain, networks, results)
    evaluate_roughness(params, paths.roughness, grid, results)
    return results


def write_outputs(results: Results, paths: Paths = Paths()) -> None:
    """The two metrics files (each atomic) and evaluation/ (one atomic folder), deterministic bytes."""
    write_output(paths.metrics / "segmentation.json", outputs.SegmentationMetrics, rounded(results.segmentation))
    write_output(paths.metrics / "roughness.json", outputs.RoughnessMetrics, rounded(results.roughness))
    with atomic_directory(paths.evaluation) as staging:
        write_output(staging / "confusion_matrices.json", outputs.ConfusionMatrices, results.confusion)
        samples = {"segmentation_samples.npz": (results.segmentation_samples, outputs.SEGMENTATION_SAMPLE_ARRAYS),
                   "roughness_samples.npz": (results.roughness_samples, outputs.ROUGHNESS_SAMPLE_ARRAYS)}
        for name, (arrays, required) in samples.items():
            outputs.check_arrays(arrays, required, staging / name)
            write_bytes(staging / name, npz_bytes(arrays))
