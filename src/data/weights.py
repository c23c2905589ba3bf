"""Median-frequency class balancing (App. C.3, after Eigen & Fergus)."""

from __future__ import annotations

import numpy as np


def median_frequency_weights(pixel_counts: np.ndarray) -> np.ndarray:
    """weight(i) = median(freq) / freq(i), freq(i) = pixels of class i / all labelled pixels.

    `pixel_counts` holds one count per trained class (the unlabelled label excluded). A class with
    no pixels gets weight 0 (nothing to balance) and is left out of the median."""
    counts = np.asarray(pixel_counts, dtype=np.float64)
    if counts.ndim != 1 or np.any(counts < 0) or not np.all(np.isfinite(counts)):
        raise ValueError("pixel_counts must be a 1-D array of non-negative counts")
    if counts.sum() == 0:
        raise ValueError("pixel_counts are all zero: no labelled pixels to balance")
    frequency = counts / counts.sum()
    present = frequency > 0
    weights = np.zeros_like(frequency)
    weights[present] = np.median(frequency[present]) / frequency[present]
    return weights
