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
    One up-projection per unpooling step of the tap (`unpool_channels`, deepest first): two at pool2,
    the study's, three at pool3 (a third up-projection, `up_third`, after the second; layers.TAPS).
    Widths follow the tap: each unpooling by indices needs as many channels as the indices have
    (None = top-left unpooling: the width stays); the last up-projection halves it (at least 8).

    `resolution` "half" (not the study's: a lighter branch for real time, docs/performance.md) leaves
    out the last up-projection: the head reads the one before at half the input resolution and its
    one channel is upsampled bilinearly to the input size. On ENet that drops the layers at full
    resolution, 60% of the branch's FLOPs; roughness is a property of a surface patch, smooth at the
    scale of one pixel of the half-resolution map."""

    UP_PROJECTIONS = ("up_first", "up_second", "up_third")   # the modules' names, as saved model.pt files hold them

    def __init__(self, feature_channels: int, unpool_channels: list[int | None], main_kernel: int = 5,
                 skip: bool = True, block: str = "thesis", resolution: str = "full"):
        super().__init__()
        if not 2 <= len(unpool_channels) <= len(self.UP_PROJECTIONS):
            raise ValueError(f"the branch has 2 to {len(self.UP_PROJECTIONS)} up-projections, one per unpool "
                             f"channel count: got {len(unpool_channels)}")
        if resolution not in RESOLUTIONS:
            raise ValueError(f"resolution must be one of {', '.join(RESOLUTIONS)}, got {resolution!r}")
        widths = [feature_channels]                  # each up-projection's input, then the last one's output
        for channels in unpool_channels:
            widths.append(channels or widths[-1])
        widths = widths[1:]
        self.reduce = nn.Sequential(nn.Conv2d(feature_channels, widths[0], 3, padding=1), nn.ReLU(inplace=True))
        self.up_projection_names = self.UP_PROJECTIONS[:len(unpool_channels)]
        last = len(self.up_projection_names) - 1
        for step, name in enumerate(self.up_projection_names):
            if step == last and resolution == "half":
                setattr(self, name, None)
                continue
            out = widths[step + 1] if step < last else max(widths[step] // 2, 8)
            setattr(self, name, UpProjection(widths[step], out, main_kernel, skip, block))
            if step == 0:
                self.pool_features = nn.Sequential(nn.Conv2d(out, out, 1), nn.ReLU(inplace=True))
        head = widths[last] if resolution == "half" else max(widths[last] // 2, 8)
        self.head = nn.Sequential(nn.Conv2d(head, 1, 3, padding=1), nn.ReLU(inplace=True))

    @property
    def up_projections(self) -> list[UpProjection | None]:
        """The up-projections, deepest first (None: the one `resolution` "half" leaves out)."""
        return [getattr(self, name) for name in self.up_projection_names]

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
        if len(tap.unpool_steps) != len(self.up_projection_names):
            raise ValueError(f"the branch has {len(self.up_projection_names)} up-projections, the tap "
                             f"{len(tap.unpool_steps)} unpooling steps: build it for the tap it reads")
        x = self.reduce(tap.features)
        for step, (up_projection, (indices, size)) in enumerate(zip(self.up_projections, tap.unpool_steps,
                                                                    strict=True)):
            if up_projection is None:   # bilinear weights are convex: the output stays non-negative
                return functional.interpolate(self.head(x), size=size, mode="bilinear", align_corners=False)[:, 0]
            x = up_projection(x, indices, size)
            if step == 0:
                x = self.pool_features(x)
        return self.head(x)[:, 0]
