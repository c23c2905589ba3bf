"""TimoSaemann/ENet's Caffe files, made for the tests without Caffe and without the published weights:
its prototxts' layer names, types, bottoms and parameters (enet_deploy.prototxt with BN and
SpatialDropout Python layers, or enet_deploy_final.prototxt as BN-absorber-enet.py leaves it: a bias
on every convolution, BN only after the concat and the deconvolutions, no dropout, the Eltwise
bottoms reordered), random blobs, written with tests/models/caffe_files.py's protobuf writer.

Each layer is a caffe_files.Spec whose `values` hold what the tests' reference forward pass reads."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from tests.models.caffe_files import Spec, caffemodel, prototxt

STAGE_2_3 = (("regular", 1), ("dilated", 2), ("asymmetric", 1), ("dilated", 4), ("regular", 1), ("dilated", 8),
             ("asymmetric", 1), ("dilated", 16))


class _Builder:
    def __init__(self, seed: int, merged: bool, size: tuple[int, int]):
        self.rng = np.random.default_rng(seed)
        self.merged = merged
        self.specs = [Spec("data", "Input", [], ["data"],
                           f"input_param {{ shape {{ dim: 1 dim: 3 dim: {size[0]} dim: {size[1]} }} }}")]

    def add(self, spec: Spec) -> str:
        self.specs.append(spec)
        return spec.top[0]

    def conv(self, name: str, bottom: str, inputs: int, outputs: int, kernel=(1, 1), stride: int = 1, pad: int = 0,
             dilation: int = 1, bias: bool = False, deconv: bool = False, gain: float = 1.0) -> str:
        """`gain` < 1 for the expansions: the residual sums stay of the order of one through the net."""
        bias = bias or self.merged                       # BN-absorber-enet.py: add_bias_to_conv
        shape = (inputs, outputs, *kernel) if deconv else (outputs, inputs, *kernel)
        std = gain * math.sqrt(2.0 / (inputs * kernel[0] * kernel[1]))
        weight = self.rng.normal(0.0, std, shape).astype(np.float32)
        blobs = [weight]
        if bias:
            blobs.append(self.rng.normal(0.0, 0.1, outputs).astype(np.float32))
        geometry = (f"kernel_size: {kernel[0]}" if kernel[0] == kernel[1]
                    else f"kernel_h: {kernel[0]} kernel_w: {kernel[1]}")
        text = f"num_output: {outputs} bias_term: {'true' if bias else 'false'}"
        text += f" pad: {pad}" if pad else ""
        text += f" {geometry} stride: {stride}" + (f" dilation: {dilation}" if dilation > 1 else "")
        return self.add(Spec(name, "Deconvolution" if deconv else "Convolution", [bottom], [name],
                             f"convolution_param {{ {text} weight_filler {{ type: \"msra\" }} }}", blobs,
                             {"weight": weight, "bias": blobs[1] if bias else None, "stride": stride,
                              "pad": pad, "dilation": dilation}))

    def bn(self, name: str, bottom: str, channels: int, keep: bool = False) -> str:
        """caffe-segnet's BN (INFERENCE); in the merged form only where the absorber keeps it."""
        if self.merged and not keep:
            return bottom
        scale = self.rng.uniform(0.5, 1.5, channels).astype(np.float32)
        shift = self.rng.normal(0.0, 0.1, channels).astype(np.float32)
        return self.add(Spec(name, "BN", [bottom], [name], "bn_param { bn_mode: INFERENCE }",
                             [scale.reshape(1, -1, 1, 1), shift.reshape(1, -1, 1, 1)],
                             {"scale": scale, "shift": shift}))

    def act(self, name: str, bottom: str, channels: int, prelu: bool) -> str:
        if not prelu:
            return self.add(Spec(name, "ReLU", [bottom], [name]))
        slopes = self.rng.uniform(0.05, 0.4, channels).astype(np.float32)
        return self.add(Spec(name, "PReLU", [bottom], [name], "", [slopes], {"slopes": slopes}))

    def drop(self, name: str, bottom: str, p: float) -> str:
        if self.merged:
            return bottom
        param = f"{{\\'phase\\': \\'TEST\\', \\'p\\': \\'{p}\\'}}"          # as the published prototxt escapes it
        return self.add(Spec(name, "Python", [bottom], [name],
                             f'python_param {{ module: "spatial_dropout" layer: "SpatialDropoutLayer" '
                             f'param_str: "{param}" }}', values={"p": p}))

    def eltwise(self, name: str, extension: str, shortcut: str) -> str:
        bottoms = [shortcut, extension] if self.merged else [extension, shortcut]   # the absorber's order
        return self.add(Spec(name, "Eltwise", bottoms, [name]))

    def bottleneck(self, stage: int, number: int, bottom: str, inputs: int, outputs: int, kind: str = "regular",
                   dilation: int = 1, mask: str | None = None) -> tuple[str, str | None]:
        """A bottleneck as create_enet_prototxt.py names it; (top, the pooling mask of a downsampling one)."""
        tag, prelu, p = f"{stage}_{number}", stage <= 3, 0.01 if stage == 1 else 0.1
        internal = outputs // 4
        down, up = kind == "downsampling", kind == "upsampling"
        x = self.conv(f"conv{tag}_0", bottom, inputs, internal, (2, 2) if down else (1, 1), stride=2 if down else 1)
        x = self.act(f"prelu{tag}_0", self.bn(f"bn{tag}_0", x, internal), internal, prelu)
        if up:
            x = self.conv(f"deconv{tag}_1", x, internal, internal, (2, 2), stride=2, bias=True, deconv=True)
            x = self.bn(f"bn{tag}_1", x, internal, keep=True)
        elif kind == "asymmetric":
            x = self.conv(f"conv{tag}_1_a", x, internal, internal, (5, 1), pad=1)
            x = self.bn(f"bn{tag}_1", self.conv(f"conv{tag}_1", x, internal, internal, (1, 5), pad=1, bias=True),
                        internal)
        else:
            x = self.bn(f"bn{tag}_1", self.conv(f"conv{tag}_1", x, internal, internal, (3, 3), pad=dilation,
                                                dilation=dilation, bias=True), internal)
        x = self.act(f"prelu{tag}_1", x, internal, prelu)
        x = self.bn(f"bn{tag}_2", self.conv(f"conv{tag}_2", x, internal, outputs, gain=0.3), outputs)
        x = self.drop(f"drop{tag}_3", x, p)
        pool_mask = None
        shortcut = bottom
        if down:
            self.add(Spec(f"pool{tag}_4", "Pooling", [bottom], [f"pool{tag}_4", f"pool{tag}_4_mask"],
                          "pooling_param { pool: MAX kernel_size: 2 stride: 2 }"))
            pool_mask = f"pool{tag}_4_mask"
            shortcut = self.bn(f"bn{tag}_4", self.conv(f"conv{tag}_4", f"pool{tag}_4", inputs, outputs), outputs)
        elif up:
            shortcut = self.bn(f"bn{tag}_4", self.conv(f"conv{tag}_4", bottom, inputs, outputs), outputs)
            shortcut = self.add(Spec(f"upsample{tag}_4", "Upsample", [shortcut, mask], [f"upsample{tag}_4"],
                                     "upsample_param { scale: 2 }"))
        x = self.eltwise(f"eltwise{tag}_4", x, shortcut)
        return self.act(f"prelu{tag}_4", x, outputs, prelu), pool_mask


