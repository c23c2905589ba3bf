"""The learning rate of each epoch. The study trains at a constant rate (Caffe's `fixed` policy,
App. B.1.3, B.2.3); `cosine` is ours: the rate falls from the set value towards 0 along half a cosine
over the run's epochs, so that the last epochs take small steps and the curve settles instead of
swinging from epoch to epoch (docs/training.md, "Learning-rate schedule")."""

from __future__ import annotations

import math

import torch

from src.core.config.training import LR_SCHEDULES


def learning_rate_factor(schedule: str, epoch: int, epochs: int) -> float:
    """The share of the set learning rate that epoch `epoch` (0-based) of `epochs` trains at."""
    if schedule == "constant":
        return 1.0
    if schedule == "cosine":
        return 0.5 * (1.0 + math.cos(math.pi * epoch / epochs))
    raise ValueError(f"lr_schedule must be one of {', '.join(LR_SCHEDULES)}, got {schedule!r}")


def set_epoch_learning_rate(optimizer: torch.optim.Optimizer, schedule: str, epoch: int, epochs: int) -> None:
    """Set every parameter group's rate for `epoch`, from the rate it was built with (kept in the
    group as `initial_lr`, as torch's schedulers do, so it survives a resume from the checkpoint)."""
    factor = learning_rate_factor(schedule, epoch, epochs)
    for group in optimizer.param_groups:
        group["lr"] = group.setdefault("initial_lr", group["lr"]) * factor
