"""Roughness errors over the valid pixels of the val split (App. D.3.2, Table B.4): RMSE and
RMSLE in cm, and the value ranges (Sec. IV-B.2: ground truth 0-3.7 cm, predicted 0.05-1.4 cm)."""

from __future__ import annotations

import numpy as np

from src.evaluation.metrics import rmse, rmsle


def value_range(values: np.ndarray, valid: np.ndarray) -> dict[str, float]:
    """{"min", "max"} over the valid pixels."""
    selected = np.asarray(values)[np.asarray(valid, dtype=bool)]
    if selected.size == 0:
        raise ValueError("no valid pixel to evaluate")
    return {"min": float(selected.min()), "max": float(selected.max())}


def summary(predicted: np.ndarray, truth: np.ndarray, valid: np.ndarray) -> dict:
    """RMSE, RMSLE (cm) and the predicted range of one model over the valid pixels."""
    return {"rmse": rmse(predicted, truth, valid), "rmsle": rmsle(predicted, truth, valid),
            "predicted_range_cm": value_range(predicted, valid)}
