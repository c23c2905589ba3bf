"""Caffe files in the published layout, made for the tests without Caffe and without the published
weights: a protobuf encoder written from the wire-format rules (independent of
src/models/caffe_format.py), SegNet-Tutorial-style prototxts (conv1_1 + conv1_1_bn of type "BN",
pool1 with its pool1_mask top, upsample layers reading [values, mask] with upsample_h/upsample_w,
... conv1_1_D as the classifier) or the V1 VGG16 layout, and random blobs.

Each layer is a `Spec`: what the prototxt says, the blobs the caffemodel holds, and the values the
reference forward pass of the tests uses (`values`)."""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

STAGES = (2, 2, 3, 3, 3)                              # VGG16's convolutions per stage
WIDTH_CHANNELS = (8, 16, 32, 64, 64)                   # SegNet(width=0.125)
V1_TYPES = {"Convolution": 4, "ReLU": 18, "Pooling": 17, "InnerProduct": 14, "Dropout": 6, "Softmax": 20}
V1_NAMES = {"Convolution": "CONVOLUTION", "ReLU": "RELU", "Pooling": "POOLING", "InnerProduct": "INNER_PRODUCT",
            "Dropout": "DROPOUT", "Softmax": "SOFTMAX"}


# ------------------------------------------------------------------------------ protobuf wire format


def input_images(size: tuple[int, int], count: int = 2, seed: int = 1) -> torch.Tensor:
    """`count` random RGB images in [0, 1) of `size`: the input the imported and the reference nets both see."""
    return torch.rand(count, 3, *size, generator=torch.Generator().manual_seed(seed))


def varint(value: int) -> bytes:
    out = bytearray()
    while True:
        low, value = value & 0x7F, value >> 7
        out.append(low | (0x80 if value else 0))
        if not value:
            return bytes(out)


def tag(number: int, wire: int) -> bytes:
    return varint(number << 3 | wire)


def delimited(number: int, payload: bytes) -> bytes:
    return tag(number, 2) + varint(len(payload)) + payload


def string(number: int, text: str) -> bytes:
    return delimited(number, text.encode())


def integer(number: int, value: int) -> bytes:
    return tag(number, 0) + varint(value)


def blob(array: np.ndarray, *, legacy: bool = False, packed: bool = True, double: bool = False) -> bytes:
    """A BlobProto: BlobShape (7, packed dims) or the legacy num/channels/height/width (1-4, padded to
    4-D in front as Caffe wrote them: a bias as 1x1x1xC); data (5) packed or one fixed32 per value,
    or double_data (8)."""
    array = np.asarray(array)
    if legacy:
        dims = (1,) * (4 - array.ndim) + array.shape
        out = b"".join(integer(number, dim) for number, dim in zip((1, 2, 3, 4), dims, strict=True))
    else:
        out = delimited(7, delimited(1, b"".join(varint(dim) for dim in array.shape)))
    values = array.ravel()
    if double:
        return out + delimited(8, values.astype("<f8").tobytes())
    if packed:
        return out + delimited(5, values.astype("<f4").tobytes())
    return out + b"".join(tag(5, 5) + struct.pack("<f", float(value)) for value in values)


# -------------------------------------------------------------------------------------------- layers


@dataclass
class Spec:
    name: str
    type: str
    bottom: list[str]
    top: list[str]
    params: str = ""                                   # the text inside the layer block, after name/type/bottom/top
    blobs: list[np.ndarray] = field(default_factory=list)
    values: dict = field(default_factory=dict)          # what the reference forward pass reads


def _conv(rng: np.random.Generator, name: str, bottom: str, inputs: int, outputs: int) -> Spec:
    weight = rng.normal(0.0, math.sqrt(2.0 / (9 * inputs)), (outputs, inputs, 3, 3)).astype(np.float32)
    bias = rng.normal(0.0, 0.1, outputs).astype(np.float32)
    return Spec(name, "Convolution", [bottom], [name],
                f"convolution_param {{ num_output: {outputs} pad: 1 kernel_size: 3 }}", [weight, bias],
                {"weight": weight, "bias": bias})


