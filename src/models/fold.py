"""Batch-norm folding for deployment (App. A, Table A.1 "after merge"): each BN is merged into the
convolution before it, so inference runs one conv where it ran a conv and a BN. A BN that has no
convolution before it (layers.StandaloneBatchNorm2d: the published ENets' BN over the initial block's
pooled channels) becomes the per-channel affine map it is in eval mode, a 1x1 depthwise convolution."""

from __future__ import annotations

import copy

import torch
from torch import nn

from src.models.layers import StandaloneBatchNorm2d

_CONVOLUTIONS = (nn.Conv2d, nn.ConvTranspose2d)


def _merge(conv: nn.Conv2d | nn.ConvTranspose2d, norm: nn.BatchNorm2d) -> None:
    """conv <- BN(conv): w' = w * g / sqrt(var + eps) per output channel, b' = (b - mean) * scale + beta."""
    if conv.groups != 1 and isinstance(conv, nn.ConvTranspose2d):
        raise ValueError("folding a grouped transposed convolution is not supported")
    scale = norm.weight / torch.sqrt(norm.running_var + norm.eps)
    shape = (1, -1, 1, 1) if isinstance(conv, nn.ConvTranspose2d) else (-1, 1, 1, 1)
    bias = conv.bias if conv.bias is not None else torch.zeros_like(norm.running_mean)
    conv.weight.copy_(conv.weight * scale.reshape(shape))
    conv.bias = nn.Parameter((bias - norm.running_mean) * scale + norm.bias)


def _affine(norm: nn.BatchNorm2d) -> nn.Conv2d:
    """The eval-mode BN as a 1x1 depthwise convolution: x * g / sqrt(var + eps) + (beta - mean * scale)."""
    channels = norm.num_features
    conv = nn.Conv2d(channels, channels, 1, groups=channels, device=norm.running_mean.device,
                     dtype=norm.running_mean.dtype)
    scale = norm.weight / torch.sqrt(norm.running_var + norm.eps)
    conv.weight.copy_(scale.reshape(-1, 1, 1, 1))
    conv.bias.copy_(norm.bias - norm.running_mean * scale)
    return conv


@torch.no_grad()
def fold_batchnorm(model: nn.Module) -> nn.Module:
    """An eval-mode copy of `model` with every BatchNorm2d merged into the convolution it follows.

    Networks in src/models keep each BN directly after its conv inside an nn.Sequential; a
    StandaloneBatchNorm2d becomes a 1x1 depthwise convolution; a BN found anywhere else is a
    ValueError (it would silently stay unfolded)."""
    folded = copy.deepcopy(model).eval()
    for container in folded.modules():
        if not isinstance(container, nn.Sequential):
            continue
        children = list(container.named_children())
        for (_, first), (name, second) in zip(children, children[1:], strict=False):
            if isinstance(first, _CONVOLUTIONS) and isinstance(second, nn.BatchNorm2d):
                _merge(first, second)
                setattr(container, name, nn.Identity())
    for name, module in list(folded.named_modules()):
        if isinstance(module, StandaloneBatchNorm2d):
            parent, _, child = name.rpartition(".")
            setattr(folded.get_submodule(parent), child, _affine(module))
    left = [name for name, module in folded.named_modules() if isinstance(module, nn.BatchNorm2d)]
    if left:
        raise ValueError(f"batch norm not directly after a convolution, cannot fold: {', '.join(left[:3])}")
    return folded
