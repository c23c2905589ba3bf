"""The optimizers of the study (App. B.1.3 for SGD, Table B.4 for the roughness ablation)."""

from __future__ import annotations

from collections.abc import Iterable

import torch

from src.errors import ConfigError

OPTIMIZERS = ("sgd", "adam", "rmsprop")


def build_optimizer(name: str, parameters: Iterable[torch.nn.Parameter], settings: dict) -> torch.optim.Optimizer:
    """SGD (momentum, weight decay: Caffe's update), Adam or RMSProp from the `optimizers.<name>` params."""
    learning_rate = float(settings["learning_rate"])
    if not learning_rate > 0:
        raise ConfigError(f"optimizers.{name}.learning_rate", f"{learning_rate} must be positive")
    weight_decay = float(settings.get("weight_decay", 0.0))
    if name == "sgd":
        return torch.optim.SGD(parameters, lr=learning_rate, momentum=float(settings.get("momentum", 0.0)),
                               weight_decay=weight_decay)
    if name == "adam":
        return torch.optim.Adam(parameters, lr=learning_rate, weight_decay=weight_decay)
    if name == "rmsprop":
        return torch.optim.RMSprop(parameters, lr=learning_rate, momentum=float(settings.get("momentum", 0.0)),
                                   weight_decay=weight_decay)
    raise ConfigError("optimizer", f"unknown optimizer '{name}': choose {', '.join(OPTIMIZERS)}")
