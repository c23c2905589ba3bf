"""Segmentation scores from one confusion matrix over the whole val split (App. D.3.1, Fig. 2,
Table B.3): per-class IoU and accuracy, mean IoU, class-average accuracy and pixel accuracy, with
and without the confidence threshold (Sec. III-A)."""

from __future__ import annotations

import numpy as np

from src.core.terrain_classes import TERRAIN_CLASSES, TERRAIN_LABELS, UNLABELLED
from src.evaluation.metrics import class_accuracy, class_average_accuracy, iou_per_class, mean_iou

CLASSES = TERRAIN_CLASSES                                    # rows of the confusion matrix
COLUMNS = (*CLASSES, TERRAIN_LABELS[UNLABELLED])             # + predictions made unlabelled


def pixel_accuracy(cm: np.ndarray) -> float:
    """Correct pixels / labelled pixels (a pixel made unlabelled is wrong); NaN without labelled pixels."""
    cm = np.asarray(cm, dtype=np.float64)
    total = cm.sum()
    return float(np.trace(cm[:, :cm.shape[0]]) / total) if total > 0 else float("nan")


def absent_classes(cm: np.ndarray) -> list[str]:
    """The classes with no pixel in the ground truth (their IoU is undefined)."""
    return [name for name, count in zip(CLASSES, np.asarray(cm).sum(axis=1), strict=True) if count == 0]


def scores(cm: np.ndarray) -> dict:
    """The D.3.1 scores of one 6 x 7 confusion matrix; undefined values are NaN (null in JSON)."""
    cm = np.asarray(cm)
    if cm.shape != (len(CLASSES), len(COLUMNS)):
        raise ValueError(f"confusion matrix must be {len(CLASSES)}x{len(COLUMNS)}, found {cm.shape}")
    return {"mean_iou": mean_iou(cm), "class_average_accuracy": class_average_accuracy(cm),
            "pixel_accuracy": pixel_accuracy(cm),
            "iou": dict(zip(CLASSES, map(float, iou_per_class(cm)), strict=True)),
            "class_accuracy": dict(zip(CLASSES, map(float, class_accuracy(cm)), strict=True))}


def absent_note(absent: list[str], ground_truth: str = "the val ground truth") -> dict:
    """The metrics file's record of classes absent from `ground_truth` (val's, or the camera split's)."""
    if not absent:
        return {"count": 0, "names": "", "note": f"every class occurs in {ground_truth}"}
    return {"count": len(absent), "names": ", ".join(absent),
            "note": f"absent from {ground_truth}: IoU and accuracy undefined (null), left out of the means"}
