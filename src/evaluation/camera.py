"""The segmentation networks on the held-out camera split (src/data/camera_split.py): how well what was
trained on the ADE20K / OpenSurfaces scenes carries over to another camera, the study's test of
generalisation (Sec. IV-A.1, IV-B.1, App. C.1). The split is never used to train or to pick an epoch."""

from __future__ import annotations

from pathlib import Path

from torch import nn

from src.core.config import Params
from src.core.config.models import TRAINED_NETWORKS
from src.data.camera_split import CameraSplitDataset
from src.evaluation.metrics import absent_classes, absent_note, class_average_accuracy, mean_iou, segmentation_scores
from src.evaluation.predictions import MODES, segmentation_confusions
from src.models.trained import load_segmentation, require_file, segmentation_weights

# The sweep tables' camera columns (src/core/outputs.py SweepMetrics), as the val ones: without the threshold.
CAMERA_SCORES = ("camera_mean_iou", "camera_class_average_accuracy")


def camera_split(params: Params, root: str | Path | None = None) -> CameraSplitDataset:
    """The camera split at `root` (default data.camera_root) at the size the networks take (terrain's)."""
    return CameraSplitDataset(params.data.camera_root if root is None else root,
                              (params.terrain.height, params.terrain.width))


def camera_scores(model: nn.Module, split: CameraSplitDataset) -> dict[str, float]:
    """camera_mean_iou and camera_class_average_accuracy of `model` on the split, without the threshold."""
    confusion, _ = segmentation_confusions(model, split, threshold=0.0)
    plain = confusion["without_threshold"]
    return dict(zip(CAMERA_SCORES, (mean_iou(plain), class_average_accuracy(plain)), strict=True))


def evaluate_camera(params: Params, models_dir: Path, split: CameraSplitDataset) -> dict:
    """metrics/camera.json: both trained networks on the split, with and without the threshold."""
    threshold = params.inference.confidence_threshold
    paths = {network: segmentation_weights(models_dir, network) for network in TRAINED_NETWORKS}
    for path in paths.values():
        require_file(path, "train_segmentation")
    models, matrix = {}, None
    for network, path in paths.items():
        model = load_segmentation(network, params.models, path, params.seed)
        confusions, _ = segmentation_confusions(model, split, threshold)
        models[network] = {mode: segmentation_scores(confusions[mode]) for mode in MODES}
        matrix = confusions["without_threshold"]
    return {"root": split.root.as_posix(), "photos": len(split), "left_out_files": len(split.left_out),
            "threshold": threshold, "labelled_pixels": int(matrix.sum()), "models": models,
            "absent_classes": absent_note(absent_classes(matrix),
                                                       "the camera split's ground truth")}
