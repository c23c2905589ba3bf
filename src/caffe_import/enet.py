"""TimoSaemann/ENet's Caffe model (App. B.1.2; Cityscapes, 19 classes) as our ENet(layout="caffe"): `load_caffe_enet`.

Every layer is matched by name, type, bottoms and prototxt parameters against our module.
docs/networks.md, "Published ENet weights" and "TimoSaemann/ENet's layers", has the layer names, the
dropout and merged-BN forms, and the sizes Caffe runs.
"""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import torch
from torch import nn

from src.caffe_import.batchnorm import batch_norm_values
from src.caffe_import.caffemodel import CaffeLayer, CaffeModel, check_blob_shape, layer_blobs, read_caffemodel, shaped
from src.caffe_import.chain import HEAD_TYPES, INPUT_TYPES, ConvStep
from src.caffe_import.load import CaffeImport, copy_values, data_preprocessing
from src.caffe_import.prototxt import NetDefinition, read_prototxt
from src.caffe_import.shapes import (
    ImpliedSizes,
    check_parameter_count,
    check_pooling,
    convolution_geometry,
    declared_input_size,
    implied_sizes,
    upsample_rule,
)
from src.core.errors import DataError
from src.core.terrain_classes import NUM_TERRAIN_CLASSES
from src.models.enet import DownsamplingBottleneck, ENet, RegularBottleneck, UpsamplingBottleneck
from src.models.preprocessing import PREPROCESSINGS

CLASSIFIER = "deconv6_0_0"
MAPPED_TYPES = frozenset({"Convolution", "Deconvolution", "Pooling", "Concat", "BN", "PReLU", "ReLU", "Eltwise",
                          "Upsample", "Python", "Dropout"})
SPATIAL_DROPOUT = ("spatial_dropout", "SpatialDropoutLayer")      # python_param module, layer


def _data_blob(definition: NetDefinition, path: Path) -> str:
    if definition.inputs:
        return definition.inputs[0]
    for layer in definition.layers:
        if layer.type in INPUT_TYPES and layer.top:
            return layer.top[0]
    raise DataError(path, "no input: neither 'input:' nor a data layer")


