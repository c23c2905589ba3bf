"""Validation passes used during training and by the evaluation stage: a confusion matrix over a
whole segmentation split (App. D.3.1), and roughness predictions over a roughness split (D.3.2)."""

from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from src.data.labels import NUM_TERRAIN_CLASSES, UNLABELLED
from src.metrics import confusion_matrix
from src.models.terrain_model import labels_from_logits


@torch.inference_mode()
def segmentation_confusion(model: torch.nn.Module, dataset: Dataset, threshold: float | None,
                           batch_size: int = 8) -> np.ndarray:
    """One confusion matrix over the dataset; with `threshold`, low-confidence pixels become
    unlabelled predictions (misses of their true class), without it the arg-max is taken."""
    model.eval()
    total = np.zeros((NUM_TERRAIN_CLASSES, NUM_TERRAIN_CLASSES + 1), np.int64)
    for images, labels in DataLoader(dataset, batch_size=batch_size):
        logits = model(images)
        logits = logits[0] if isinstance(logits, tuple) else logits
        predicted = logits.argmax(dim=1) if threshold is None else labels_from_logits(logits, threshold)
        total += confusion_matrix(predicted.numpy(), labels.numpy(), NUM_TERRAIN_CLASSES, UNLABELLED)
    return total


@torch.inference_mode()
def roughness_predictions(model: torch.nn.Module, dataset: Dataset, batch_size: int = 25
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(predicted, ground truth, valid) stacked over the dataset, roughness in cm."""
    model.eval()
    predicted, truth, valid = [], [], []
    for images, roughness, mask in DataLoader(dataset, batch_size=batch_size):
        predicted.append(model.roughness(model.segmentation.tap(images)).numpy())
        truth.append(roughness.numpy())
        valid.append(mask.numpy())
    return np.concatenate(predicted), np.concatenate(truth), np.concatenate(valid)