def _norm(rng: np.random.Generator, conv: str, channels: int, form: str) -> list[Spec]:
    """The BN after `conv`: caffe-segnet's BN (INFERENCE: y = scale * x + shift, blobs 1xCx1x1), or
    the equivalent BVLC BatchNorm (mean/var sums and factor, eps 1e-6 given) + Scale (gamma, beta)."""
    scale = rng.uniform(0.5, 1.5, channels).astype(np.float32)
    shift = rng.normal(0.0, 0.1, channels).astype(np.float32)
    mean = rng.normal(0.0, 1.0, channels)               # drawn for both forms: the same blobs elsewhere
    variance = rng.uniform(0.5, 2.0, channels)
    if form == "BN":
        return [Spec(f"{conv}_bn", "BN", [conv], [conv],
                     'bn_param { bn_mode: INFERENCE scale_filler { type: "constant" value: 1 } '
                     'shift_filler { type: "constant" value: 0.001 } }',
                     [scale.reshape(1, -1, 1, 1), shift.reshape(1, -1, 1, 1)], {"scale": scale, "shift": shift})]
    eps, factor = 1e-6, 4.0
    variance[0] = 0.0                                   # var + eps below PyTorch's 1e-5: the importer's fallback
    gamma = (scale * np.sqrt(variance + eps)).astype(np.float32)
    beta = (shift + mean * scale).astype(np.float32)
    sums = [(mean * factor).astype(np.float32), (variance * factor).astype(np.float32),
            np.array([factor], np.float32)]
    return [Spec(f"{conv}_bn", "BatchNorm", [conv], [conv], f"batch_norm_param {{ eps: {eps} }}", sums,
                 {"mean": mean, "variance": variance, "eps": eps}),
            Spec(f"{conv}_scale", "Scale", [conv], [conv], "scale_param { bias_term: true }", [gamma, beta],
                 {"gamma": gamma, "beta": beta})]


def _relu(name: str, blob_name: str) -> Spec:
    return Spec(name, "ReLU", [blob_name], [blob_name])


def pooled_sizes(size: tuple[int, int]) -> list[tuple[int, int]]:
    """The size each of the five poolings sees (ceil mode)."""
    sizes = []
    for _ in STAGES:
        sizes.append(size)
        size = (math.ceil((size[0] - 2) / 2) + 1, math.ceil((size[1] - 2) / 2) + 1)
    return sizes


def encoder_specs(rng: np.random.Generator, channels: tuple[int, ...], form: str | None,
                  masks: bool) -> tuple[list[Spec], str, int]:
    """conv1_1 ... conv5_3 (each followed by its `form` norm layers when given, and a ReLU) and
    pool1 ... pool5 (with a `pool<N>_mask` top when `masks`); returns the specs, the last top and
    its channels."""
    specs: list[Spec] = []
    previous, inputs = "data", 3
    for stage, count in enumerate(STAGES, start=1):
        for index in range(1, count + 1):
            name = f"conv{stage}_{index}"
            specs.append(_conv(rng, name, previous, inputs, channels[stage - 1]))
            if form:
                specs += _norm(rng, name, channels[stage - 1], form)
            specs.append(_relu(f"relu{stage}_{index}", name))
            previous, inputs = name, channels[stage - 1]
        tops = [f"pool{stage}", f"pool{stage}_mask"] if masks else [f"pool{stage}"]
        specs.append(Spec(f"pool{stage}", "Pooling", [previous], tops,
                          "pooling_param { pool: MAX kernel_size: 2 stride: 2 }"))
        previous = f"pool{stage}"
    return specs, previous, inputs


def segnet_specs(size: tuple[int, int], classes: int = 11, channels: tuple[int, ...] = WIDTH_CHANNELS,
                 form: str = "BN", seed: int = 0) -> list[Spec]:
    """SegNet-Tutorial's segnet_inference.prototxt layout at `channels`, with random blobs; each
    Upsample names the size its pool saw (upsample_h/upsample_w)."""
    rng = np.random.default_rng(seed)
    specs, previous, inputs = encoder_specs(rng, channels, form, masks=True)
    sizes = pooled_sizes(size)
    for stage in range(len(STAGES), 0, -1):
        height, width = sizes[stage - 1]
        specs.append(Spec(f"upsample{stage}", "Upsample", [previous, f"pool{stage}_mask"], [f"pool{stage}_D"],
                          f"upsample_param {{ scale: 2 upsample_w: {width} upsample_h: {height} }}",
                          values={"size": (height, width)}))
        previous = f"pool{stage}_D"
        for index in range(STAGES[stage - 1], 0, -1):
            name = f"conv{stage}_{index}_D"
            if stage == 1 and index == 1:
                specs.append(_conv(rng, name, previous, inputs, classes))
                break
            outputs = channels[stage - 2] if index == 1 else channels[stage - 1]
            specs.append(_conv(rng, name, previous, inputs, outputs))
            specs += _norm(rng, name, outputs, form)
            specs.append(_relu(f"relu{stage}_{index}_D", name))
            previous, inputs = name, outputs
    specs.append(Spec("prob", "Softmax", ["conv1_1_D"], ["prob"]))
    return specs


