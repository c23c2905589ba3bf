"""The optimizers of the study (App. B.1.3 for SGD, Table B.4 for the roughness ablation), built
from their settings (`optimizers.<name>`, or segmentation_training's SGD)."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import asdict

import torch

from src.core.config.training import AdamSettings, RMSpropSettings, SGDSettings

# The settings of an optimizer -> the torch optimizer they are the keywords of (learning_rate as lr).
TORCH_OPTIMIZERS = {SGDSettings: torch.optim.SGD,           # momentum, weight decay: Caffe's update
                    AdamSettings: torch.optim.Adam,
                    RMSpropSettings: torch.optim.RMSprop}

__all__ = ["TORCH_OPTIMIZERS", "build_optimizer"]


def build_optimizer(parameters: Iterable[torch.nn.Parameter],
                    settings: SGDSettings | AdamSettings | RMSpropSettings) -> torch.optim.Optimizer:
    """The optimizer of `settings` (optimizers.<name>, or segmentation_training.optimizer) over `parameters`."""
    keywords = asdict(settings)
    return TORCH_OPTIMIZERS[type(settings)](parameters, lr=keywords.pop("learning_rate"), **keywords)