class _Walk:
    """The prototxt walked in our ENet's order, by TimoSaemann's names, each layer checked against
    the module it fills and its blobs copied; blob names flow from layer to layer as the methods'
    `bottom` arguments and return values."""

    def __init__(self, definition: NetDefinition, weights: CaffeModel, model: ENet, report: CaffeImport,
                 learn_bn: bool, prototxt: Path, caffemodel: Path):
        self.layers = {layer.name: layer for layer in definition.layers}
        self.producers = {top: layer for layer in definition.layers for top in layer.top}
        self.weights, self.model, self.report, self.learn_bn = weights, model, report, learn_bn
        self.prototxt, self.caffemodel = prototxt, caffemodel
        self.visited: set[str] = set()
        self.dropout_scaled = False
        for layer in definition.layers:
            if layer.type not in MAPPED_TYPES | INPUT_TYPES | HEAD_TYPES:
                raise DataError(prototxt, f"layer {layer.name}: a {layer.type} layer, which this ENet has no place "
                                          "for (TimoSaemann/ENet's deploy prototxts)")

    # ---------------------------------------------------------------------------------- layers

    def layer(self, name: str, types: tuple[str, ...], bottoms: list[str], unordered: bool = False) -> CaffeLayer:
        """The layer `name`, which must be of one of `types` and read `bottoms`."""
        layer = self.layers.get(name)
        if layer is None:
            raise DataError(self.prototxt, f"{name}: no such layer (this ENet expects TimoSaemann/ENet's names)")
        if layer.type not in types:
            raise DataError(self.prototxt, f"layer {name}: a {layer.type} layer where this ENet has a "
                                           f"{' or '.join(types)}")
        found, expected = (sorted(layer.bottom), sorted(bottoms)) if unordered else (layer.bottom, bottoms)
        if found != expected:
            origin = [f"{blob} (from {self.producers[blob].name})" if blob in self.producers else blob
                      for blob in layer.bottom]
            raise DataError(self.prototxt, f"layer {name}: reads {', '.join(origin) or 'nothing'}, where this ENet "
                                           f"feeds it {', '.join(bottoms)}")
        if not layer.top:
            raise DataError(self.prototxt, f"layer {name}: no top")
        self.visited.add(name)
        return layer

    def optional(self, name: str, types: tuple[str, ...], bottom: str) -> CaffeLayer | None:
        """The layer `name` if the prototxt has it (BN and dropout: absent from the merged form)."""
        return self.layer(name, types, [bottom]) if name in self.layers else None

    def copy(self, module: nn.Module, values: dict[str, np.ndarray]) -> None:
        self.report.tensors += copy_values(module, values)

    # --------------------------------------------------------------------------------- modules

    def conv(self, name: str, conv: nn.Conv2d | nn.ConvTranspose2d, norm: nn.BatchNorm2d | None, bottom: str,
             kind: str = "Convolution", load: bool = True) -> str:
        """Convolution `name` into `conv` and the BN after it (bn<tag>, if the prototxt has one; else
        the identity) into `norm`; the top blob after them. `load` False: checked, not copied (a
        classifier for another class count)."""
        layer = self.layer(name, (kind,), [bottom])
        geometry = convolution_geometry(layer, self.prototxt)
        transposed = isinstance(conv, nn.ConvTranspose2d)
        ours = (conv.out_channels, conv.kernel_size, conv.stride, conv.padding, conv.dilation, conv.groups)
        theirs = (geometry.outputs, geometry.kernel, geometry.stride, geometry.pad, geometry.dilation, geometry.group)
        if (theirs[1:] != ours[1:] or (load and theirs[0] != ours[0])
                or (transposed and conv.output_padding != (0, 0))):
            raise DataError(self.prototxt, f"layer {name}: num_output {theirs[0]}, kernel {_pair(theirs[1])}, stride "
                                           f"{_pair(theirs[2])}, pad {_pair(theirs[3])}, dilation {_pair(theirs[4])}, "
                                           f"group {theirs[5]}; this ENet's {_where(self.model, conv)} has "
                                           f"{ours[0]}, {_pair(ours[1])}, {_pair(ours[2])}, {_pair(ours[3])}, "
                                           f"{_pair(ours[4])}, {ours[5]}")
        blobs = layer_blobs(self.weights, layer, (2,) if geometry.bias_term else (1,), self.caffemodel)
        channels = conv.out_channels
        bias = np.zeros(channels)
        if load:
            values = {"weight": shaped(blobs[0], tuple(conv.weight.shape), f"layer {name}: blob 0 (weights)",
                                       self.caffemodel)}
            if geometry.bias_term:
                bias = shaped(blobs[1], (channels,), f"layer {name}: blob 1 (bias)", self.caffemodel)
            if conv.bias is not None:
                values["bias"] = bias
            elif norm is None and np.any(bias):
                raise DataError(self.caffemodel, f"layer {name}: a bias, which this ENet's {_where(self.model, conv)} "
                                                 "cannot hold (no bias, no BN after it)")
            self.copy(conv, values)
        top = layer.top[0]
        if norm is None:
            return top
        tag = name.removeprefix("de").removeprefix("conv")
        bn = self.optional(f"bn{tag}", ("BN",), top)
        self.norm(norm, [bn] if bn else [], layer, shift=None if conv.bias is not None else bias)
        return bn.top[0] if bn else top

    def norm(self, norm: nn.BatchNorm2d, layers: list[CaffeLayer], conv: CaffeLayer, shift: np.ndarray | None,
             into: nn.BatchNorm2d | None = None) -> None:
        """The BN `layers` after `conv` (none: the identity) into `norm`; `shift`: a bias of the
        convolution before it that `norm` absorbs. With `into`, the BN is wider: its first channels
        are `norm`'s, the rest `into`'s (bn0_1 over the initial concatenation)."""
        width = norm.num_features + (into.num_features if into is not None else 0)
        (weight, bias, mean, variance), form = batch_norm_values(
            ConvStep(conv, list(layers)), self.weights, width, norm.eps, self.learn_bn, self.prototxt,
            self.caffemodel, self.report.notes)
        if form not in self.report.batch_norm:
            self.report.batch_norm.append(form)
        if shift is not None:                                    # BN(x + b) normalises x + b - mean
            mean = mean - np.asarray(shift, dtype=np.float64)
        parts = [(norm, slice(0, norm.num_features))] + ([(into, slice(norm.num_features, None))] if into else [])
        for module, part in parts:
            self.copy(module, {"weight": weight[part], "bias": bias[part], "running_mean": mean[part],
                               "running_var": variance[part]})

    def activation(self, name: str, module: nn.Module, bottom: str) -> str:
        """prelu<tag>: a PReLU into `module` (an nn.PReLU), or a ReLU (the decoder's, under the same names)."""
        if isinstance(module, nn.PReLU):
            layer = self.layer(name, ("PReLU",), [bottom])
            slopes = layer_blobs(self.weights, layer, (1,), self.caffemodel)[0].reshape(-1)
            if slopes.size not in (1, module.num_parameters):
                raise DataError(self.caffemodel, f"layer {name}: {slopes.size} slopes, this ENet's "
                                                 f"{_where(self.model, module)} has {module.num_parameters} channels")
            self.copy(module, {"weight": np.broadcast_to(slopes, (module.num_parameters,)).copy()})
            return layer.top[0]
        layer = self.layer(name, ("ReLU",), [bottom])
        slope = layer.params.message("relu_param").get("negative_slope", 0)
        if slope not in (0, 0.0):
            raise DataError(self.prototxt, f"layer {name}: negative_slope {slope}, this ENet's decoder ReLU has 0")
        return layer.top[0]

    def dropout(self, tag: str, norm: nn.BatchNorm2d, bottom: str) -> str:
        """drop<tag>, if present: TimoSaemann's spatial dropout scales by 1 / (1 - p) at test time
        (the factor goes into `norm`, the BN before it); BVLC's Dropout is the identity."""
        layer = self.optional(f"drop{tag}", ("Python", "Dropout"), bottom)
        if layer is None or layer.type == "Dropout":
            return layer.top[0] if layer else bottom
        python = layer.params.message("python_param")
        if (str(python.get("module", "")), str(python.get("layer", ""))) != SPATIAL_DROPOUT:
            raise DataError(self.prototxt, f"layer {layer.name}: Python layer {python.get('module')}."
                                           f"{python.get('layer')}; only {'.'.join(SPATIAL_DROPOUT)} maps")
        try:
            settings = ast.literal_eval(str(python.get("param_str", "")))
            phase, p = str(settings.get("phase", "")), float(settings["p"])
        except (ValueError, SyntaxError, TypeError, KeyError, AttributeError, OverflowError):
            raise DataError(self.prototxt, f"layer {layer.name}: param_str {python.get('param_str')!r} is not "
                                           "{'phase': ..., 'p': ...}") from None
        if phase == "TRAIN":
            raise DataError(self.prototxt, f"layer {layer.name}: phase TRAIN drops random channels at inference; "
                                           "use the deploy prototxt (phase TEST)")
        if not 0 < p < 1:
            raise DataError(self.prototxt, f"layer {layer.name}: p {p} outside (0, 1)")
        with torch.no_grad():
            norm.weight.mul_(1.0 / (1.0 - p))
            norm.bias.mul_(1.0 / (1.0 - p))
        self.dropout_scaled = True
        return layer.top[0]

    def eltwise(self, name: str, bottoms: list[str]) -> str:
        layer = self.layer(name, ("Eltwise",), bottoms, unordered=True)
        params = layer.params.message("eltwise_param")
        if str(params.get("operation", "SUM")) not in ("SUM", "1") or params.has("coeff"):
            raise DataError(self.prototxt, f"layer {name}: only an Eltwise SUM without coefficients maps (the "
                                           "bottleneck's addition)")
        return layer.top[0]

    def pooling(self, name: str, bottom: str, mask: bool) -> CaffeLayer:
        layer = self.layer(name, ("Pooling",), [bottom])
        check_pooling(layer, self.prototxt, "ENet")
        if mask and len(layer.top) < 2:
            raise DataError(self.prototxt, f"layer {name}: no mask top (the decoder unpools with it)")
        return layer

    # ---------------------------------------------------------------------------------- blocks

    def initial(self, data: str) -> str:
        block = self.model.initial
        convolved = self.conv("conv0_1", block.conv[0], None, data)
        pooled = self.pooling("pool0_1", data, mask=False).top[0]
        concat = self.layer("concat0_1", ("Concat",), [convolved, pooled])
        params = concat.params.message("concat_param")
        if params.get("axis", params.get("concat_dim", 1)) != 1:
            raise DataError(self.prototxt, "layer concat0_1: concatenates along another axis than the channels")
        bn = self.optional("bn0_1", ("BN",), concat.top[0])
        self.norm(block.conv[1], [bn] if bn else [], concat, None, into=block.pool_norm)
        return self.activation("prelu0_1", block.activation, bn.top[0] if bn else concat.top[0])

    def _extension(self, tag: str, block: RegularBottleneck | DownsamplingBottleneck, bottom: str) -> str:
        """conv<tag>_0 -> conv<tag>_1 (or _1_a, _1) -> conv<tag>_2 -> drop<tag>_3 of a bottleneck."""
        x = self.activation(f"prelu{tag}_0", block.projection[2],
                            self.conv(f"conv{tag}_0", block.projection[0], block.projection[1], bottom))
        if len(block.main) == 4:                                  # the asymmetric pair: 5x1, 1x5, BN, activation
            first, second, norm, activation = block.main
            x = self.conv(f"conv{tag}_1", second, norm, self.conv(f"conv{tag}_1_a", first, None, x))
        else:
            conv, norm, activation = block.main
            x = self.conv(f"conv{tag}_1", conv, norm, x)
        x = self.activation(f"prelu{tag}_1", activation, x)
        x = self.conv(f"conv{tag}_2", block.expansion[0], block.expansion[1], x)
        return self.dropout(f"{tag}_3", block.expansion[1], x)

    def regular(self, stage: int, number: int, block: RegularBottleneck, bottom: str) -> str:
        tag = f"{stage}_{number}"
        total = self.eltwise(f"eltwise{tag}_4", [self._extension(tag, block, bottom), bottom])
        return self.activation(f"prelu{tag}_4", block.activation, total)

    def downsampling(self, stage: int, block: DownsamplingBottleneck, bottom: str) -> tuple[str, str]:
        """The block's top and its pooling's mask blob."""
        tag = f"{stage}_0"
        extension = self._extension(tag, block, bottom)
        pool = self.pooling(f"pool{tag}_4", bottom, mask=True)
        shortcut = self.conv(f"conv{tag}_4", block.shortcut[0], block.shortcut[1], pool.top[0])
        total = self.eltwise(f"eltwise{tag}_4", [extension, shortcut])
        return self.activation(f"prelu{tag}_4", block.activation, total), pool.top[1]

    def upsampling(self, stage: int, block: UpsamplingBottleneck, bottom: str, mask: str) -> str:
        tag = f"{stage}_0"
        x = self.activation(f"prelu{tag}_0", block.projection[2],
                            self.conv(f"conv{tag}_0", block.projection[0], block.projection[1], bottom))
        x = self.conv(f"deconv{tag}_1", block.upsample[0], block.upsample[1], x, kind="Deconvolution")
        x = self.activation(f"prelu{tag}_1", block.upsample_activation, x)
        x = self.dropout(f"{tag}_3", block.expansion[1], self.conv(f"conv{tag}_2", block.expansion[0],
                                                                   block.expansion[1], x))
        shortcut = self.conv(f"conv{tag}_4", block.shortcut[0], block.shortcut[1], bottom)
        upsample = self.layer(f"upsample{tag}_4", ("Upsample",), [shortcut, mask])
        if upsample_rule(upsample, self.prototxt).explicit is not None:
            self.report.notes.append(f"{upsample.name}: upsample_h/upsample_w given; this ENet unpools to the size "
                                     "its pooling saw")
        total = self.eltwise(f"eltwise{tag}_4", [x, upsample.top[0]])
        return self.activation(f"prelu{tag}_4", block.activation, total)

    def network(self, data: str, load_classifier: bool) -> str:
        model = self.model
        x = self.initial(data)
        x, mask1 = self.downsampling(1, model.stage1_down, x)
        for number, block in enumerate(model.stage1, start=1):
            x = self.regular(1, number, block, x)
        x, mask2 = self.downsampling(2, model.stage2_down, x)
        for stage, blocks in ((2, model.stage2), (3, model.stage3)):
            for number, block in enumerate(blocks, start=1):
                x = self.regular(stage, number, block, x)
        x = self.upsampling(4, model.stage4_up, x, mask2)
        for number, block in enumerate(model.stage4, start=1):
            x = self.regular(4, number, block, x)
        x = self.upsampling(5, model.stage5_up, x, mask1)
        x = self.regular(5, 1, model.stage5, x)
        return self.conv(CLASSIFIER, model.classifier, None, x, kind="Deconvolution", load=load_classifier)


