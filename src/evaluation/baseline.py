"""The bar a roughness model must clear (Table B.4): predict the mean training roughness everywhere."""

from __future__ import annotations

import numpy as np

from src.data.datasets import RoughnessDataset
from src.evaluation.metrics import rmse, rmsle


def mean_baseline(train_set: RoughnessDataset, val_set: RoughnessDataset) -> dict[str, float]:
    """RMSE / RMSLE of predicting the mean training roughness everywhere (the bar to beat)."""
    train_items = (train_set[i] for i in range(len(train_set)))
    train_values = np.concatenate([roughness.numpy()[valid.numpy()] for _, roughness, valid in train_items])
    val_items = [val_set[i] for i in range(len(val_set))]
    truth = np.stack([roughness.numpy() for _, roughness, _ in val_items])
    valid = np.stack([mask.numpy() for _, _, mask in val_items])
    constant = np.full_like(truth, float(train_values.mean()))
    return {"mean_cm": float(train_values.mean()), "val_rmse": rmse(constant, truth, valid),
            "val_rmsle": rmsle(constant, truth, valid)}
