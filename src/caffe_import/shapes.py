"""The layer geometry this SegNet can hold, and the feature-map sizes through it.

Pooling (caffe-segnet pooling_layer.cpp): ceil((H + 2 pad - k) / s) + 1; Upsample (upsample_layer.cpp):
upsample_h x upsample_w, else H * scale - pad_out_h; `implied_sizes` counts the parameters before any blob.
docs/networks.md, "What the importer reads, and where each fact was checked", has the details.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from src.caffe_import.caffemodel import CaffeLayer
from src.caffe_import.chain import INPUT_TYPES
from src.caffe_import.prototxt import Message, NetDefinition, as_bool
from src.core.errors import DataError

# The most parameters one layer, a whole prototxt, or the network the import builds may have: checked
# before anything is allocated, so that a hostile num_output is a one-line refusal, not a gigabyte
# allocation. VGG_ILSVRC_16_layers, the largest net read here, has 138 M (fc6 alone 103 M), SegNet
# 29 M, ENet 0.4 M; 500 M (2 GB of float32) leaves them a wide margin.
MAX_PARAMETERS = 500_000_000


def check_parameter_count(count: int, what: str, path: Path) -> None:
    """DataError(path, ...) naming `what` when `count` is over MAX_PARAMETERS."""
    if count > MAX_PARAMETERS:
        raise DataError(path, f"{what}: {count} parameters, over the limit of {MAX_PARAMETERS} (MAX_PARAMETERS)")


def _ceil_div(numerator: int, denominator: int) -> int:
    """ceil(numerator / denominator) in integers (a float quotient overflows for a hostile size)."""
    return -(-numerator // denominator)


def _ints(params: Message, key: str) -> list[int]:
    values = []
    for value in params.all(key):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{key} {value!r} is not an integer")
        values.append(value)
    return values


def _pair(params: Message, key: str, default: int) -> tuple[int, int]:
    """A 2-D parameter given as `key` (once, or per axis in BVLC's repeated form) or `key_h`/`key_w`."""
    values = _ints(params, key)
    height = _ints(params, f"{key}_h")
    width = _ints(params, f"{key}_w")
    if height or width:
        return (height[-1] if height else default, width[-1] if width else default)
    if len(values) > 2:
        raise ValueError(f"{key} has {len(values)} values, a 2-D layer takes 1 or 2")
    if not values:
        return default, default
    return (values[0], values[-1])


def _kernel(params: Message) -> tuple[int, int]:
    """kernel_size (once or per axis), or kernel_h and kernel_w."""
    if params.has("kernel_h") or params.has("kernel_w"):
        return _pair(params, "kernel", 0)
    return _pair(params, "kernel_size", 0)


@dataclass(frozen=True)
class ConvGeometry:
    """A Convolution / Deconvolution layer's convolution_param, as (height, width) pairs."""

    outputs: int | None
    kernel: tuple[int, int]
    stride: tuple[int, int]
    pad: tuple[int, int]
    dilation: tuple[int, int]
    group: int
    bias_term: bool


def convolution_geometry(layer: CaffeLayer, path: Path) -> ConvGeometry:
    """The convolution_param of `layer` (BVLC caffe.proto defaults: stride 1, pad 0, dilation 1,
    group 1, bias_term true)."""
    params = layer.params.message("convolution_param")
    try:
        kernel, pad, stride = _kernel(params), _pair(params, "pad", 0), _pair(params, "stride", 1)
        dilation = _pair(params, "dilation", 1)
        group = (_ints(params, "group") or [1])[-1]
        outputs = (_ints(params, "num_output") or [None])[-1]
    except ValueError as error:
        raise DataError(path, f"layer {layer.name}: convolution_param: {error}") from None
    return ConvGeometry(outputs, kernel, stride, pad, dilation, group, as_bool(params.get("bias_term"), default=True))


def check_convolution(layer: CaffeLayer, path: Path) -> tuple[int | None, bool]:
    """num_output and bias_term of a convolution this SegNet can hold (3x3, pad 1, stride 1)."""
    geometry = convolution_geometry(layer, path)
    kernel, pad, stride, dilation, group = (geometry.kernel, geometry.pad, geometry.stride, geometry.dilation,
                                            geometry.group)
    if kernel != (3, 3) or pad != (1, 1) or stride != (1, 1) or dilation != (1, 1) or group != 1:
        raise DataError(path, f"layer {layer.name}: kernel {kernel[0]}x{kernel[1]}, pad {pad[0]}x{pad[1]}, "
                              f"stride {stride[0]}x{stride[1]}, dilation {dilation[0]}, group {group}: this "
                              "SegNet's convolutions are 3x3, pad 1, stride 1")
    return geometry.outputs, geometry.bias_term


def check_pooling(layer: CaffeLayer, path: Path, network: str = "SegNet") -> None:
    """DataError unless the pooling is this SegNet's (or ENet's): MAX, 2x2, stride 2, pad 0, ceil mode."""
    params = layer.params.message("pooling_param")
    try:
        kernel, stride, pad = _kernel(params), _pair(params, "stride", 1), _pair(params, "pad", 0)
    except ValueError as error:
        raise DataError(path, f"layer {layer.name}: pooling_param: {error}") from None
    method = str(params.get("pool", "MAX"))
    if method not in ("MAX", "0") or kernel != (2, 2) or stride != (2, 2) or pad != (0, 0) \
            or as_bool(params.get("global_pooling")):
        raise DataError(path, f"layer {layer.name}: {method} pooling, kernel {kernel[0]}x{kernel[1]}, stride "
                              f"{stride[0]}x{stride[1]}, pad {pad[0]}: this {network} max-pools 2x2 with stride 2")
    if str(params.get("round_mode", "CEIL")) not in ("CEIL", "0"):
        raise DataError(path, f"layer {layer.name}: round_mode {params.get('round_mode')}: this {network} pools in "
                              "ceil mode (as Caffe does by default)")


def _caffe_pooled(size: tuple[int, int]) -> tuple[int, int]:
    """Caffe's pooled size for kernel 2, stride 2, pad 0: ceil((H - 2) / 2) + 1 (pooling_layer.cpp)."""
    return tuple(_ceil_div(extent - 2, 2) + 1 for extent in size)


def _torch_pooled(size: tuple[int, int]) -> tuple[int, int]:
    """PyTorch's max_pool2d(2, 2, ceil_mode=True) size: floor((H - 2 + 1) / 2) + 1, one less if the last
    window would start outside the input."""
    out = []
    for extent in size:
        pooled = (extent - 2 + 1) // 2 + 1
        if (pooled - 1) * 2 >= extent:
            pooled -= 1
        out.append(pooled)
    return tuple(out)


@dataclass
class UpsampleRule:
    """An Upsample layer's output size: `explicit` (upsample_h x upsample_w), else input * scale - pad_out."""

    explicit: tuple[int, int] | None
    scale: tuple[int, int]
    pad_out: tuple[int, int]

    def output(self, size: tuple[int, int]) -> tuple[int, int]:
        if self.explicit is not None:
            return self.explicit
        return (size[0] * self.scale[0] - self.pad_out[0], size[1] * self.scale[1] - self.pad_out[1])


def upsample_rule(layer: CaffeLayer, path: Path) -> UpsampleRule:
    """The output-size rule of an Upsample layer this SegNet can hold (unpooling by 2)."""
    params = layer.params.message("upsample_param")
    try:
        height, width = _ints(params, "upsample_h"), _ints(params, "upsample_w")
        scale = (_ints(params, "scale") or [2])[-1]
        scale_h, scale_w = (_ints(params, "scale_h") or [scale])[-1], (_ints(params, "scale_w") or [scale])[-1]
    except ValueError as error:
        raise DataError(path, f"layer {layer.name}: upsample_param: {error}") from None
    if height and width:
        return UpsampleRule((height[-1], width[-1]), (2, 2), (0, 0))
    pad_out = (int(as_bool(params.get("pad_out_h"))), int(as_bool(params.get("pad_out_w"))))
    if (scale_h, scale_w) != (2, 2):
        raise DataError(path, f"layer {layer.name}: scale {scale_h}x{scale_w}: this SegNet unpools by 2")
    return UpsampleRule(None, (scale_h, scale_w), pad_out)


def declared_input_size(definition: NetDefinition, data_blob: str, path: Path, network: str = "SegNet"
                        ) -> tuple[tuple[int, int] | None, str]:
    """The (height, width) the prototxt declares for its input, and where it says so."""
    shape, source = None, ""
    if definition.input_shapes:
        shape, source = definition.input_shapes[0], "input_shape / input_dim"
    else:
        for layer in definition.layers:
            if layer.type not in INPUT_TYPES or data_blob not in layer.top:
                continue
            if layer.type == "Input":
                shapes = layer.params.message("input_param").all("shape")
                if shapes and isinstance(shapes[0], Message):
                    shape, source = tuple(shapes[0].all("dim")), f"{layer.name}: input_param"
            elif layer.type == "MemoryData":
                memory = layer.params.message("memory_data_param")
                if memory.has("height") and memory.has("width"):
                    shape = (1, memory.get("channels", 3), memory.get("height"), memory.get("width"))
                    source = f"{layer.name}: memory_data_param"
            break
    if shape is None:
        return None, ""
    if len(shape) != 4 or not all(isinstance(d, int) and d > 0 for d in shape):
        raise DataError(path, f"input shape {shape} ({source}): expected 4 positive dims, N x C x H x W")
    if shape[1] != 3:
        raise DataError(path, f"input shape {shape} ({source}): {shape[1]} channels, this {network} takes 3 (an image)")
    return (shape[2], shape[3]), source


def implied_input_size(rules: dict[int, UpsampleRule]) -> tuple[int, int] | None:
    """Without a declared input size: the size the explicit upsample_h/w imply, going outwards from
    the innermost explicit one (a scale-2 Upsample of stage s gives stage s's pool input from its
    pool output, which is the next stage's pool input)."""
    explicit = [stage for stage, rule in rules.items() if rule.explicit is not None]
    if not explicit:
        return None
    stage = min(explicit)
    size = rules[stage].explicit
    for outer in range(stage - 1, 0, -1):
        size = rules[outer].output(size)
    return size


def check_shapes(pairs, size: tuple[int, int], rules: dict[int, UpsampleRule], source: str, path: Path) -> None:
    """Caffe's shapes from the prototxt's params against our network's at the input `size`."""
    pooled_from: dict[int, tuple[int, int]] = {}
    pool_names: dict[int, str] = {}
    for target, step in pairs:
        if target.kind == "pool":
            caffe, ours = _caffe_pooled(size), _torch_pooled(size)
            if caffe != ours or min(size) < 1:
                raise DataError(path, f"layer {step.layer.name}: pools {size[0]}x{size[1]} to {caffe[0]}x{caffe[1]}, "
                                      f"this SegNet to {ours[0]}x{ours[1]}")
            pooled_from[target.stage], pool_names[target.stage] = size, step.layer.name
            size = caffe
        elif target.kind == "upsample":
            output, expected = rules[target.stage].output(size), pooled_from[target.stage]
            if output != expected:
                raise DataError(path, f"layer {step.layer.name}: output {output[0]}x{output[1]}, but "
                                      f"{pool_names[target.stage]} pooled a {expected[0]}x{expected[1]} map (input "
                                      f"{source}); this SegNet unpools to the pooled map's size")
            size = output


# ------------------------------------------------------------------------------ parameter counts


@dataclass
class ImpliedSizes:
    """What a prototxt implies before any blob is read: each layer's parameter count, and each blob's
    channels (None where no declared input shape or layer tells)."""

    parameters: dict[str, int]
    channels: dict[str, int | None]


def _declared_shapes(definition: NetDefinition) -> dict[str, tuple]:
    """The N x C x H x W shapes the net-level inputs and the Input / MemoryData layers declare."""
    shapes = dict(zip(definition.inputs, definition.input_shapes, strict=False))
    for layer in definition.layers:
        if layer.type == "Input":
            declared = [shape.all("dim") for shape in layer.params.message("input_param").all("shape")
                        if isinstance(shape, Message)]
            shapes.update(zip(layer.top, declared, strict=False))
        elif layer.type == "MemoryData" and layer.top:
            memory = layer.params.message("memory_data_param")
            shapes[layer.top[0]] = (1, *(memory.get(key) for key in ("channels", "height", "width")))
    return {blob: tuple(shape) for blob, shape in shapes.items()
            if len(shape) == 4 and all(isinstance(d, int) and not isinstance(d, bool) and d > 0 for d in shape)}


def _convolved(size: tuple[int, int] | None, geometry: ConvGeometry, transposed: bool) -> tuple[int, int] | None:
    """A convolution's output size (base_conv_layer.cpp / deconv_layer.cpp compute_output_shape)."""
    if size is None or min(geometry.stride) < 1:
        return None
    out = []
    for extent, kernel, stride, pad, dilation in zip(size, geometry.kernel, geometry.stride, geometry.pad,
                                                     geometry.dilation, strict=True):
        span = dilation * (kernel - 1) + 1
        out.append(stride * (extent - 1) + span - 2 * pad if transposed else (extent + 2 * pad - span) // stride + 1)
    return (out[0], out[1]) if min(out) > 0 else None


def _pooled(size: tuple[int, int] | None, params: Message) -> tuple[int, int] | None:
    """A pooling's output size (pooling_layer.cpp Reshape, ceil mode)."""
    if as_bool(params.get("global_pooling")):
        return (1, 1)
    kernel, stride, pad = _kernel(params), _pair(params, "stride", 1), _pair(params, "pad", 0)
    if size is None or min(stride) < 1:
        return None
    out = []
    for extent, k, s, p in zip(size, kernel, stride, pad, strict=True):
        pooled = _ceil_div(extent + 2 * p - k, s) + 1
        out.append(pooled - 1 if p and (pooled - 1) * s >= extent + p else pooled)
    return (out[0], out[1]) if min(out) > 0 else None


def _layer_parameters(layer: CaffeLayer, channels: list[int | None], size: tuple[int, int] | None, path: Path
                      ) -> tuple[int, int | None, tuple[int, int] | None]:
    """The parameters `layer` allocates given its bottoms' channels and its first bottom's size (an
    unknown channel count taken as 1: a lower bound), and its tops' channels and size."""
    first = channels[0] if channels else None
    inputs = max(first or 1, 1)
    try:
        if layer.type in ("Convolution", "Deconvolution"):
            geometry = convolution_geometry(layer, path)
            outputs, group = max(geometry.outputs or 0, 0), max(geometry.group, 1)
            area = max(geometry.kernel[0], 0) * max(geometry.kernel[1], 0)
            if layer.type == "Convolution":
                weights = outputs * _ceil_div(inputs, group) * area
            else:
                weights = inputs * _ceil_div(outputs, group) * area
            bias = outputs if geometry.bias_term else 0
            return weights + bias, outputs, _convolved(size, geometry, layer.type == "Deconvolution")
        if layer.type == "InnerProduct":
            params = layer.params.message("inner_product_param")
            outputs = max((_ints(params, "num_output") or [0])[-1], 0)
            features = inputs * (size[0] * size[1] if size else 1)
            bias = outputs if as_bool(params.get("bias_term"), default=True) else 0
            return outputs * features + bias, outputs, (1, 1)
        if layer.type == "Pooling":
            return 0, first, _pooled(size, layer.params.message("pooling_param"))
    except ValueError as error:
        raise DataError(path, f"layer {layer.name}: {error}") from None
    if layer.type == "Concat":
        params = layer.params.message("concat_param")
        along_channels = params.get("axis", params.get("concat_dim", 1)) == 1
        return 0, (sum(channels) if None not in channels else None) if along_channels else first, size
    if layer.type == "BatchNorm":
        return 2 * inputs + 1, first, size
    if layer.type == "BN":
        return 2 * inputs, first, size
    if layer.type == "Scale" and len(channels) == 1:
        return inputs * (2 if as_bool(layer.params.message("scale_param").get("bias_term")) else 1), first, size
    if layer.type == "PReLU":
        return 1 if as_bool(layer.params.message("prelu_param").get("channel_shared")) else inputs, first, size
    if layer.type == "Upsample":
        return 0, first, None
    return 0, first, size


def implied_sizes(definition: NetDefinition, path: Path) -> ImpliedSizes:
    """Each layer's parameter count as Caffe would allocate it (see the module docstring), following
    the channels (and, where the input size is declared, the spatial size) from blob to blob; a
    DataError naming the layer when one layer, or all of them up to it, are over MAX_PARAMETERS."""
    declared = _declared_shapes(definition)
    channels: dict[str, int | None] = {blob: shape[1] for blob, shape in declared.items()}
    sizes: dict[str, tuple[int, int] | None] = {blob: (shape[2], shape[3]) for blob, shape in declared.items()}
    parameters: dict[str, int] = {}
    total = 0
    for layer in definition.layers:
        size = sizes.get(layer.bottom[0]) if layer.bottom else None
        count, out_channels, out_size = _layer_parameters(layer, [channels.get(blob) for blob in layer.bottom],
                                                          size, path)
        check_parameter_count(count, f"layer {layer.name}", path)
        total += count
        check_parameter_count(total, f"the layers up to {layer.name}", path)
        parameters[layer.name] = count
        for top in layer.top:
            if top not in declared:
                channels[top], sizes[top] = out_channels, out_size
    return ImpliedSizes(parameters, channels)
