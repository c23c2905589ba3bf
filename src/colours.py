"""The colours a person sees the predictions in, shared by the report (Fig. 3, Fig. 5) and the
inference CLI, so a frame and a figure look alike: one colour per terrain class of Table D.1 plus
black for 6 = unlabelled, the label overlay, and the roughness heat-map colour map."""

from __future__ import annotations

import numpy as np

from src.core.terrain_classes import TERRAIN_LABELS

CLASS_COLOURS = {"sand": (237, 201, 120), "wood": (139, 90, 43), "stone": (150, 150, 150), "metal": (70, 130, 180),
                 "road_sidewalk": (128, 64, 128), "grass": (60, 170, 60), "unlabelled": (0, 0, 0)}
OVERLAY_OPACITY = 0.55
HEATMAP = "magma"


def overlay(image: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """The image with each pixel tinted by the colour of its label (0..6)."""
    palette = np.array([CLASS_COLOURS[name] for name in TERRAIN_LABELS], dtype=np.float64)
    labels = np.clip(labels.astype(np.int64), 0, len(palette) - 1)
    blended = (1 - OVERLAY_OPACITY) * image.astype(np.float64) + OVERLAY_OPACITY * palette[labels]
    return np.clip(np.rint(blended), 0, 255).astype(np.uint8)
