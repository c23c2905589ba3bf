"""The study's inference rule (Sec. III-A): softmax, then a pixel whose top probability is below the
confidence threshold (inference.confidence_threshold) is unlabelled (6); for evaluation, the robot and
the inference tools alike."""

from __future__ import annotations

import torch
from torch import nn

from src.core.terrain_classes import UNLABELLED
from src.models.terrain_model import TerrainModel


def labels_from_logits(logits: torch.Tensor, threshold: float) -> torch.Tensor:
    """Arg-max labels, with pixels whose top softmax probability is below `threshold` set to
    unlabelled (6): the study's confidence rule."""
    if not 0.0 <= threshold <= 1.0:
        raise ValueError(f"threshold must be within 0..1, got {threshold}")
    confidence, labels = torch.softmax(logits, dim=1).max(dim=1)
    return torch.where(confidence < threshold, torch.full_like(labels, UNLABELLED), labels)


class WithConfidenceRule(nn.Module):
    """`model` (a TerrainModel, or one with its outputs) with the confidence rule in its forward: images ->
    (labels 0..6, roughness). One module, so a compiler fuses the softmax, max and threshold into the
    network's own kernels instead of running them after it (the robot's compiled paths do)."""

    def __init__(self, model: nn.Module, threshold: float):
        super().__init__()
        if not 0.0 <= threshold <= 1.0:
            raise ValueError(f"threshold must be within 0..1, got {threshold}")
        self.model, self.threshold = model, float(threshold)

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        logits, roughness = self.model(images)
        return labels_from_logits(logits, self.threshold), roughness


@torch.inference_mode()
def predict(model: TerrainModel, images: torch.Tensor, threshold: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Inference with the combined network (Sec. III, V-B): per-pixel labels 0..6 after the
    confidence rule, and roughness (N, H, W) in cm, already non-negative (the head's ReLU)."""
    return WithConfidenceRule(model.eval(), threshold)(images)
