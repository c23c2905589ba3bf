"""torch.compile for CPU inference (issue 7): the BN-folded network (App. A) in channels_last,
compiled by inductor with freezing (weights become constants, prepacked for oneDNN, convolution and
activation fused). The fastest fp32 path measured for ENet + roughness (benchmarks/inference.py:
2.1x eager at 192x384). The first call of each input size compiles (tens of seconds on 2 cores)."""

from __future__ import annotations

import torch
from torch import nn

from src.models.fold import fold_batchnorm


class CompiledNetwork(nn.Module):
    """`model` folded and compiled; called like it, on images in any memory format."""

    def __init__(self, model: nn.Module):
        super().__init__()
        self.network = torch.compile(fold_batchnorm(model).to(memory_format=torch.channels_last))

    def forward(self, images: torch.Tensor):
        import torch._inductor.config as inductor  # here: importing inductor is slow and warns

        with inductor.patch(freezing=True):    # a compile this call triggers freezes its weights
            return self.network(images.contiguous(memory_format=torch.channels_last))
