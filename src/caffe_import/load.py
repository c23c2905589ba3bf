"""The import itself: a Caffe SegNet (SegNet-Tutorial's layout) or the Caffe VGG16's encoder as our SegNet.

`network` "enet" hands over to enet.py. The width comes from conv1_1, the class count from the classifier;
sizes are checked against MAX_PARAMETERS before anything is allocated.
docs/networks.md, "The Caffe weights, without Caffe", has the details.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from src.caffe_import.batchnorm import batch_norm_values
from src.caffe_import.caffemodel import CaffeModel, check_blob_shape, layer_blobs, read_caffemodel, shaped
from src.caffe_import.chain import INPUT_TYPES, ConvStep, read_chain
from src.caffe_import.plan import CLASSIFIER, Target, match_plan, segnet_plan
from src.caffe_import.prototxt import NetDefinition, as_bool, read_prototxt
from src.caffe_import.shapes import (
    UpsampleRule,
    check_convolution,
    check_parameter_count,
    check_pooling,
    check_shapes,
    declared_input_size,
    implied_input_size,
    implied_sizes,
    upsample_rule,
)
from src.core.errors import DataError
from src.core.terrain_classes import NUM_TERRAIN_CLASSES
from src.models.enet import ENet
from src.models.preprocessing import ILSVRC_MEAN_BGR, PREPROCESSINGS
from src.models.segnet import VGG16_STAGES, SegNet, scaled_channels

NETWORKS = ("segnet", "vgg16", "enet")
# TimoSaemann/ENet: scripts/test_segmentation.py feeds cv2.imread's BGR 0-255 with no mean (enet.py)
DEFAULT_PREPROCESSING = {"segnet": "caffe_bgr", "vgg16": "caffe_bgr_mean", "enet": "caffe_bgr"}


@dataclass
class CaffeImport:
    """What an import did: the network read, its width and classes, the input convention, the BN
    forms met, the input size the shapes were checked at, the prototxt layers not imported, notes;
    for ENet the layout its weights fill (src/models/enet.py)."""

    network: str
    width: float
    preprocessing: str
    layout: str = ""
    num_classes: int | None = None
    file_classes: int | None = None
    classifier_reinitialised: bool = False
    batch_norm: list[str] = field(default_factory=list)
    input_size: tuple[int, int] | None = None
    input_source: str = ""
    tensors: int = 0
    ignored: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def summary(self) -> str:
        if self.network == "vgg16":
            classes = "encoder only"
        elif self.classifier_reinitialised:
            classes = f"{self.num_classes} classes (classifier re-initialised; the file has {self.file_classes})"
        else:
            classes = f"{self.num_classes} classes"
        checked = "declared input" if self.network == "enet" else "shapes checked at"
        shapes = (f"{checked} {self.input_size[0]}x{self.input_size[1]} ({self.input_source})"
                  if self.input_size else "shapes not checked (no input size)")
        network = f"{self.network} (layout {self.layout})" if self.layout else f"{self.network} width {self.width:g}"
        parts = [f"{network}, {classes}", f"{self.tensors} tensors",
                 f"BN: {', '.join(self.batch_norm) or 'none'}", f"input {self.preprocessing}", shapes]
        if self.ignored:
            parts.append(f"not imported: {', '.join(self.ignored)}")
        return "; ".join(parts + self.notes)


def data_preprocessing(definition: NetDefinition, data_blob: str, network: str, path: Path) -> str:
    """The input convention: a data layer's transform_param where it has one, else the network's."""
    for layer in definition.layers:
        if layer.type not in INPUT_TYPES or data_blob not in layer.top:
            continue
        transform = layer.params.message("transform_param")
        scale = transform.get("scale", 1.0)
        means = transform.all("mean_value")
        if transform.has("mean_file"):
            raise DataError(path, f"layer {layer.name}: transform_param subtracts a mean_file, which no input "
                                  f"convention here does (known: {', '.join(PREPROCESSINGS)}; see --preprocessing)")
        if not isinstance(scale, int | float) or abs(float(scale) - 1.0) > 1e-9:
            raise DataError(path, f"layer {layer.name}: transform_param scale {scale}: no input convention here "
                                  f"scales Caffe's 0-255 input (known: {', '.join(PREPROCESSINGS)})")
        if not means:
            return "caffe_bgr" if transform.fields else DEFAULT_PREPROCESSING[network]
        if not all(isinstance(value, int | float) for value in means):
            raise DataError(path, f"layer {layer.name}: transform_param mean_value {means}: not all numbers")
        values = [float(v) for v in means] * (3 if len(means) == 1 else 1)
        if len(values) == 3 and all(abs(v - m) < 1.0 for v, m in zip(values, ILSVRC_MEAN_BGR, strict=True)):
            return "caffe_bgr_mean"
        raise DataError(path, f"layer {layer.name}: transform_param mean_value {values}: not the ILSVRC mean "
                              f"{ILSVRC_MEAN_BGR} (known conventions: {', '.join(PREPROCESSINGS)})")
    return DEFAULT_PREPROCESSING[network]


def segnet_parameters(num_classes: int, width: float, in_channels: int = 3) -> int:
    """The parameter count of SegNet(num_classes, width), without building it (src/models/segnet.py:
    each conv_bn_relu a 3x3 convolution with bias and a BatchNorm2d's weight and bias; the decoder
    mirrors the encoder, its last convolution of a stage narrowing to the next stage's width; a 3x3
    classifier with bias)."""
    channels = scaled_channels(width)
    counts = [count for _, count in VGG16_STAGES]
    pairs, previous = [], in_channels                         # (inputs, outputs) of each conv_bn_relu
    for stage_channels, count in zip(channels, counts, strict=True):
        pairs += [(previous, stage_channels)] + [(stage_channels, stage_channels)] * (count - 1)
        previous = stage_channels
    for stage in reversed(range(len(channels))):
        pairs += [(channels[stage], channels[stage])] * (counts[stage] - 1)
        if stage > 0:
            pairs.append((channels[stage], channels[stage - 1]))
    return sum(9 * inputs * outputs + 3 * outputs for inputs, outputs in pairs) + num_classes * (9 * channels[0] + 1)


def copy_values(module: nn.Module, values: dict[str, np.ndarray]) -> int:
    """Copy arrays into the module's tensors of those names (cast, reshaped to theirs); their count."""
    with torch.no_grad():
        for name, value in values.items():
            tensor = getattr(module, name)
            tensor.copy_(torch.from_numpy(np.ascontiguousarray(value)).to(tensor.dtype).view_as(tensor))
    return len(values)