def vgg16_specs(channels: tuple[int, ...] = WIDTH_CHANNELS, seed: int = 0) -> list[Spec]:
    """VGG_ILSVRC_16_layers' deploy layout (conv1_1 ... conv5_3, no BN, pool1 ... pool5 with one top,
    then fc6/fc7/fc8 with ReLU, Dropout and a Softmax) at `channels`, with random blobs."""
    rng = np.random.default_rng(seed)
    specs, previous, _ = encoder_specs(rng, channels, None, masks=False)
    for number, outputs in ((6, 12), (7, 12), (8, 10)):
        name = f"fc{number}"
        weight = rng.normal(0.0, 0.1, (outputs, 20)).astype(np.float32)
        specs.append(Spec(name, "InnerProduct", [previous], [name], f"inner_product_param {{ num_output: {outputs} }}",
                          [weight, np.zeros(outputs, np.float32)]))
        if number < 8:
            specs += [_relu(f"relu{number}", name),
                      Spec(f"drop{number}", "Dropout", [name], [name], "dropout_param { dropout_ratio: 0.5 }")]
        previous = name
    specs.append(Spec("prob", "Softmax", [previous], ["prob"]))
    return specs


# -------------------------------------------------------------------------------------------- files


def prototxt(specs: list[Spec], size: tuple[int, int] | None, v1: bool = False, name: str = "VGG_ILSVRC_16_layer",
             data: bool = True) -> str:
    """The net definition: `input: "data"` with four input_dim lines (none if `size` is None: a
    DenseImageData layer; neither if not `data`: the specs bring their own input layer), then one
    `layer { ... }` block per spec (V1: `layers { ... }` with enum types)."""
    lines = [f'name: "{name}"  # written by tests/models/caffe_files.py']
    if not data:
        pass
    elif size is not None:
        lines += ['input: "data"', "input_dim: 1", "input_dim: 3", f"input_dim: {size[0]}", f"input_dim: {size[1]}"]
    else:
        lines += ['layer {\n  name: "data"\n  type: "DenseImageData"\n  top: "data"\n  top: "label"\n'
                  '  dense_image_data_param { source: "test.txt" batch_size: 1 }\n}']
    for spec in specs:
        kind = V1_NAMES[spec.type] if v1 else f'"{spec.type}"'
        block = [f'  name: "{spec.name}"', f"  type: {kind}"]
        block += [f'  bottom: "{bottom}"' for bottom in spec.bottom] + [f'  top: "{top}"' for top in spec.top]
        if spec.params:
            block.append(f"  {spec.params}")
        lines.append(("layers" if v1 else "layer") + " {\n" + "\n".join(block) + "\n}")
    return "\n".join(lines) + "\n"


def caffemodel(specs: list[Spec], v1: bool = False, legacy: bool = False, skip: tuple[str, ...] = (),
               replace: dict[str, list[np.ndarray]] | None = None, name: str = "VGG_ILSVRC_16_layer") -> bytes:
    """A NetParameter with each spec's blobs (`layer` = 100, or V1 `layers` = 2 with enum types),
    leaving out the layers in `skip` and using `replace`'s blobs where given. As Caffe writes them,
    layers without blobs are included too."""
    replace = replace or {}
    layers = []
    for spec in specs:
        if spec.name in skip:
            continue
        blobs = b"".join(delimited(6 if v1 else 7, blob(array, legacy=legacy))
                         for array in replace.get(spec.name, spec.blobs))
        tops = b"".join(string(3 if v1 else 4, top) for top in spec.top)
        bottoms = b"".join(string(2 if v1 else 3, bottom) for bottom in spec.bottom)
        if v1:
            layers.append(delimited(2, bottoms + tops + string(4, spec.name) + integer(5, V1_TYPES[spec.type]) + blobs))
        else:
            layers.append(delimited(100, string(1, spec.name) + string(2, spec.type) + bottoms + tops + blobs))
    return string(1, name) + b"".join(layers)


def write(directory: Path, specs: list[Spec], size: tuple[int, int] | None, stem: str = "segnet", v1: bool = False,
          **options) -> tuple[Path, Path]:
    """`stem`.prototxt and `stem`.caffemodel in `directory` (options: those of `caffemodel`)."""
    directory.mkdir(parents=True, exist_ok=True)
    definition, weights = directory / f"{stem}.prototxt", directory / f"{stem}.caffemodel"
    definition.write_text(prototxt(specs, size, v1=v1))
    weights.write_bytes(caffemodel(specs, v1=v1, **options))
    return definition, weights
