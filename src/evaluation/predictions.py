"""Validation passes used during training and by the evaluation stage: confusion matrices over a
whole segmentation split, with and without the confidence threshold (App. D.3.1), and roughness
predictions over a roughness split (D.3.2)."""

from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from src.core.terrain_classes import NUM_TERRAIN_CLASSES, UNLABELLED
from src.evaluation.confidence import labels_from_logits
from src.evaluation.metrics import confusion_matrix

MODES = ("with_threshold", "without_threshold")


def empty_confusions() -> dict[str, np.ndarray]:
    """{mode: a 6 x 7 confusion matrix of zeros} (column 6: predicted unlabelled)."""
    return {mode: np.zeros((NUM_TERRAIN_CLASSES, NUM_TERRAIN_CLASSES + 1), np.int64) for mode in MODES}


def add_confusions(total: dict[str, np.ndarray], logits: torch.Tensor, labels: torch.Tensor,
                   threshold: float) -> dict[str, torch.Tensor]:
    """Add a batch's (N, classes, H, W) logits against its (N, H, W) labels to `total`, with and without
    the confidence threshold; returns the batch's predicted labels per mode."""
    logits = logits.cpu()
    predicted = {"with_threshold": labels_from_logits(logits, threshold), "without_threshold": logits.argmax(dim=1)}
    for mode in MODES:
        total[mode] += confusion_matrix(predicted[mode].numpy(), labels.numpy(), NUM_TERRAIN_CLASSES, UNLABELLED)
    return predicted


@torch.inference_mode()
def segmentation_confusions(model: torch.nn.Module, dataset: Dataset, threshold: float, samples: int = 0,
                            batch_size: int = 8) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """One forward pass over the whole `dataset`: {"with_threshold": cm, "without_threshold": cm}
    (6 x 7 each: a pixel below the threshold is an unlabelled prediction, a miss of its true class),
    and the thresholded labels (uint8, 6 = unlabelled) of its first `samples` items."""
    model.eval()
    device = next(model.parameters(), torch.empty(0)).device          # the model's device (CPU here)
    total = empty_confusions()
    kept = []
    for images, labels in DataLoader(dataset, batch_size=batch_size):
        logits = model(images.to(device))
        predicted = add_confusions(total, logits[0] if isinstance(logits, tuple) else logits, labels, threshold)
        if sum(map(len, kept)) < samples:
            kept.append(predicted["with_threshold"].numpy().astype(np.uint8))
    shape = tuple(dataset[0][1].shape) if len(dataset) else (0, 0)
    first = np.concatenate(kept)[:samples] if kept else np.zeros((0, *shape), np.uint8)
    return total, first


@torch.inference_mode()
def roughness_predictions(model: torch.nn.Module, dataset: Dataset, batch_size: int = 25, taps=None
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(predicted, ground truth, valid) stacked over the dataset, roughness in cm. `taps`: a
    src/train/tap_cache.TapCache of this dataset's samples (a frozen network's), else model.branch_tap."""
    model.eval()
    device = next(model.parameters()).device
    predicted, truth, valid = [], [], []
    for start, (images, roughness, mask) in zip(range(0, len(dataset), batch_size),
                                                DataLoader(dataset, batch_size=batch_size), strict=True):
        images = images.to(device)
        if taps is None:
            tap = model.branch_tap(images)
        else:
            indices = torch.arange(start, start + len(images))
            tap = taps(images, indices, torch.zeros_like(indices))
        predicted.append(model.roughness(tap).cpu().numpy())
        truth.append(roughness.numpy())
        valid.append(mask.numpy())
    return np.concatenate(predicted), np.concatenate(truth), np.concatenate(valid)
