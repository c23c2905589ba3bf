"""The optimizers of the study (App. B.1.3 for SGD, Table B.4 for the roughness ablation), built
from their typed settings (`optimizers.<name>`, or segmentation_training's SGD)."""

from __future__ import annotations

from collections.abc import Iterable

import torch

from src.config.training import OPTIMIZERS, AdamSettings, RMSpropSettings, SGDSettings

__all__ = ["OPTIMIZERS", "build_optimizer"]


def build_optimizer(settings: SGDSettings | AdamSettings | RMSpropSettings,
                    parameters: Iterable[torch.nn.Parameter]) -> torch.optim.Optimizer:
    """SGD (momentum, weight decay: Caffe's update), Adam or RMSProp, by the type of `settings`."""
    if isinstance(settings, SGDSettings):
        return torch.optim.SGD(parameters, lr=settings.learning_rate, momentum=settings.momentum,
                               weight_decay=settings.weight_decay)
    if isinstance(settings, AdamSettings):
        return torch.optim.Adam(parameters, lr=settings.learning_rate, weight_decay=settings.weight_decay)
    return torch.optim.RMSprop(parameters, lr=settings.learning_rate, momentum=settings.momentum,
                               weight_decay=settings.weight_decay)
