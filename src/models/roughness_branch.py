"""The roughness module (Sec. III-B, App. B.2): a branch on the segmentation network's early
features that regresses per-pixel roughness, upsampling with up-projection blocks."""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional

from src.models.layers import BranchTap, convolve_top_left_unpooled, unpool

BLOCKS = ("thesis", "fcrn")
RESOLUTIONS = ("full", "half")


class UpProjection(nn.Module):
    """Up-projection block (App. B.2.2, Fig. B.5; FCRN, Laina et al. 2016), with the study's change:
    unpooling by the stored pooling indices instead of FCRN's top-left placement.

    block "thesis" (App. B.2.2: "two convolutional layers, each followed by BN and ReLU, while the
    short-cut branch has a convolutional layer of its own"): unpool -> main: k x k conv, BN, ReLU,
    3x3 conv, BN, ReLU; shortcut: 3x3 conv; sum; ReLU.
    block "fcrn" (FCRN's block): main: k x k conv, BN, ReLU, 3x3 conv, BN; shortcut: 3x3 conv, BN;
    sum; ReLU. `main_kernel` 5 is the study's choice, 3 its ablation (Fig. B.7); `skip=False`
    drops the shortcut (Fig. B.6)."""

    def __init__(self, in_channels: int, out_channels: int, main_kernel: int = 5, skip: bool = True,
                 block: str = "thesis"):
        super().__init__()
        if main_kernel not in (3, 5):
            raise ValueError(f"main_kernel must be 3 or 5, got {main_kernel}")
        if block not in BLOCKS:
            raise ValueError(f"block must be one of {', '.join(BLOCKS)}, got {block!r}")
        thesis = block == "thesis"
        self.main = nn.Sequential(
            nn.Conv2d(in_channels, out_channels, main_kernel, padding=main_kernel // 2, bias=False),
            nn.BatchNorm2d(out_channels),
            nn.ReLU(inplace=True),
            nn.Conv2d(out_channels, out_channels, 3, padding=1, bias=False),
            nn.BatchNorm2d(out_channels),
            *([nn.ReLU(inplace=True)] if thesis else []),
        )
        shortcut = [nn.Conv2d(in_channels, out_channels, 3, padding=1, bias=thesis)]
        self.shortcut = nn.Sequential(*shortcut, *([] if thesis else [nn.BatchNorm2d(out_channels)])) if skip else None

    def forward(self, x: torch.Tensor, indices: torch.Tensor | None, size: tuple[int, int]) -> torch.Tensor:
        if indices is None:   # top-left unpooling: the first convolutions skip the zeros it would insert
            out = self.main[1:](convolve_top_left_unpooled(x, self.main[0], size))
            if self.shortcut is not None:
                out = out + self.shortcut[1:](convolve_top_left_unpooled(x, self.shortcut[0], size))
        else:
            x = unpool(x, indices, size)
            out = self.main(x)
            if self.shortcut is not None:
                out = out + self.shortcut(x)
        return torch.relu(out)


class RoughnessBranch(nn.Module):
    """3x3 conv + ReLU -> up-projection -> 1x1 conv + ReLU -> up-projection -> 3x3 conv + ReLU to
    one channel at the input size (Sec. III-B); `block`: the up-projections' form (UpProjection).
    Widths follow the tap: each unpooling by indices needs as many channels as the indices have
    (`unpool_channels`; None = top-left unpooling).

    `resolution` "half" (not the study's: a lighter branch for real time, docs/performance.md) leaves
    out the second up-projection: the head reads the first one's output at half the input resolution
    and its one channel is upsampled bilinearly to the input size. On ENet that drops the layers at
    full resolution, 60% of the branch's FLOPs; roughness is a property of a surface patch, smooth
    at the scale of one pixel of the half-resolution map."""

    def __init__(self, feature_channels: int, unpool_channels: list[int | None], main_kernel: int = 5,
                 skip: bool = True, block: str = "thesis", resolution: str = "full"):
        super().__init__()
        if len(unpool_channels) != 2:
            raise ValueError("the branch has two up-projections: give two unpool channel counts")
        if resolution not in RESOLUTIONS:
            raise ValueError(f"resolution must be one of {', '.join(RESOLUTIONS)}, got {resolution!r}")
        first = unpool_channels[0] or feature_channels
        second = unpool_channels[1] or first
        self.reduce = nn.Sequential(nn.Conv2d(feature_channels, first, 3, padding=1), nn.ReLU(inplace=True))
        self.up_first = UpProjection(first, second, main_kernel, skip, block)
        self.pool_features = nn.Sequential(nn.Conv2d(second, second, 1), nn.ReLU(inplace=True))
        if resolution == "full":
            last = max(second // 2, 8)
            self.up_second = UpProjection(second, last, main_kernel, skip, block)
        else:
            last, self.up_second = second, None
        self.head = nn.Sequential(nn.Conv2d(last, 1, 3, padding=1), nn.ReLU(inplace=True))

    @torch.no_grad()
    def start_from_constant(self, value: float) -> None:
        """Make the head output `value` everywhere (zero weights, bias = value): training then starts
        at the predict-the-mean baseline. With the ReLU output, a random start leaves most pixels on
        the ReLU's flat side, where no gradient flows, and the branch stalls (measured on the
        embedded default); the study does not say how Caffe initialised the head."""
        convolution = self.head[0]
        convolution.weight.zero_()
        convolution.bias.fill_(value)

    def forward(self, tap: BranchTap) -> torch.Tensor:
        (first_indices, first_size), (second_indices, second_size) = tap.unpool_steps
        x = self.reduce(tap.features)
        x = self.pool_features(self.up_first(x, first_indices, first_size))
        if self.up_second is None:   # bilinear weights are convex: the output stays non-negative
            return functional.interpolate(self.head(x), size=second_size, mode="bilinear",
                                          align_corners=False)[:, 0]
        x = self.up_second(x, second_indices, second_size)
        return self.head(x)[:, 0]