def enet_specs(size: tuple[int, int] = (48, 64), classes: int = 19, merged: bool = False, seed: int = 0
               ) -> list[Spec]:
    """TimoSaemann/ENet's deploy net (`merged`: the BN-absorbed final one) at `size`, random blobs."""
    b = _Builder(seed, merged, size)
    convolved = b.conv("conv0_1", "data", 3, 13, (3, 3), stride=2, pad=1, bias=True)
    b.add(Spec("pool0_1", "Pooling", ["data"], ["pool0_1"], "pooling_param { pool: MAX kernel_size: 2 stride: 2 }"))
    x = b.add(Spec("concat0_1", "Concat", [convolved, "pool0_1"], ["concat0_1"], "concat_param { axis: 1 }"))
    x = b.act("prelu0_1", b.bn("bn0_1", x, 16, keep=True), 16, prelu=True)
    x, mask1 = b.bottleneck(1, 0, x, 16, 64, "downsampling")
    for number in range(1, 5):
        x, _ = b.bottleneck(1, number, x, 64, 64)
    x, mask2 = b.bottleneck(2, 0, x, 64, 128, "downsampling")
    for stage in (2, 3):
        for number, (kind, dilation) in enumerate(STAGE_2_3, start=1):
            x, _ = b.bottleneck(stage, number, x, 128, 128, kind, dilation)
    x, _ = b.bottleneck(4, 0, x, 128, 64, "upsampling", mask=mask2)
    for number in (1, 2):
        x, _ = b.bottleneck(4, number, x, 64, 64)
    x, _ = b.bottleneck(5, 0, x, 64, 16, "upsampling", mask=mask1)
    x, _ = b.bottleneck(5, 1, x, 16, 16)
    b.conv("deconv6_0_0", x, 16, classes, (2, 2), stride=2, bias=True, deconv=True)
    return b.specs


def write_enet(directory: Path, specs: list[Spec], stem: str = "enet_deploy", **options) -> tuple[Path, Path]:
    """`stem`.prototxt and `stem`.caffemodel in `directory` (options: caffe_files.caffemodel's)."""
    directory.mkdir(parents=True, exist_ok=True)
    definition, weights = directory / f"{stem}.prototxt", directory / f"{stem}.caffemodel"
    definition.write_text(prototxt(specs, None, name="ENet", data=False))
    weights.write_bytes(caffemodel(specs, name="ENet", **options))
    return definition, weights
