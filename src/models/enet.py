"""ENet (Paszke, Chaurasia, Kim, Culurciello 2016, "ENet: A Deep Neural Network Architecture for
Real-Time Semantic Segmentation"), the lighter of the two segmentation networks the study compares
with SegNet (thesis App. B.1.2; Fig. 2, Tables B.1 and B.3).

The layout is the paper's Table 1, built from the blocks of its Fig. 2. Conventions of src/models
(see layers.py): each BatchNorm2d directly follows its Conv2d / ConvTranspose2d inside an
nn.Sequential, so that BN folding can merge every pair; pooling indices come from plain
F.max_pool2d(return_indices=True) and are consumed only by `layers.unpool`.

Small deviations from the paper, all so that the conventions hold and any input size works:
- initial block: BN on the 13 convolution channels only (it folds into the convolution); the 3
  max-pooled channels are concatenated un-normalised, and the PReLU acts on all 16;
- pooling uses ceil_mode, and the 2x2 stride-2 convolution of a downsampling bottleneck sees its
  input zero-padded by one row / column when the size is odd, so that both branches of every block
  agree for odd sizes (the paper only used even ones);
- transposed convolutions always double the size and are then cropped to the size stored by the
  matching pooling, which equals choosing output_padding per size but survives BN folding.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from src.models.layers import BranchTap, unpool
from src.models.preprocessing import InputConvention

# Table 1: the bottlenecks of stages 2 and 3 after the downsampling one, as (kind, dilation)
STAGE_2_3_LAYOUT = (
    ("regular", 1),
    ("dilated", 2),
    ("asymmetric", 1),
    ("dilated", 4),
    ("regular", 1),
    ("dilated", 8),
    ("asymmetric", 1),
    ("dilated", 16),
)
REDUCTION = 4  # the 1x1 projection narrows the block's output width by this factor (Sec. 3)
STAGE_1_DROPOUT = 0.01
LATER_DROPOUT = 0.1


def _activation(channels: int, prelu: bool) -> nn.Module:
    """PReLU (one slope per channel) in the encoder, ReLU in the decoder (Sec. 4.2 of the paper)."""
    return nn.PReLU(channels) if prelu else nn.ReLU(inplace=True)


def _crop(x: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    return x[:, :, : size[0], : size[1]]


class InitialBlock(nn.Module):
    """The initial block (Fig. 2a; first row of Table 1): a 3x3 stride-2 convolution with 13 filters
    next to a 2x2 stride-2 max-pool of the input, concatenated to 16 channels at half resolution.

    Deviation: the paper normalises the concatenation; here BN acts on the convolution branch only
    (so it folds into the convolution, and no BN follows a concat). PReLU on all 16 channels."""

    def __init__(self, in_channels: int = 3, out_channels: int = 16):
        super().__init__()
        conv_channels = out_channels - in_channels
        if conv_channels <= 0:
            raise ValueError(f"the initial block needs more output ({out_channels}) than input ({in_channels}) "
                             "channels")
        self.conv = nn.Sequential(
            nn.Conv2d(in_channels, conv_channels, 3, stride=2, padding=1, bias=False),
            nn.BatchNorm2d(conv_channels),
        )
        self.activation = nn.PReLU(out_channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # both branches give ceil(H/2) x ceil(W/2)
        pooled = F.max_pool2d(x, kernel_size=2, stride=2, ceil_mode=True)
        return self.activation(torch.cat([self.conv(x), pooled], dim=1))


class RegularBottleneck(nn.Module):
    """A non-downsampling bottleneck module (Fig. 2b): the rows "bottleneck", "dilated N" and
    "asymmetric 5" of Table 1.

    Extension: 1x1 projection to channels / 4 (BN, activation), the main convolution (a regular
    3x3, a 3x3 dilated by `dilation`, or a 5x1 followed by a 1x5, then BN, activation), 1x1
    expansion back to `channels` (BN) and spatial dropout; it is added to the identity branch and
    the sum goes through the activation. Projections carry no bias, as in the paper."""

    def __init__(self, channels: int, kind: str = "regular", dilation: int = 1, dropout: float = LATER_DROPOUT,
                 prelu: bool = True):
        super().__init__()
        internal = channels // REDUCTION
        if kind == "regular":
            main: list[nn.Module] = [nn.Conv2d(internal, internal, 3, padding=1)]
        elif kind == "dilated":
            main = [nn.Conv2d(internal, internal, 3, padding=dilation, dilation=dilation)]
        elif kind == "asymmetric":
            main = [
                nn.Conv2d(internal, internal, (5, 1), padding=(2, 0)),
                nn.Conv2d(internal, internal, (1, 5), padding=(0, 2)),
            ]
        else:
            raise ValueError(f"unknown bottleneck kind {kind!r} (regular, dilated or asymmetric)")
        self.kind, self.dilation = kind, dilation
        self.projection = nn.Sequential(
            nn.Conv2d(channels, internal, 1, bias=False),
            nn.BatchNorm2d(internal),
            _activation(internal, prelu),
        )
        self.main = nn.Sequential(*main, nn.BatchNorm2d(internal), _activation(internal, prelu))
        self.expansion = nn.Sequential(
            nn.Conv2d(internal, channels, 1, bias=False),
            nn.BatchNorm2d(channels),
            nn.Dropout2d(dropout),
        )
        self.activation = _activation(channels, prelu)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.activation(x + self.expansion(self.main(self.projection(x))))


class DownsamplingBottleneck(nn.Module):
    """A downsampling bottleneck (Fig. 2b with the max-pooling; "bottleneck1.0" and "bottleneck2.0"
    of Table 1).

    Main branch: 2x2 stride-2 max-pooling that keeps its indices, then zero channels up to
    `out_channels`. Extension: the 1x1 projection is replaced by a 2x2 stride-2 convolution, then
    as in a regular bottleneck (3x3 convolution, 1x1 expansion, spatial dropout). `forward`
    returns the output, the pooling indices and the size that was pooled, for the decoder."""

    def __init__(self, in_channels: int, out_channels: int, dropout: float = LATER_DROPOUT, prelu: bool = True):
        super().__init__()
        if out_channels < in_channels:
            raise ValueError(f"a downsampling bottleneck widens: {in_channels} -> {out_channels}")
        internal = out_channels // REDUCTION
        self.extra_channels = out_channels - in_channels
        self.projection = nn.Sequential(
            nn.Conv2d(in_channels, internal, 2, stride=2, bias=False),
            nn.BatchNorm2d(internal),
            _activation(internal, prelu),
        )
        self.main = nn.Sequential(
            nn.Conv2d(internal, internal, 3, padding=1),
            nn.BatchNorm2d(internal),
            _activation(internal, prelu),
        )
        self.expansion = nn.Sequential(
            nn.Conv2d(internal, out_channels, 1, bias=False),
            nn.BatchNorm2d(out_channels),
            nn.Dropout2d(dropout),
        )
        self.activation = _activation(out_channels, prelu)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, tuple[int, int]]:
        size = (x.shape[-2], x.shape[-1])
        pooled, indices = F.max_pool2d(x, kernel_size=2, stride=2, ceil_mode=True, return_indices=True)
        identity = F.pad(pooled, (0, 0, 0, 0, 0, self.extra_channels))
        # an odd size gets one zero row / column, so the strided convolution matches the ceil-mode pooling
        padded = F.pad(x, (0, size[1] % 2, 0, size[0] % 2))
        extension = self.expansion(self.main(self.projection(padded)))
        return self.activation(identity + extension), indices, size


class UpsamplingBottleneck(nn.Module):
    """An upsampling bottleneck of the decoder ("bottleneck4.0" and "bottleneck5.0" of Table 1).

    Main branch: 1x1 convolution (BN) to `out_channels`, then max-unpooling with the indices of the
    matching downsampling bottleneck. Extension: 1x1 projection to out_channels / 4 (BN, ReLU), a
    3x3 stride-2 transposed convolution (BN, ReLU) cropped to the stored size, 1x1 expansion (BN)
    and spatial dropout. Sum, then ReLU (the decoder uses no PReLU)."""

    def __init__(self, in_channels: int, out_channels: int, dropout: float = LATER_DROPOUT):
        super().__init__()
        internal = out_channels // REDUCTION
        self.shortcut = nn.Sequential(
            nn.Conv2d(in_channels, out_channels, 1, bias=False),
            nn.BatchNorm2d(out_channels),
        )
        self.projection = nn.Sequential(
            nn.Conv2d(in_channels, internal, 1, bias=False),
            nn.BatchNorm2d(internal),
            nn.ReLU(inplace=True),
        )
        # (h - 1) * 2 - 2 + 3 + 1 = 2h: always doubles; the crop then gives the pooled size exactly
        self.upsample = nn.Sequential(
            nn.ConvTranspose2d(internal, internal, 3, stride=2, padding=1, output_padding=1),
            nn.BatchNorm2d(internal),
        )
        self.upsample_activation = nn.ReLU(inplace=True)
        self.expansion = nn.Sequential(
            nn.Conv2d(internal, out_channels, 1, bias=False),
            nn.BatchNorm2d(out_channels),
            nn.Dropout2d(dropout),
        )
        self.activation = nn.ReLU(inplace=True)

    def forward(self, x: torch.Tensor, indices: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
        identity = unpool(self.shortcut(x), indices, size)
        extension = self.upsample_activation(_crop(self.upsample(self.projection(x)), size))
        return self.activation(identity + self.expansion(extension))


class ENet(nn.Module):
    """ENet (Paszke et al. 2016), as in the study's comparison with SegNet (thesis App. B.1.2,
    Fig. 2, Tables B.1 and B.3). Table 1 of the paper:

    initial block (16 ch, 1/2); stage 1: downsampling to 64 ch (1/4) and 4 bottlenecks; stage 2:
    downsampling to 128 ch (1/8) and 8 bottlenecks (regular, dilated 2, asymmetric 5, dilated 4,
    regular, dilated 8, asymmetric 5, dilated 16); stage 3: the same 8 again; stage 4: upsampling
    to 64 ch (stage-2 indices) and 2 bottlenecks; stage 5: upsampling to 16 ch (stage-1 indices)
    and 1 bottleneck; a 2x2 stride-2 transposed convolution gives `num_classes` logits at the input
    size. PReLU in stages 1-3, ReLU in 4-5; spatial dropout 0.01 in stage 1, 0.1 afterwards.
    Any input size works (see the module docstring for the deviations this needs).

    `branch_channels` describes `forward_with_tap`'s tap for the roughness branch: the channels of
    the features (stage 1's output) and of each unpooling step's indices (None: no indices)."""

    branch_channels: tuple[int, list[int | None]]

    def __init__(self, num_classes: int, in_channels: int = 3, preprocessing: str = "unit"):
        super().__init__()
        if num_classes < 1:
            raise ValueError(f"num_classes must be positive, got {num_classes}")
        self.num_classes = num_classes
        self.input_convention = InputConvention(preprocessing)   # RGB in [0, 1] -> the weights' convention
        self.initial = InitialBlock(in_channels, 16)
        self.stage1_down = DownsamplingBottleneck(16, 64, dropout=STAGE_1_DROPOUT)
        self.stage1 = nn.Sequential(*[RegularBottleneck(64, dropout=STAGE_1_DROPOUT) for _ in range(4)])
        self.stage2_down = DownsamplingBottleneck(64, 128)
        self.stage2 = nn.Sequential(*[RegularBottleneck(128, kind, dilation) for kind, dilation in STAGE_2_3_LAYOUT])
        self.stage3 = nn.Sequential(*[RegularBottleneck(128, kind, dilation) for kind, dilation in STAGE_2_3_LAYOUT])
        self.stage4_up = UpsamplingBottleneck(128, 64)
        self.stage4 = nn.Sequential(*[RegularBottleneck(64, prelu=False) for _ in range(2)])
        self.stage5_up = UpsamplingBottleneck(64, 16)
        self.stage5 = RegularBottleneck(16, prelu=False)
        self.classifier = nn.ConvTranspose2d(16, num_classes, 2, stride=2)
        self.branch_channels = (64, [16, None])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.forward_with_tap(x)[0]

    def tap(self, x: torch.Tensor) -> BranchTap:
        """The roughness branch's tap: stage 1's output (64 ch, 1/4 resolution) with the stage-1
        pooling indices (16 ch) and the 1/2-resolution size they were pooled from, then
        (None, (H, W)) for the last step, which has no indices. Runs only the initial block and stage 1."""
        input_size = (x.shape[-2], x.shape[-1])
        x, indices1, size1 = self.stage1_down(self.initial(self.input_convention(x)))
        return BranchTap(self.stage1(x), [(indices1, size1), (None, input_size)])

    def forward_with_tap(self, x: torch.Tensor) -> tuple[torch.Tensor, BranchTap]:
        """Logits (N, num_classes, H, W) and the roughness branch's tap from one pass."""
        tap = self.tap(x)
        (indices1, size1), (_, input_size) = tap.unpool_steps
        x, indices2, size2 = self.stage2_down(tap.features)
        x = self.stage3(self.stage2(x))
        x = self.stage4(self.stage4_up(x, indices2, size2))
        x = self.stage5(self.stage5_up(x, indices1, size1))
        return _crop(self.classifier(x), input_size), tap
