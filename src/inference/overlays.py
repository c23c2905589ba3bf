"""What a person looks at per frame: the ROI tinted by the predicted class, and the predicted
roughness as a heat map.

- Labels: the report's Fig. 3 overlay (src.colours.overlay: CLASS_COLOURS, the six classes of
  Table D.1 plus black for 6 = unlabelled, at OVERLAY_OPACITY), so a frame here and a figure in
  the report use the same colours.
- Roughness: the report's heat-map colour map (magma) on ONE fixed scale for every frame and every
  run, 0 cm (black) to ROUGHNESS_SCALE_MAX_CM (pale yellow); values above it are drawn as the top
  colour. The study's 0.3 cm threshold sits at 30 % of the scale; the policy's own (the model's
  calibrated one, run.json's roughness_threshold) is lower on the embedded models.

Both images have the size the network saw (the ROI resized to --size)."""

from __future__ import annotations

import matplotlib
import numpy as np

from src.colours import HEATMAP, overlay

ROUGHNESS_SCALE_MAX_CM = 1.0
_HEATMAP_TABLE = np.rint(matplotlib.colormaps[HEATMAP](np.linspace(0.0, 1.0, 256))[:, :3] * 255).astype(np.uint8)


def label_overlay(image: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """HxWx3 RGB uint8: `image` (the ROI the network saw) tinted by `labels` (H, W) 0..6."""
    return overlay(image, labels)


def roughness_heatmap(roughness_cm: np.ndarray, scale_max_cm: float = ROUGHNESS_SCALE_MAX_CM) -> np.ndarray:
    """HxWx3 RGB uint8: roughness (H, W) in cm on the fixed scale 0..`scale_max_cm`; NaN (no value) black."""
    values = np.nan_to_num(np.asarray(roughness_cm, dtype=np.float64), nan=0.0, posinf=scale_max_cm, neginf=0.0)
    index = np.rint(np.clip(values / scale_max_cm, 0.0, 1.0) * 255).astype(np.intp)
    return _HEATMAP_TABLE[index]
