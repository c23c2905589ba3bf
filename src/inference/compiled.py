"""torch.compile for CPU inference (docs/performance.md): the BN-folded network (App. A) in channels_last,
compiled by inductor with freezing (weights become constants, prepacked for oneDNN, convolution and
activation fused). With winograd="wide", the wide 3x3 convolutions run as Winograd F(2x2, 3x3) GEMMs
(src.inference.winograd; "everywhere": all 3x3 convolutions, for accuracy checks). The fastest fp32
path measured (benchmarks/inference.py): ENet + roughness 2.1x eager at 192x384 (no layer of it is
wide enough for Winograd), SegNet 1.4x at 256x512 with Winograd.
The first call of each input size compiles (tens of seconds on 2 cores).

`AheadOfTimeNetwork` compiles the same folded channels_last network ahead of time with AOTInductor
(torch.export, then inductor with freezing into a shared library per input size): the same kernels, but
called from C++ without Dynamo's guards or the Python wrapper between them, which on ENet's ~100 small
kernels is measured (benchmarks/inference.py, path aot_compiled) to be worth a fifth of its time."""

from __future__ import annotations

import tempfile
from pathlib import Path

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


class AheadOfTimeNetwork(nn.Module):
    """`model` folded, in channels_last, compiled by AOTInductor for each input shape it is called with
    (the first call of a shape compiles: tens of seconds); outputs as `model`'s (a tensor or a tuple)."""

    def __init__(self, model: nn.Module):
        super().__init__()
        self.network = fold_batchnorm(model).to(memory_format=torch.channels_last)
        self._workdir = tempfile.TemporaryDirectory(prefix="tsre-aot-")
        self._compiled: dict[tuple[int, ...], object] = {}

    def _compile(self, images: torch.Tensor):
        import torch._inductor.config as inductor

        package = Path(self._workdir.name) / f"{'x'.join(map(str, images.shape))}.pt2"
        with torch.inference_mode():
            exported = torch.export.export(self.network, (images,))
        with inductor.patch(freezing=True):
            torch._inductor.aoti_compile_and_package(exported, package_path=str(package))
        return torch._inductor.aoti_load_package(str(package))

    def forward(self, images: torch.Tensor):
        images = images.contiguous(memory_format=torch.channels_last)
        shape = tuple(images.shape)
        if shape not in self._compiled:
            self._compiled[shape] = self._compile(images)
        outputs = self._compiled[shape](images)      # a tensor, or a list of them for several outputs
        if isinstance(outputs, torch.Tensor):
            return outputs
        return outputs[0] if len(outputs) == 1 else tuple(outputs)