def _pair(values: tuple[int, int]) -> str:
    return f"{values[0]}x{values[1]}"


def _where(model: nn.Module, module: nn.Module) -> str:
    return next((name for name, candidate in model.named_modules() if candidate is module), type(module).__name__)


def caffe_runs_at(size: tuple[int, int]) -> bool:
    """Whether Caffe itself runs TimoSaemann's ENet at `size`: each Eltwise's branches agree (the 2x2/2
    convolutions floor, the poolings ceil, the Upsample and Deconvolution layers double), the 5x1 with
    pad 1 keeps a row at 1/8, and the output has the input's size."""
    for extent in size:
        half = (extent + 2 - 3) // 2 + 1
        if half != -(-(extent - 2) // 2) + 1 or half % 4 or half // 4 < 3 or 2 * half != extent:
            return False
    return True


def _file_classes(definition: NetDefinition, sizes: ImpliedSizes, weights: CaffeModel, prototxt: Path,
                  caffemodel: Path) -> tuple[int, int]:
    """The class count of the caffemodel's classifier, and the parameters per class of its weights."""
    layer = next((layer for layer in definition.layers if layer.name == CLASSIFIER), None)
    if layer is None:
        raise DataError(prototxt, f"{CLASSIFIER}: no such layer (the classifier of TimoSaemann/ENet's prototxts)")
    inputs = sizes.channels.get(layer.bottom[0]) if layer.bottom else None
    if inputs is None:
        raise DataError(prototxt, f"layer {CLASSIFIER}: the channels it reads do not follow from the layers before it")
    kernel = convolution_geometry(layer, prototxt).kernel       # a Deconvolution's: (inputs, outputs, kh, kw)
    blob = layer_blobs(weights, layer, (1, 2), caffemodel)[0]
    check_blob_shape(blob, (inputs, None, *kernel), f"layer {CLASSIFIER}: blob 0 (weights)", caffemodel)
    return int(blob.shape[1]), inputs * kernel[0] * kernel[1] + 1


def load_caffe_enet(prototxt: str | Path, caffemodel: str | Path, classes: int | None = None,
                    preprocessing: str | None = None, learn_bn: bool = False, seed: int = 0
                    ) -> tuple[ENet, str, CaffeImport]:
    """An ENet(layout="caffe") holding TimoSaemann/ENet's weights (enet_deploy.prototxt with its BN
    layers, or the merged enet_deploy_final.prototxt), in eval mode, with its input convention
    (caffe_bgr unless the data layer says otherwise or `preprocessing` is given) and a report.
    `classes` (default: the file's) other than the file's re-initialises the classifier from `seed`,
    which initialises every module the files do not set. A file that does not fit is a one-line
    DataError naming the file and the layer."""
    if preprocessing is not None and preprocessing not in PREPROCESSINGS:
        raise ValueError(f"unknown preprocessing '{preprocessing}' (known: {', '.join(PREPROCESSINGS)})")
    prototxt, caffemodel = Path(prototxt), Path(caffemodel)
    definition = read_prototxt(prototxt)
    sizes = implied_sizes(definition, prototxt)
    weights = read_caffemodel(caffemodel)
    data = _data_blob(definition, prototxt)
    file_classes, per_class = _file_classes(definition, sizes, weights, prototxt, caffemodel)
    num_classes = classes if classes is not None else file_classes or NUM_TERRAIN_CLASSES
    if num_classes < 1:
        raise ValueError(f"classes must be positive, got {num_classes}")
    check_parameter_count(num_classes * per_class, f"layer {CLASSIFIER} with {num_classes} classes", prototxt)
    chosen = preprocessing or data_preprocessing(definition, data, "enet", prototxt)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        model = ENet(num_classes, preprocessing=chosen, layout="caffe")
    report = CaffeImport("enet", 1.0, chosen, layout="caffe", num_classes=num_classes, file_classes=file_classes,
                         classifier_reinitialised=num_classes != file_classes)
    walk = _Walk(definition, weights, model, report, learn_bn, prototxt, caffemodel)
    with torch.no_grad():
        output = walk.network(data, load_classifier=not report.classifier_reinitialised)
    heads = {output}                                            # Softmax, ArgMax, ... after the classifier
    for layer in definition.layers:
        if layer.name in walk.visited or layer.type in INPUT_TYPES:
            continue
        if layer.type in HEAD_TYPES and layer.bottom and layer.bottom[0] in heads:
            report.ignored.append(layer.name)
            heads.update(layer.top)
            continue
        raise DataError(prototxt, f"layer {layer.name}: a {layer.type} layer where this ENet has none")
    if walk.dropout_scaled:
        report.notes.append("drop layers: SpatialDropoutLayer multiplies by 1/(1-p) at test time, folded into the BN "
                            "before each")
    size, source = declared_input_size(definition, data, prototxt, "ENet")
    if size is not None:
        report.input_size, report.input_source = size, source
        if not caffe_runs_at(size):
            report.notes.append(f"Caffe itself cannot run this net at {size[0]}x{size[1]} (its Eltwise branches "
                                "differ; sizes divisible by 8 from 24 up run); imported anyway")
    return model.eval(), chosen, report