def load_caffe(prototxt: str | Path, caffemodel: str | Path, network: str = "segnet", classes: int | None = None,
               preprocessing: str | None = None, learn_bn: bool = False, seed: int = 0
               ) -> tuple[SegNet | ENet, str, CaffeImport]:
    """A SegNet holding the weights of a Caffe SegNet (`network` "segnet") or, in its encoder, of the
    Caffe VGG16 ("vgg16"; the decoder keeps its initialisation), or an ENet holding TimoSaemann/ENet's
    ("enet": enet.load_caffe_enet), in eval mode, with its input convention and a report. `classes`
    (default: the file's; VGG16: the six terrain classes) other than the file's re-initialises the
    classifier. Every module the files do not set is initialised from `seed`. A file that does not
    fit is a one-line DataError naming the file and the layer."""
    if network not in NETWORKS:
        raise ValueError(f"unknown network '{network}' (known: {', '.join(NETWORKS)})")
    if preprocessing is not None and preprocessing not in PREPROCESSINGS:
        raise ValueError(f"unknown preprocessing '{preprocessing}' (known: {', '.join(PREPROCESSINGS)})")
    if network == "enet":
        from src.caffe_import.enet import load_caffe_enet  # enet.py builds on this module's helpers

        return load_caffe_enet(prototxt, caffemodel, classes, preprocessing=preprocessing, learn_bn=learn_bn,
                               seed=seed)
    prototxt, caffemodel = Path(prototxt), Path(caffemodel)
    definition = read_prototxt(prototxt)
    sizes = implied_sizes(definition, prototxt)
    weights = read_caffemodel(caffemodel)
    chain = read_chain(definition, prototxt, pools_kept=len(VGG16_STAGES) if network == "vgg16" else None)
    layers = {step.layer.name: step for step in chain.steps if isinstance(step, ConvStep)}
    if "conv1_1" not in layers:
        raise DataError(prototxt, "conv1_1: no such convolution in the prototxt")
    first_outputs, _ = check_convolution(layers["conv1_1"].layer, prototxt)
    if first_outputs is None or first_outputs < 1:
        raise DataError(prototxt, f"layer conv1_1: num_output {first_outputs}, expected a positive count (it sets "
                                  "the width)")
    width = first_outputs / VGG16_STAGES[0][0]
    file_classes = None
    if network == "segnet":
        if CLASSIFIER not in layers:
            raise DataError(prototxt, f"{CLASSIFIER}: no such convolution in the prototxt (the classifier; "
                                      "a VGG16 file? use network vgg16)")
        if CLASSIFIER not in weights.layers and not any(name.endswith("_D") for name in weights.layers):
            raise DataError(caffemodel, f"layer {CLASSIFIER}: absent from the caffemodel, which has no decoder "
                                        "(a VGG16 file? use network vgg16)")
        layer = layers[CLASSIFIER].layer
        classifier = layer_blobs(weights, layer, (1, 2), caffemodel)[0]
        check_convolution(layer, prototxt)                   # 3x3, group 1: classes x inputs x 3 x 3 weights
        check_blob_shape(classifier, (None, sizes.channels.get(layer.bottom[0]), 3, 3),
                         f"layer {CLASSIFIER}: blob 0 (weights)", caffemodel)
        file_classes = int(classifier.shape[0])
    num_classes = classes if classes is not None else (file_classes or NUM_TERRAIN_CLASSES)
    if num_classes < 1:
        raise ValueError(f"classes must be positive, got {num_classes}")
    check_parameter_count(segnet_parameters(num_classes, width), f"a SegNet of width {width:g} (conv1_1: num_output "
                          f"{first_outputs}) and {num_classes} classes", prototxt)
    chosen = preprocessing or data_preprocessing(definition, chain.data_blob, network, prototxt)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        model = SegNet(num_classes, width=width, preprocessing=chosen)
    plan = segnet_plan(model, network)
    pairs = match_plan(plan, chain, prototxt)
    report = CaffeImport(network, width, chosen, num_classes=num_classes if network == "segnet" else None,
                         file_classes=file_classes, ignored=chain.ignored)
    if chain.identities:
        sampled = any(as_bool(layer.params.message("dropout_param").get("sample_weights_test"))
                      for layer in chain.identities)
        report.notes.append(f"{', '.join(layer.name for layer in chain.identities)}: Dropout, the identity at test "
                            "time, not imported" + (" (Bayesian SegNet's sample_weights_test sampling is not "
                                                    "reproduced)" if sampled else ""))
    reinitialise = network == "segnet" and num_classes != file_classes
    report.classifier_reinitialised = reinitialise
    rules: dict[int, UpsampleRule] = {}
    masks: dict[int, str | None] = {}
    for target, step in pairs:
        if target.kind == "pool":
            check_pooling(step.layer, prototxt)
            masks[target.stage] = step.mask
            if network == "segnet" and step.mask is None:
                raise DataError(prototxt, f"layer {step.layer.name}: no mask top (SegNet unpools with the indices)")
            continue
        if target.kind == "upsample":
            if step.layer.bottom[1] != masks.get(target.stage):
                raise DataError(prototxt, f"layer {step.layer.name}: reads the mask '{step.layer.bottom[1]}', this "
                                          f"SegNet unpools stage {target.stage} with pool{target.stage}'s "
                                          f"('{masks.get(target.stage)}')")
            rules[target.stage] = upsample_rule(step.layer, prototxt)
            continue
        report.tensors += _import_conv(target, step, weights, model, network, learn_bn, reinitialise, report,
                                       prototxt, caffemodel)
    size, source = declared_input_size(definition, chain.data_blob, prototxt)
    if size is None and network == "segnet":
        size, source = implied_input_size(rules), "implied by upsample_h/upsample_w"
    if size is not None:
        report.input_size, report.input_source = size, source
        check_shapes(pairs, size, rules, f"{size[0]}x{size[1]}, {source}", prototxt)
    elif network == "segnet":
        report.notes.append("no input size: shapes not checked (scale-2 Upsample layers match this network for "
                            "inputs divisible by 32)")
    return model.eval(), chosen, report


