"""Winograd F(2x2, 3x3) convolution for CPU inference (docs/performance.md; Lavin & Gray 2016, "Fast Algorithms for
Convolutional Neural Networks"). A 3x3 convolution computes each 2x2 block of outputs from a 4x4 tile of
inputs with 16 multiplications per channel pair instead of 36: Y = A^T [(G g G^T) * (B^T d B)] A.
Summed over the input channels, the 16 elementwise products become 16 GEMMs (tiles x C) @ (C x K), so a
wide layer runs 2.25x fewer multiply-adds than the direct convolution. The input and output transforms
are only additions, but they cost memory traffic proportional to the image, not to the channels: the
method pays where the channels are wide and the image small (SegNet's deeper VGG stages), and is used
only there (`pays_off`, the rule measured by benchmarks/winograd.py).

Written for torch.compile (src.inference.compiled), which fuses the transforms into a few vectorised
loops; the tensors are handled as NHWC views so the channels are the contiguous, vectorised dimension."""

from __future__ import annotations

import copy

import torch
from torch import nn
from torch.nn import functional

# G of F(2x2, 3x3): the kernel's 3 taps per axis to the tile's 4 points
KERNEL_TRANSFORM = ((1.0, 0.0, 0.0), (0.5, 0.5, 0.5), (0.5, -0.5, 0.5), (0.0, 0.0, 1.0))
# Winograd pays where one side of a layer has >= WIDE_CHANNELS and the other >= NARROW_CHANNELS (measured per
# SegNet layer on a 2-core AVX-512 CPU: the GEMMs' work grows with in x out channels, the transforms' with in + out)
WIDE_CHANNELS, NARROW_CHANNELS = 256, 128
CHOICES = ("none", "wide", "everywhere")     # which convolutions `with_winograd` replaces


def _input_transform(d: list[torch.Tensor]) -> list[torch.Tensor]:
    """B^T applied along one axis of a tile: 4 input points -> 4 transformed points."""
    return [d[0] - d[2], d[1] + d[2], d[2] - d[1], d[1] - d[3]]


def _output_transform(m: list[torch.Tensor]) -> list[torch.Tensor]:
    """A^T applied along one axis: 4 transformed points -> the 2 outputs."""
    return [m[0] + m[1] + m[2], m[1] - m[2] - m[3]]


def transformed_kernel(weight: torch.Tensor) -> torch.Tensor:
    """G g G^T for every (output, input) channel pair, laid out as 16 matrices C x K (computed in float64)."""
    g = torch.tensor(KERNEL_TRANSFORM, dtype=torch.float64)
    u = torch.einsum("ij,kcjl,ml->imck", g, weight.detach().double(), g)     # 4, 4, C, K
    return u.reshape(16, *u.shape[2:]).to(weight.dtype).contiguous()


def supports(conv: nn.Module) -> bool:
    """Whether `conv` is a plain 3x3 convolution this module computes: stride 1, 'same' zero padding, no
    dilation or groups."""
    return (
        type(conv) is nn.Conv2d
        and conv.kernel_size == (3, 3)
        and conv.stride == (1, 1)
        and conv.padding == (1, 1)
        and conv.dilation == (1, 1)
        and conv.groups == 1
        and conv.padding_mode == "zeros"
    )


class WinogradConv2d(nn.Module):
    """`conv` (see `supports`) computed by F(2x2, 3x3); the same input and output shapes."""

    def __init__(self, conv: nn.Conv2d):
        super().__init__()
        if not supports(conv):
            raise ValueError(f"Winograd F(2x2, 3x3) needs a 3x3, stride-1, padding-1 convolution, got {conv}")
        self.register_buffer("kernel", transformed_kernel(conv.weight))
        bias = conv.bias if conv.bias is not None else torch.zeros(conv.out_channels)
        self.register_buffer("bias", bias.detach().clone())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        batch, channels, height, width = x.shape
        rows, cols = (height + 1) // 2, (width + 1) // 2                          # 2x2 output blocks
        # NHWC, zero-padded so that the 4x4 tiles at stride 2 cover every output block
        image = functional.pad(x.permute(0, 2, 3, 1), (0, 0, 1, 2 * cols + 1 - width, 1, 2 * rows + 1 - height))
        # B^T d B: points[4 i + j] holds tile point (i, j) of every block, (batch, rows, cols, C)
        along_rows = _input_transform([image[:, i:i + 2 * rows:2] for i in range(4)])
        points = [point for row in along_rows
                  for point in _input_transform([row[:, :, j:j + 2 * cols:2] for j in range(4)])]
        # the elementwise product with G g G^T, summed over input channels: one GEMM per tile point
        products = [torch.mm(point.reshape(-1, channels), kernel).view(batch, rows, cols, -1)
                    for point, kernel in zip(points, self.kernel, strict=True)]
        # A^T m A: first over i for each j, then over j, giving output (p, q) of every block
        over_i = [_output_transform(products[j::4]) for j in range(4)]            # over_i[j][p]
        output_rows = [torch.stack(_output_transform([over_i[j][p] for j in range(4)]), dim=3)
                       .reshape(batch, rows, 2 * cols, -1) for p in range(2)]     # (q interleaved with cols)
        y = torch.stack(output_rows, dim=2).reshape(batch, 2 * rows, 2 * cols, -1)[:, :height, :width]
        return (y + self.bias).permute(0, 3, 1, 2)


def pays_off(conv: nn.Conv2d) -> bool:
    """Whether a supported convolution is wide enough for Winograd to be faster (the measured rule above)."""
    narrow, wide = sorted((conv.in_channels, conv.out_channels))
    return narrow >= NARROW_CHANNELS and wide >= WIDE_CHANNELS


def with_winograd(model: nn.Module, which: str = "wide") -> nn.Module:
    """A copy of `model` whose supported convolutions are WinogradConv2d ones: those where it pays off
    ("wide"), all of them ("everywhere") or none ("none", a plain copy)."""
    if which not in CHOICES:
        raise ValueError(f"unknown Winograd choice '{which}': choose {', '.join(CHOICES)}")
    model = copy.deepcopy(model)
    for parent in list(model.modules()):
        for name, child in parent.named_children():
            if which != "none" and supports(child) and (which == "everywhere" or pays_off(child)):
                setattr(parent, name, WinogradConv2d(child))
    return model
