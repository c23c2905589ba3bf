"""Evaluation metrics (App. D.3): the confusion matrix and the segmentation scores built on it
(per-class IoU, mean IoU, class-average accuracy, pixel accuracy; D.3.1, Fig. 2, Table B.3, with and
without the confidence rule of Sec. III-A), RMSE / RMSLE of roughness (D.3.2, Table B.4) and how much
its predicted range shrinks (Sec. IV-B.2). Metrics know nothing of networks: they take arrays."""

from __future__ import annotations

import numpy as np

from src.core.terrain_classes import TERRAIN_CLASSES, TERRAIN_LABELS, UNLABELLED

CONFUSION_ROWS = TERRAIN_CLASSES                                      # the true classes
CONFUSION_COLUMNS = (*TERRAIN_CLASSES, TERRAIN_LABELS[UNLABELLED])    # + predictions made unlabelled


def confusion_matrix(pred: np.ndarray, target: np.ndarray, num_classes: int, ignore_index: int) -> np.ndarray:
    """Counts (num_classes, num_classes + 1): row = true class, column = predicted class; the last
    column counts predictions outside 0..num_classes-1 (pixels the confidence rule made
    unlabelled), which are misses of their true class. Pixels whose target is `ignore_index` (or
    outside 0..num_classes-1) are left out."""
    pred, target = np.asarray(pred).ravel(), np.asarray(target).ravel()
    if pred.shape != target.shape:
        raise ValueError(f"prediction and target differ in size ({pred.size} vs {target.size})")
    keep = (target != ignore_index) & (target >= 0) & (target < num_classes)
    target, pred = target[keep].astype(np.int64), pred[keep].astype(np.int64)
    pred = np.where((pred >= 0) & (pred < num_classes), pred, num_classes)
    counts = np.bincount(target * (num_classes + 1) + pred, minlength=num_classes * (num_classes + 1))
    return counts.reshape(num_classes, num_classes + 1)


