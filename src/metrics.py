"""The evaluation metrics under their public name; they live in src/evaluation/metrics.py."""

from src.evaluation.metrics import (
    class_accuracy,
    class_average_accuracy,
    confusion_matrix,
    iou_per_class,
    mean_iou,
    rmse,
    rmsle,
)

__all__ = ["class_accuracy", "class_average_accuracy", "confusion_matrix", "iou_per_class", "mean_iou", "rmse",
           "rmsle"]
