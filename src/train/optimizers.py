"""The optimizers of the study (App. B.1.3 for SGD, Table B.4 for the roughness ablation), built
from their settings (`optimizers.<name>`, or segmentation_training's SGD)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import asdict

import torch

from src.core.config import as_settings
from src.core.config.rules import choice
from src.core.config.training import OPTIMIZERS, AdamSettings, RMSpropSettings, SGDSettings

# name -> (its settings, the torch optimizer those settings are the keywords of, learning_rate as lr)
OPTIMIZER_CLASSES = {"sgd": (SGDSettings, torch.optim.SGD),           # momentum, weight decay: Caffe's update
                     "adam": (AdamSettings, torch.optim.Adam),
                     "rmsprop": (RMSpropSettings, torch.optim.RMSprop)}

__all__ = ["OPTIMIZERS", "OPTIMIZER_CLASSES", "build_optimizer"]


def build_optimizer(name: str, parameters: Iterable[torch.nn.Parameter],
                    settings: SGDSettings | AdamSettings | RMSpropSettings | Mapping) -> torch.optim.Optimizer:
    """The optimizer `name` (sgd, adam, rmsprop) over `parameters` with `settings` (a mapping or its dataclass)."""
    choice("optimizer", name, OPTIMIZERS)
    schema, optimizer = OPTIMIZER_CLASSES[name]
    keywords = asdict(as_settings(schema, settings, f"optimizers.{name}"))
    return optimizer(parameters, lr=keywords.pop("learning_rate"), **keywords)
