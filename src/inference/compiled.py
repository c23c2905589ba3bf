"""torch.compile for CPU inference (docs/performance.md): the BN-folded network (App. A) in channels_last,
compiled by inductor with freezing (weights become constants, prepacked for oneDNN, convolution and
activation fused). With winograd="wide", the wide 3x3 convolutions run as Winograd F(2x2, 3x3) GEMMs
(src.inference.winograd; "everywhere": all 3x3 convolutions, for accuracy checks). The fastest fp32
path measured (benchmarks/inference.py): ENet + roughness 2.1x eager at 192x384 (no layer of it is
wide enough for Winograd), SegNet 1.4x at 256x512 with Winograd.
The first call of each input size compiles (tens of seconds on 2 cores)."""

from __future__ import annotations

import torch
from torch import nn

from src.inference.winograd import with_winograd
from src.models.fold import fold_batchnorm


class CompiledNetwork(nn.Module):
    """`model` folded, `winograd`'s convolutions made Winograd ones (src.inference.winograd.CHOICES) and
    compiled; called like it, on images in any memory format."""

    def __init__(self, model: nn.Module, winograd: str = "none"):
        super().__init__()
        network = with_winograd(fold_batchnorm(model), winograd)
        self.network = torch.compile(network.to(memory_format=torch.channels_last))

    def forward(self, images: torch.Tensor):
        import torch._inductor.config as inductor  # here: importing inductor is slow and warns

        with inductor.patch(freezing=True):    # a compile this call triggers freezes its weights
            return self.network(images.contiguous(memory_format=torch.channels_last))