def _true_positives_and_totals(cm: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    cm = np.asarray(cm, dtype=np.float64)
    num_classes = cm.shape[0]
    true_positive = np.diag(cm[:, :num_classes])
    in_ground_truth = cm.sum(axis=1)                 # TP + FN (FN includes "unlabelled" predictions)
    predicted = cm[:, :num_classes].sum(axis=0)      # TP + FP
    return true_positive, in_ground_truth, predicted


def iou_per_class(cm: np.ndarray) -> np.ndarray:
    """TP / (TP + FN + FP) per class; NaN (undefined, not 0) for a class absent from the ground truth."""
    true_positive, in_ground_truth, predicted = _true_positives_and_totals(cm)
    union = in_ground_truth + predicted - true_positive
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(in_ground_truth > 0, true_positive / union, np.nan)


def class_accuracy(cm: np.ndarray) -> np.ndarray:
    """TP / (TP + FN) per class; NaN for a class absent from the ground truth."""
    true_positive, in_ground_truth, _ = _true_positives_and_totals(cm)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(in_ground_truth > 0, true_positive / in_ground_truth, np.nan)


def mean_iou(cm: np.ndarray) -> float:
    """Mean of the defined per-class IoUs (classes absent from the ground truth are left out)."""
    values = iou_per_class(cm)
    return float(np.nanmean(values)) if np.isfinite(values).any() else float("nan")


def class_average_accuracy(cm: np.ndarray) -> float:
    """Mean of the defined per-class accuracies (App. D.3.1)."""
    values = class_accuracy(cm)
    return float(np.nanmean(values)) if np.isfinite(values).any() else float("nan")


def pixel_accuracy(cm: np.ndarray) -> float:
    """Correct pixels / labelled pixels (a pixel made unlabelled is wrong); NaN without labelled pixels."""
    cm = np.asarray(cm, dtype=np.float64)
    total = cm.sum()
    return float(np.trace(cm[:, :cm.shape[0]]) / total) if total > 0 else float("nan")


def absent_classes(cm: np.ndarray) -> list[str]:
    """The classes with no pixel in the ground truth (their IoU is undefined)."""
    return [name for name, count in zip(CONFUSION_ROWS, np.asarray(cm).sum(axis=1), strict=True) if count == 0]


def segmentation_scores(cm: np.ndarray) -> dict:
    """The D.3.1 scores of one 6 x 7 confusion matrix; undefined values are NaN (null in JSON)."""
    cm = np.asarray(cm)
    if cm.shape != (len(CONFUSION_ROWS), len(CONFUSION_COLUMNS)):
        raise ValueError(f"confusion matrix must be {len(CONFUSION_ROWS)}x{len(CONFUSION_COLUMNS)}, found {cm.shape}")
    return {"mean_iou": mean_iou(cm), "class_average_accuracy": class_average_accuracy(cm),
            "pixel_accuracy": pixel_accuracy(cm),
            "iou": dict(zip(CONFUSION_ROWS, map(float, iou_per_class(cm)), strict=True)),
            "class_accuracy": dict(zip(CONFUSION_ROWS, map(float, class_accuracy(cm)), strict=True))}


def absent_note(absent: list[str], ground_truth: str = "the val ground truth") -> dict:
    """The metrics file's record of classes absent from `ground_truth` (val's, or the camera split's)."""
    if not absent:
        return {"count": 0, "names": "", "note": f"every class occurs in {ground_truth}"}
    return {"count": len(absent), "names": ", ".join(absent),
            "note": f"absent from {ground_truth}: IoU and accuracy undefined (null), left out of the means"}


def _valid_pairs(pred: np.ndarray, gt: np.ndarray, mask: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    pred, gt = np.asarray(pred, dtype=np.float64), np.asarray(gt, dtype=np.float64)
    if pred.shape != gt.shape:
        raise ValueError(f"prediction {pred.shape} and ground truth {gt.shape} differ in shape")
    keep = np.isfinite(gt) if mask is None else np.asarray(mask, dtype=bool) & np.isfinite(gt)
    if not keep.any():
        raise ValueError("no valid pixel to evaluate")
    return pred[keep], gt[keep]


def rmse(pred: np.ndarray, gt: np.ndarray, mask: np.ndarray | None = None) -> float:
    """sqrt(mean((pred - gt)^2)) over the valid pixels, in the unit of the maps (cm)."""
    pred, gt = _valid_pairs(pred, gt, mask)
    return float(np.sqrt(np.mean((pred - gt) ** 2)))


def rmsle(pred: np.ndarray, gt: np.ndarray, mask: np.ndarray | None = None) -> float:
    """sqrt(mean((log(1 + pred) - log(1 + gt))^2)) over the valid pixels (values must be > -1)."""
    pred, gt = _valid_pairs(pred, gt, mask)
    return float(np.sqrt(np.mean((np.log1p(pred) - np.log1p(gt)) ** 2)))


def range_ratio(pred: np.ndarray, gt: np.ndarray, mask: np.ndarray | None = None, quantile: float = 0.99) -> float:
    """The predictions' `quantile` over the ground truth's, over the valid pixels: how much the
    regressor shrinks the range of roughness (Sec. IV-B.2: the study's 0-3.7 cm came out as
    0.05-1.4 cm, about 0.38; 1 = not shrunk). A quantile, not the maximum, so one pixel does not decide."""
    pred, gt = _valid_pairs(pred, gt, mask)
    top = float(np.quantile(gt, quantile))
    if top <= 0:
        raise ValueError(f"the ground truth's {quantile:.0%} quantile is {top}: no range to compare with")
    return float(np.quantile(pred, quantile)) / top


def value_range(values: np.ndarray, valid: np.ndarray) -> dict[str, float]:
    """{"min", "max"} over the valid pixels."""
    selected = np.asarray(values)[np.asarray(valid, dtype=bool)]
    if selected.size == 0:
        raise ValueError("no valid pixel to evaluate")
    return {"min": float(selected.min()), "max": float(selected.max())}


def roughness_scores(predicted: np.ndarray, truth: np.ndarray, valid: np.ndarray) -> dict:
    """RMSE, RMSLE (cm) and the predicted range of one model over the valid pixels."""
    return {"rmse": rmse(predicted, truth, valid), "rmsle": rmsle(predicted, truth, valid),
            "predicted_range_cm": value_range(predicted, valid)}
