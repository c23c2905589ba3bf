"""ENet (Paszke, Chaurasia, Kim, Culurciello 2016, "ENet: A Deep Neural Network Architecture for
Real-Time Semantic Segmentation"), the lighter of the two segmentation networks the study compares
with SegNet (thesis App. B.1.2; Fig. 2, Tables B.1 and B.3).

The layout is the paper's Table 1, built from the blocks of its Fig. 2. Conventions of src/models
(see layers.py): each BatchNorm2d directly follows its Conv2d / ConvTranspose2d inside an
nn.Sequential, so that BN folding can merge every pair; pooling indices come from plain
F.max_pool2d(return_indices=True) and are consumed only by `layers.unpool`.

Layouts. App. B.1.2 notes that both networks and their pre-trained weights are open source in
Caffe; the published ENets differ from the paper's description, and from each other, in a few
structural choices (`ENetLayout`), so each has a layout that holds its weights exactly
(`ENET_LAYOUTS`, `models.enet.layout`):
- `torch` (default): the authors' Torch reference, with the deviations under Sizes; trained here.
- `caffe`: TimoSaemann/ENet (Cityscapes, 19 classes; prototxts/enet_deploy.prototxt): a bias on the
  initial convolution and BN over all 16 channels of the initial concatenation; the downsampling
  shortcut is max-pool -> 1x1 conv -> BN instead of zero channels; the asymmetric 5x1 and 1x5 pad 1
  on both axes (Caffe's `pad: 1`: the 5x1 gives H - 2 rows and W + 2 columns, the 1x5 H x W again);
  a 2x2 stride-2 upsampling transposed convolution.
- `pytorch_enet`: davidtvs/PyTorch-ENet (its CamVid and Cityscapes checkpoints; models/enet.py): a
  3x3 stride-2 pad-1 initial max-pool and BN over all 16 channels; floor-mode pooling; an
  activation after every BN, the expansion's included (except in the upsampling bottleneck), and
  BN + activation between the 5x1 and the 1x5; internal width in / 4 in the down- and upsampling
  bottlenecks (out / 4 in the others); a 2x2 stride-2 upsampling transposed convolution; a 3x3
  stride-2 pad-1 transposed classifier; no convolution has a bias.

All use PReLU with one slope per channel in the encoder (PyTorch-ENet's single slope per layer
loads broadcast, which is exact; Caffe's PReLU is per channel by default) and ReLU in the decoder.
A BN over the initial concatenation is per channel, so it is the BN after the convolution branch
(inside its Sequential, foldable) plus a `layers.StandaloneBatchNorm2d` on the 3 pooled channels,
which `fold_batchnorm` turns into the per-channel affine map it is in eval mode.

Sizes. Any input size works in every layout:
- `torch` and `caffe` pool in ceil mode; the 2x2 stride-2 convolution of a downsampling bottleneck
  sees its input zero-padded by one row / column when the size is odd, so that both branches of
  every block agree. Caffe's own ENet only runs where they agree anyway (both halve an even size:
  inputs whose half size is divisible by 4, i.e. multiples of 8), where the padding and the crops
  below change nothing. The `caffe` asymmetric convolutions need at least 3 rows at 1/8 (input
  height >= 17), as in Caffe;
- `pytorch_enet` pools in floor mode, as PyTorch-ENet does (its 3x3 pad-1 initial pool and its 2x2
  strided convolution give the same floor / ceil sizes as the branches beside them); its 2x2
  transposed convolution has output_padding 1 and is cropped, which equals PyTorch-ENet's
  `output_size` (the extra row and column hold only what the bias gives);
- transposed convolutions always give at least the size the matching pooling saw and are cropped
  to it, which equals choosing output_padding per size but survives BN folding.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from src.core.config.models import ENET_LAYOUT_NAMES
from src.models.layers import BranchTap, StandaloneBatchNorm2d, tap_depth, unpool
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


@dataclass(frozen=True)
class ENetLayout:
    """The structural choices in which the published ENets differ (the module docstring's table);
    the defaults are the authors' Torch reference (`torch`)."""

    initial_pool: int = 2            # the initial block's max-pool: 2 (2x2 stride 2) or 3 (3x3 stride 2 pad 1)
    initial_bias: bool = False       # the initial block's convolution has a bias
    concat_norm: bool = False        # BN over all 16 channels of the initial concatenation (else the 13 convolved)
    ceil_mode: bool = True           # pooling rounds up (odd sizes: strided convs see a zero row / column) or down
    conv_bias: bool = True           # the main, the transposed and the classifier convolutions have a bias
    asymmetric_padding: int | None = None   # None: 5x1 pad (2, 0), 1x5 pad (0, 2); n: pad n on both axes of both
    asymmetric_norm: bool = False    # BN + activation between the 5x1 and the 1x5
    expansion_activation: bool = False   # an activation after the expansion's BN (regular, downsampling)
    pooled_shortcut: str = "zeros"   # the downsampling shortcut after the max-pool: "zeros" or "conv" (1x1, BN)
    internal_of: str = "out"         # a down/upsampling bottleneck's internal width: "out" / 4 or "in" / 4
    upsampling_kernel: int = 3       # the upsampling bottleneck's stride-2 transposed conv: 3 (pad 1) or 2
    classifier_kernel: int = 2       # the final stride-2 transposed conv: 2 or 3 (pad 1)

    def __post_init__(self) -> None:
        for key, value, allowed in (("initial_pool", self.initial_pool, (2, 3)),
                                    ("pooled_shortcut", self.pooled_shortcut, ("zeros", "conv")),
                                    ("internal_of", self.internal_of, ("out", "in")),
                                    ("upsampling_kernel", self.upsampling_kernel, (2, 3)),
                                    ("classifier_kernel", self.classifier_kernel, (2, 3))):
            if value not in allowed:
                raise ValueError(f"ENetLayout.{key} {value!r}: one of {allowed}")
        if not self.ceil_mode and (self.initial_pool == 2 or self.upsampling_kernel == 3):
            raise ValueError("floor-mode pooling needs the 3x3 initial pool (a 2x2 one loses the odd row the "
                             "convolution keeps) and the 2x2 upsampling transposed conv (a 3x3 one cannot add it back)")


ENET_LAYOUTS = {
    "torch": ENetLayout(),
    "caffe": ENetLayout(initial_bias=True, concat_norm=True, asymmetric_padding=1, pooled_shortcut="conv",
                        upsampling_kernel=2),
    "pytorch_enet": ENetLayout(initial_pool=3, concat_norm=True, ceil_mode=False, conv_bias=False,
                               asymmetric_norm=True, expansion_activation=True, internal_of="in",
                               upsampling_kernel=2, classifier_kernel=3),
}
assert tuple(ENET_LAYOUTS) == ENET_LAYOUT_NAMES, "src/core/config/models.py names the layouts"   # noqa: S101
TORCH_LAYOUT = ENET_LAYOUTS["torch"]


def _activation(channels: int, prelu: bool) -> nn.Module:
    """PReLU (one slope per channel) in the encoder, ReLU in the decoder (Sec. 4.2 of the paper)."""
    return nn.PReLU(channels) if prelu else nn.ReLU(inplace=True)


def _crop(x: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    return x[:, :, : size[0], : size[1]]


def _transposed(in_channels: int, out_channels: int, kernel: int, bias: bool, extra_row: bool) -> nn.ConvTranspose2d:
    """A stride-2 transposed convolution that gives at least the size to crop to: 3x3 pad 1 with
    output_padding 1 ((h - 1) * 2 - 2 + 3 + 1 = 2h), or 2x2 (2h; `extra_row`: 2h + 1, the odd size a
    floor-mode pooling came from, its last row and column holding only the bias)."""
    if kernel == 3:
        return nn.ConvTranspose2d(in_channels, out_channels, 3, stride=2, padding=1, output_padding=1, bias=bias)
    return nn.ConvTranspose2d(in_channels, out_channels, 2, stride=2, output_padding=int(extra_row), bias=bias)


def _expansion(internal: int, channels: int, dropout: float, activation: nn.Module | None) -> nn.Sequential:
    """The 1x1 expansion back to `channels`: conv (no bias), BN, [activation,] spatial dropout."""
    return nn.Sequential(nn.Conv2d(internal, channels, 1, bias=False), nn.BatchNorm2d(channels),
                         *([activation] if activation is not None else []), nn.Dropout2d(dropout))


class InitialBlock(nn.Module):
    """The initial block (Fig. 2a; first row of Table 1): a 3x3 stride-2 convolution with 13 filters
    next to a stride-2 max-pool of the input, concatenated to 16 channels at half resolution.

    Deviation of the `torch` layout: the paper normalises the concatenation; here BN acts on the
    convolution branch only (so it folds into the convolution, and no BN follows a concat). The
    published layouts (`concat_norm`) normalise all 16 channels: the pooled ones by a
    StandaloneBatchNorm2d. PReLU on all 16 channels."""

    def __init__(self, in_channels: int = 3, out_channels: int = 16, layout: ENetLayout = TORCH_LAYOUT):
        super().__init__()
        conv_channels = out_channels - in_channels
        if conv_channels <= 0:
            raise ValueError(f"the initial block needs more output ({out_channels}) than input ({in_channels}) "
                             "channels")
        self.conv = nn.Sequential(
            nn.Conv2d(in_channels, conv_channels, 3, stride=2, padding=1, bias=layout.initial_bias),
            nn.BatchNorm2d(conv_channels),
        )
        # the pooled channels' share of a BN over the concatenation (per channel, so exactly that)
        self.pool_norm = StandaloneBatchNorm2d(in_channels) if layout.concat_norm else None
        self.activation = nn.PReLU(out_channels)
        self.pool_kernel, self.ceil_mode = layout.initial_pool, layout.ceil_mode

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # both branches give ceil(H/2) x ceil(W/2)
        pooled = F.max_pool2d(x, self.pool_kernel, stride=2, padding=(self.pool_kernel - 1) // 2,
                              ceil_mode=self.ceil_mode)
        if self.pool_norm is not None:
            pooled = self.pool_norm(pooled)
        return self.activation(torch.cat([self.conv(x), pooled], dim=1))


class RegularBottleneck(nn.Module):
    """A non-downsampling bottleneck module (Fig. 2b): the rows "bottleneck", "dilated N" and
    "asymmetric 5" of Table 1.

    Extension: 1x1 projection to channels / 4 (BN, activation), the main convolution (a regular
    3x3, a 3x3 dilated by `dilation`, or a 5x1 followed by a 1x5, then BN, activation), 1x1
    expansion back to `channels` (BN) and spatial dropout; it is added to the identity branch and
    the sum goes through the activation. Projections carry no bias, as in the paper. The layout
    sets the asymmetric pair's padding and whether a BN sits between them, the main convolutions'
    bias, and whether an activation follows the expansion's BN."""

    def __init__(self, channels: int, kind: str = "regular", dilation: int = 1, dropout: float = LATER_DROPOUT,
                 prelu: bool = True, layout: ENetLayout = TORCH_LAYOUT):
        super().__init__()
        internal = channels // REDUCTION
        bias = layout.conv_bias
        if kind == "regular":
            main: list[nn.Module] = [nn.Conv2d(internal, internal, 3, padding=1, bias=bias)]
        elif kind == "dilated":
            main = [nn.Conv2d(internal, internal, 3, padding=dilation, dilation=dilation, bias=bias)]
        elif kind == "asymmetric":
            pad = layout.asymmetric_padding
            first, second = ((2, 0), (0, 2)) if pad is None else ((pad, pad), (pad, pad))
            main = [
                nn.Conv2d(internal, internal, (5, 1), padding=first, bias=bias),
                nn.Conv2d(internal, internal, (1, 5), padding=second, bias=bias),
            ]
            if layout.asymmetric_norm:
                main[1:1] = [nn.BatchNorm2d(internal), _activation(internal, prelu)]
        else:
            raise ValueError(f"unknown bottleneck kind {kind!r} (regular, dilated or asymmetric)")
        self.kind, self.dilation = kind, dilation
        self.projection = nn.Sequential(
            nn.Conv2d(channels, internal, 1, bias=False),
            nn.BatchNorm2d(internal),
            _activation(internal, prelu),
        )
        self.main = nn.Sequential(*main, nn.BatchNorm2d(internal), _activation(internal, prelu))
        self.expansion = _expansion(internal, channels, dropout,
                                    _activation(channels, prelu) if layout.expansion_activation else None)
        self.activation = _activation(channels, prelu)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.activation(x + self.expansion(self.main(self.projection(x))))


class DownsamplingBottleneck(nn.Module):
    """A downsampling bottleneck (Fig. 2b with the max-pooling; "bottleneck1.0" and "bottleneck2.0"
    of Table 1).

    Main branch: 2x2 stride-2 max-pooling that keeps its indices, then zero channels up to
    `out_channels` (the `caffe` layout: a 1x1 convolution and BN instead). Extension: the 1x1
    projection is replaced by a 2x2 stride-2 convolution to out_channels / 4 (the layout may take
    in_channels / 4), then as in a regular bottleneck (3x3 convolution, 1x1 expansion, spatial
    dropout). `forward` returns the output, the pooling indices and the size that was pooled, for
    the decoder."""

    def __init__(self, in_channels: int, out_channels: int, dropout: float = LATER_DROPOUT, prelu: bool = True,
                 layout: ENetLayout = TORCH_LAYOUT):
        super().__init__()
        if out_channels < in_channels:
            raise ValueError(f"a downsampling bottleneck widens: {in_channels} -> {out_channels}")
        internal = (out_channels if layout.internal_of == "out" else in_channels) // REDUCTION
        self.extra_channels = out_channels - in_channels
        self.ceil_mode = layout.ceil_mode
        self.projection = nn.Sequential(
            nn.Conv2d(in_channels, internal, 2, stride=2, bias=False),
            nn.BatchNorm2d(internal),
            _activation(internal, prelu),
        )
        self.main = nn.Sequential(
            nn.Conv2d(internal, internal, 3, padding=1, bias=layout.conv_bias),
            nn.BatchNorm2d(internal),
            _activation(internal, prelu),
        )
        self.expansion = _expansion(internal, out_channels, dropout,
                                    _activation(out_channels, prelu) if layout.expansion_activation else None)
        self.shortcut = nn.Sequential(
            nn.Conv2d(in_channels, out_channels, 1, bias=False),
            nn.BatchNorm2d(out_channels),
        ) if layout.pooled_shortcut == "conv" else None
        self.activation = _activation(out_channels, prelu)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, tuple[int, int]]:
        size = (x.shape[-2], x.shape[-1])
        pooled, indices = F.max_pool2d(x, kernel_size=2, stride=2, ceil_mode=self.ceil_mode, return_indices=True)
        if self.shortcut is not None:
            identity = self.shortcut(pooled)
        else:
            identity = F.pad(pooled, (0, 0, 0, 0, 0, self.extra_channels))
        if self.ceil_mode:
            # an odd size gets one zero row / column, so the strided convolution matches the ceil-mode pooling
            x = F.pad(x, (0, size[1] % 2, 0, size[0] % 2))
        extension = self.expansion(self.main(self.projection(x)))
        return self.activation(identity + extension), indices, size


class UpsamplingBottleneck(nn.Module):
    """An upsampling bottleneck of the decoder ("bottleneck4.0" and "bottleneck5.0" of Table 1).

    Main branch: 1x1 convolution (BN) to `out_channels`, then max-unpooling with the indices of the
    matching downsampling bottleneck. Extension: 1x1 projection to out_channels / 4 (BN, ReLU; the
    layout may take in_channels / 4), a stride-2 transposed convolution (3x3, or 2x2 in the
    published layouts; BN, ReLU) cropped to the stored size, 1x1 expansion (BN) and spatial dropout.
    Sum, then ReLU (the decoder uses no PReLU)."""

    def __init__(self, in_channels: int, out_channels: int, dropout: float = LATER_DROPOUT,
                 layout: ENetLayout = TORCH_LAYOUT):
        super().__init__()
        internal = (out_channels if layout.internal_of == "out" else in_channels) // REDUCTION
        self.shortcut = nn.Sequential(
            nn.Conv2d(in_channels, out_channels, 1, bias=False),
            nn.BatchNorm2d(out_channels),
        )
        self.projection = nn.Sequential(
            nn.Conv2d(in_channels, internal, 1, bias=False),
            nn.BatchNorm2d(internal),
            nn.ReLU(inplace=True),
        )
        # at least the pooled size (2h, or 2h + 1 after floor-mode pooling); the crop then gives it exactly
        self.upsample = nn.Sequential(
            _transposed(internal, internal, layout.upsampling_kernel, layout.conv_bias, not layout.ceil_mode),
            nn.BatchNorm2d(internal),
        )
        self.upsample_activation = nn.ReLU(inplace=True)
        self.expansion = _expansion(internal, out_channels, dropout, None)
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
    and 1 bottleneck; a stride-2 transposed convolution gives `num_classes` logits at the input
    size. PReLU in stages 1-3, ReLU in 4-5; spatial dropout 0.01 in stage 1, 0.1 afterwards.
    `layout` (a name of ENET_LAYOUTS, or an ENetLayout) picks whose published structure the blocks
    follow, so that those weights load exactly (see the module docstring); any input size works.

    `branch_channels[at]` describes `forward_with_tap`'s tap `at` (layers.TAPS) for the roughness
    branch: the channels of the features and of each unpooling step's indices (None: no indices),
    deepest first; the same in every layout. ENet has no plain pooling layers: a downsampling
    bottleneck pools, and a tap reads the end of the stage it opens (see `tap`)."""

    branch_channels: dict[str, tuple[int, list[int | None]]]

    def __init__(self, num_classes: int, in_channels: int = 3, preprocessing: str = "unit",
                 layout: str | ENetLayout = "torch"):
        super().__init__()
        if num_classes < 1:
            raise ValueError(f"num_classes must be positive, got {num_classes}")
        if isinstance(layout, str) and layout not in ENET_LAYOUTS:
            raise ValueError(f"unknown ENet layout '{layout}' (known: {', '.join(ENET_LAYOUTS)})")
        chosen = ENET_LAYOUTS[layout] if isinstance(layout, str) else layout
        self.layout = chosen
        self.layout_name = next((name for name, known in ENET_LAYOUTS.items() if known == chosen), "custom")
        self.num_classes = num_classes
        self.input_convention = InputConvention(preprocessing)   # RGB in [0, 1] -> the weights' convention
        self.initial = InitialBlock(in_channels, 16, layout=chosen)
        self.stage1_down = DownsamplingBottleneck(16, 64, dropout=STAGE_1_DROPOUT, layout=chosen)
        self.stage1 = nn.Sequential(*[RegularBottleneck(64, dropout=STAGE_1_DROPOUT, layout=chosen) for _ in range(4)])
        self.stage2_down = DownsamplingBottleneck(64, 128, layout=chosen)
        self.stage2 = nn.Sequential(*[RegularBottleneck(128, kind, dilation, layout=chosen)
                                      for kind, dilation in STAGE_2_3_LAYOUT])
        self.stage3 = nn.Sequential(*[RegularBottleneck(128, kind, dilation, layout=chosen)
                                      for kind, dilation in STAGE_2_3_LAYOUT])
        self.stage4_up = UpsamplingBottleneck(128, 64, layout=chosen)
        self.stage4 = nn.Sequential(*[RegularBottleneck(64, prelu=False, layout=chosen) for _ in range(2)])
        self.stage5_up = UpsamplingBottleneck(64, 16, layout=chosen)
        self.stage5 = RegularBottleneck(16, prelu=False, layout=chosen)
        # the initial block gives ceil(H / 2): doubling it reaches H in every layout, then the crop
        self.classifier = _transposed(16, num_classes, chosen.classifier_kernel, chosen.conv_bias, False)
        # pool2: stage 1's output, its indices pooled 16 channels; pool3: stage 2's, its indices 64 channels
        self.branch_channels = {"pool2": (64, [16, None]), "pool3": (128, [64, 16, None])}

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.forward_with_tap(x)[0]

    def tap(self, x: torch.Tensor, at: str = "pool2") -> BranchTap:
        """The roughness branch's tap, at the end of the stage whose downsampling bottleneck is the
        pooling layer `at` names (ENet's equivalent of SegNet's pool<n>: the study put the branch on
        ENet's stage 1, Sec. III-B):
        - pool2 (the study's): stage 1's output (64 ch, 1/4 resolution) with the stage-1 pooling indices
          (16 ch) and the 1/2-resolution size they were pooled from; runs the initial block and stage 1;
        - pool3: stage 2's output (128 ch, 1/8 resolution, after its 8 bottlenecks) with the stage-2
          indices (64 ch) and the 1/4-resolution size, then stage 1's; runs stage 2 as well.
        Then (None, (H, W)) for the last step, which has no indices: the initial block's halving is a
        strided convolution beside a pooling whose indices ENet does not keep."""
        depth = tap_depth(at)
        input_size = (x.shape[-2], x.shape[-1])
        x, indices1, size1 = self.stage1_down(self.initial(self.input_convention(x)))
        x = self.stage1(x)
        steps = [(indices1, size1), (None, input_size)]
        if depth == 3:
            x, indices2, size2 = self.stage2_down(x)
            x = self.stage2(x)
            steps.insert(0, (indices2, size2))
        return BranchTap(x, steps)

    def tap_layers(self, at: str = "pool2") -> list[nn.Module]:
        """The layers `tap` runs: what learns with the branch when it is trained from scratch (Fig. 6)."""
        layers = [self.input_convention, self.initial, self.stage1_down, self.stage1]
        return layers + ([self.stage2_down, self.stage2] if tap_depth(at) == 3 else [])

    def forward_with_tap(self, x: torch.Tensor, at: str = "pool2") -> tuple[torch.Tensor, BranchTap]:
        """Logits (N, num_classes, H, W) and the roughness branch's tap at `at` from one pass (the same
        logits at every tap)."""
        tap = self.tap(x, at)
        *deeper, (indices1, size1), (_, input_size) = tap.unpool_steps
        if deeper:                                   # pool3: the tap ran stage 2
            [(indices2, size2)] = deeper
            x = tap.features
        else:
            x, indices2, size2 = self.stage2_down(tap.features)
            x = self.stage2(x)
        x = self.stage3(x)
        x = self.stage4(self.stage4_up(x, indices2, size2))
        x = self.stage5(self.stage5_up(x, indices1, size1))
        return _crop(self.classifier(x), input_size), tap
