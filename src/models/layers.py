"""Building blocks shared by the networks.

Conventions every network in src/models follows (fold_batchnorm relies on them):
- a BatchNorm2d always directly follows its Conv2d / ConvTranspose2d inside an nn.Sequential; the
  one exception, a BN with no convolution before it, is a `StandaloneBatchNorm2d`;
- unpooling goes through `unpool` (a scatter, so the ONNX exporter can translate it: PyTorch has
  no ONNX symbolic for max_unpool2d, pytorch/pytorch#25088)."""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from src.core.config.models import BRANCH_TAPS as TAPS

# the pooling layer each tap (roughness_branch.tap, "pool<n>") attaches to: the roughness branch then needs
# one up-projection per pooling layer under it (src/models/roughness_branch.py)
TAP_POOLINGS = {tap: int(tap.removeprefix("pool")) for tap in TAPS}


@dataclass
class BranchTap:
    """Where a roughness branch attaches to a segmentation network (Sec. III-B): the features it
    reads, and per up-projection the pooling indices to unpool with (None: FCRN's top-left
    unpooling) and the spatial size to restore, deepest first."""

    features: torch.Tensor
    unpool_steps: list[tuple[torch.Tensor | None, tuple[int, int]]]


def tap_depth(at: str) -> int:
    """How many pooling layers lie under the tap `at` (TAPS): 2 at pool2, the study's, 3 at pool3."""
    if at not in TAP_POOLINGS:
        raise ValueError(f"tap must be one of {', '.join(TAPS)}, got {at!r}")
    return TAP_POOLINGS[at]


class StandaloneBatchNorm2d(nn.BatchNorm2d):
    """A BatchNorm2d with no convolution before it (the published ENets normalise the initial
    block's max-pooled channels, src/models/enet.py). The same module and state dict as
    BatchNorm2d; marked so that fold_batchnorm turns it into the per-channel affine map it is in eval
    mode (a 1x1 depthwise convolution) instead of refusing it as a BN it cannot merge."""


def conv_bn_relu(in_channels: int, out_channels: int, kernel_size: int = 3) -> nn.Sequential:
    """Conv (same padding, with bias as in VGG16-BN and Caffe SegNet) -> BN -> ReLU."""
    return nn.Sequential(
        nn.Conv2d(in_channels, out_channels, kernel_size, padding=kernel_size // 2),
        nn.BatchNorm2d(out_channels),
        nn.ReLU(inplace=True),
    )


def max_pool_with_indices(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """2x2 / stride 2 max-pooling that keeps the argmax (per-plane flat index h * W + w).

    ceil_mode as in Caffe's SegNet, so odd sizes lose no pixel."""
    return F.max_pool2d(x, kernel_size=2, stride=2, ceil_mode=True, return_indices=True)


def unpool(values: torch.Tensor, indices: torch.Tensor, output_size: tuple[int, int]) -> torch.Tensor:
    """Max-unpooling: each value goes back to the position its pooling index names, zeros elsewhere.

    Equal to F.max_unpool2d(values, indices, 2, 2, output_size=output_size), written as a scatter
    along the flattened plane so that it exports to ONNX (ScatterElements)."""
    batch, channels = values.shape[:2]
    height, width = output_size
    flat = values.new_zeros(batch, channels, height * width)
    flat = flat.scatter(2, indices.flatten(2), values.flatten(2))
    return flat.view(batch, channels, height, width)


def unpool_top_left(values: torch.Tensor, output_size: tuple[int, int]) -> torch.Tensor:
    """FCRN's unpooling (Laina et al. 2016): each value at the top-left of its 2x2 cell, zeros elsewhere.

    Used where no pooling indices exist (the ENet roughness variant's last up-projection)."""
    batch, channels, height, width = values.shape
    out = values.new_zeros(batch, channels, 2 * height, 2 * width)
    out[:, :, ::2, ::2] = values
    return out[:, :, : output_size[0], : output_size[1]]


def convolve_top_left_unpooled(values: torch.Tensor, conv: nn.Module, output_size: tuple[int, int]) -> torch.Tensor:
    """`conv(unpool_top_left(values, output_size))` without multiplying the zeros the unpooling inserts.

    A k x k convolution (stride 1, padding k // 2, odd k) over the map with each value at the top-left
    of its 2x2 cell reads one value in four: it is the stride-2 transposed convolution of `values` with
    the kernel flipped and its input and output channels swapped, a quarter of the multiply-adds
    (docs/performance.md). The transposed convolution gives the even size; the crop to an odd size
    drops a row or column the unpooling leaves zero, so the two agree at every size up to float
    rounding. Any other module (a Winograd convolution, src.inference.winograd) runs on the unpooled map."""
    height, width = output_size
    exact = (isinstance(conv, nn.Conv2d) and conv.stride == (1, 1) and conv.dilation == (1, 1)
             and conv.groups == 1 and conv.kernel_size[0] % 2 == 1 and conv.kernel_size[1] % 2 == 1
             and conv.padding == (conv.kernel_size[0] // 2, conv.kernel_size[1] // 2))
    if not exact:
        return conv(unpool_top_left(values, output_size))
    values = values[:, :, : (height + 1) // 2, : (width + 1) // 2]
    kernel = conv.weight.transpose(0, 1).flip((2, 3))
    out = F.conv_transpose2d(values, kernel, conv.bias, stride=2, padding=conv.padding, output_padding=1)
    return out[:, :, :height, :width]
