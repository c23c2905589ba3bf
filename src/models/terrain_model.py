"""The combined network of Fig. 1: segmentation and roughness from one forward pass."""

from __future__ import annotations

import torch
from torch import nn

from src.models.layers import BranchTap
from src.models.roughness_branch import RoughnessBranch


class TerrainModel(nn.Module):
    """A segmentation network with a roughness branch on its tap `tap` (pool2, the study's, or pool3:
    Sec. III-B). forward -> (logits, roughness), roughness (N, H, W) in the unit it was trained in
    (cm), non-negative (final ReLU)."""

    def __init__(self, segmentation: nn.Module, main_kernel: int = 5, skip: bool = True, block: str = "thesis",
                 resolution: str = "full", tap: str = "pool2"):
        """The branch's keywords are params.yaml's `roughness_branch` (RoughnessBranch; `tap`: where on
        `segmentation` it attaches, a key of its `branch_channels`)."""
        super().__init__()
        if tap not in segmentation.branch_channels:
            raise ValueError(f"tap must be one of {', '.join(segmentation.branch_channels)}, got {tap!r}")
        feature_channels, unpool_channels = segmentation.branch_channels[tap]
        self.segmentation = segmentation
        self.tap = tap
        self.roughness = RoughnessBranch(feature_channels, unpool_channels, main_kernel, skip, block, resolution)
        self._segmentation_frozen = False

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        logits, tap = self.segmentation.forward_with_tap(x, self.tap)
        return logits, self.roughness(tap)

    def branch_tap(self, images: torch.Tensor) -> BranchTap:
        """What the branch reads: the segmentation network's tap `tap`, from only the layers under it."""
        return self.segmentation.tap(images, self.tap)

    def freeze_segmentation(self) -> None:
        """Sec. III-B: the segmentation weights stay fixed while the branch trains; their BN layers
        keep their statistics (eval mode) even when the model is put in train mode."""
        for parameter in self.segmentation.parameters():
            parameter.requires_grad_(False)
        self._segmentation_frozen = True
        self.segmentation.eval()

    def train_tap_from_scratch(self) -> None:
        """Fig. 6's comparison: no appearance features. The segmentation network keeps its random
        weights, and the layers under the tap learn together with the branch; the rest of the network
        never runs for roughness, so it stays as it is."""
        for parameter in self.segmentation.parameters():
            parameter.requires_grad_(False)
        for layer in self.segmentation.tap_layers(self.tap):
            for parameter in layer.parameters():
                parameter.requires_grad_(True)

    def train(self, mode: bool = True) -> TerrainModel:
        super().train(mode)
        if self._segmentation_frozen:
            self.segmentation.eval()
        return self


class RoughnessPath(nn.Module):
    """Image -> roughness through a TerrainModel's tap and branch: the module that learns when the
    layers under the tap train with the branch (TerrainModel.train_tap_from_scratch)."""

    def __init__(self, model: TerrainModel):
        super().__init__()
        self.model = model

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.model.roughness(self.model.branch_tap(images))