def _import_conv(target: Target, step: ConvStep, weights: CaffeModel, model: SegNet, network: str, learn_bn: bool,
                 reinitialise: bool, report: CaffeImport, prototxt: Path, caffemodel: Path) -> int:
    """Copy one convolution (and the BN after it) from the files; the number of tensors set."""
    outputs, bias_term = check_convolution(step.layer, prototxt)
    conv = target.conv
    is_classifier = target.norm is None
    if is_classifier:
        if step.norms or step.relu is not None:
            extra = (step.norms + [step.relu])[0] if step.norms else step.relu
            raise DataError(prototxt, f"layer {extra.name}: after the classifier {target.name}; this SegNet's "
                                      "classifier is a plain convolution")
        if outputs is not None and outputs != report.file_classes:
            report.notes.append(f"{target.name}: num_output {outputs} in the prototxt, {report.file_classes} classes "
                                "in the caffemodel (the blob counts)")
    else:
        if step.relu is None:
            raise DataError(prototxt, f"layer {target.name}: no ReLU after it (this SegNet has conv -> BN -> ReLU)")
        slope = step.relu.params.message("relu_param").get("negative_slope", 0)
        if slope not in (0, 0.0):
            raise DataError(prototxt, f"layer {step.relu.name}: negative_slope {slope}, this SegNet's ReLU has 0")
        if outputs != conv.out_channels:
            raise DataError(prototxt, f"layer {target.name}: num_output {outputs}, a SegNet of width {report.width:g} "
                                      f"(conv1_1's {model.encoder[0][0][0].out_channels}) has {conv.out_channels}")
    blobs = layer_blobs(weights, step.layer, (2,) if bias_term else (1,), caffemodel)
    if is_classifier and reinitialise:
        return 0
    shape = tuple(conv.weight.shape)
    values = {"weight": shaped(blobs[0], shape, f"layer {target.name}: blob 0 (weights)", caffemodel)}
    if bias_term:
        values["bias"] = shaped(blobs[1], (shape[0],), f"layer {target.name}: blob 1 (bias)", caffemodel)
    else:
        values["bias"] = np.zeros(shape[0])
        report.notes.append(f"{target.name}: bias_term false, bias set to 0")
    copied = copy_values(conv, values)
    if is_classifier:
        return copied
    norm = target.norm
    if network == "vgg16" and step.norms:
        report.notes.append(f"{target.name}: a normalisation in a VGG16 file, imported")
    (weight, bias, mean, variance), form = batch_norm_values(step, weights, norm.num_features, norm.eps, learn_bn,
                                                        prototxt, caffemodel, report.notes)
    if form not in report.batch_norm:
        report.batch_norm.append(form)
    return copied + copy_values(norm, {"weight": weight, "bias": bias, "running_mean": mean, "running_var": variance})


def load_caffe_segnet(prototxt: str | Path, caffemodel: str | Path, classes: int | None = None, **options
                      ) -> tuple[SegNet | ENet, str, CaffeImport]:
    """A published Caffe SegNet (SegNet-Tutorial's layout) as our SegNet; see `load_caffe`."""
    return load_caffe(prototxt, caffemodel, "segnet", classes, **options)


def load_caffe_vgg16(prototxt: str | Path, caffemodel: str | Path, classes: int | None = None, **options
                     ) -> tuple[SegNet | ENet, str, CaffeImport]:
    """The Caffe VGG16 (VGG_ILSVRC_16_layers: conv1_1 ... conv5_3; the fc layers are left out) in our
    SegNet's encoder, its BatchNorm2d set to the identity; see `load_caffe`."""
    return load_caffe(prototxt, caffemodel, "vgg16", classes, **options)
