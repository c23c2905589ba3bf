"""Freezing the first layers for fine-tuning (App. C.1, Fig. C.3: 0, 1 or 2 frozen layers;
the study freezes the first)."""

from __future__ import annotations

from torch import nn


def freeze_first_n_convs(model: nn.Module, n: int) -> list[str]:
    """Stop gradients to the first `n` convolutions (in module order) and to the BN right after
    each. Returns the names of the frozen convolutions."""
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    frozen: list[str] = []
    modules = list(model.named_modules())
    for position, (name, module) in enumerate(modules):
        if len(frozen) == n:
            break
        if isinstance(module, (nn.Conv2d, nn.ConvTranspose2d)):
            module.requires_grad_(False)
            following = modules[position + 1][1] if position + 1 < len(modules) else None
            if isinstance(following, nn.BatchNorm2d):
                following.requires_grad_(False)
            frozen.append(name)
    if len(frozen) < n:
        raise ValueError(f"the model has only {len(frozen)} convolutions, cannot freeze {n}")
    return frozen
