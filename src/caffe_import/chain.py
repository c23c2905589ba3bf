"""The prototxt as our SegNet's plain chain of steps: conv -> BN (or BatchNorm -> Scale) -> ReLU,
pooling with its mask (second top), Upsample reading [values, mask], each layer reading the blob
before it; Dropout (the identity at test time) and loss/softmax heads are left out, and the first
layer that does not fit is a one-line DataError. Layer types as Caffe names them (BVLC caffe,
caffe-segnet's `BN` and `Upsample`; SegNet-Tutorial's prototxts)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from src.caffe_import.caffemodel import CaffeLayer
from src.caffe_import.prototxt import NetDefinition
from src.core.errors import DataError

INPUT_TYPES = frozenset({"Input", "Data", "DenseImageData", "ImageData", "MemoryData", "HDF5Data", "DummyData",
                         "WindowData"})
HEAD_TYPES = frozenset({"Softmax", "ArgMax", "SoftmaxWithLoss", "Accuracy", "Silence"})
CHAIN_TYPES = frozenset({"Convolution", "BN", "BatchNorm", "Scale", "ReLU", "Pooling", "Upsample", "Dropout"})


@dataclass
class ConvStep:
    """A convolution with the normalisation layers and the ReLU that follow it."""

    layer: CaffeLayer
    norms: list[CaffeLayer] = field(default_factory=list)
    relu: CaffeLayer | None = None


@dataclass
class PoolStep:
    """A pooling layer and its mask top (None without one)."""

    layer: CaffeLayer
    mask: str | None


@dataclass
class UpsampleStep:
    """An Upsample layer (bottoms: values, pooling mask)."""

    layer: CaffeLayer


@dataclass
class Chain:
    """The steps in order, the input blob, the layers left out by name, the Dropout layers."""

    steps: list
    data_blob: str
    ignored: list[str]
    identities: list[CaffeLayer]


def _can_follow(norms: list[CaffeLayer], kind: str) -> bool:
    """conv -> BN | BatchNorm [-> Scale] | Scale, before the ReLU."""
    if not norms:
        return True
    return kind == "Scale" and [layer.type for layer in norms] == ["BatchNorm"]


def read_chain(definition: NetDefinition, path: Path, pools_kept: int | None) -> Chain:
    """The prototxt as our network's chain of steps. After `pools_kept` poolings (VGG16: the
    classifier head) everything is left out; loss/softmax heads are left out anywhere."""
    data_blob = definition.inputs[0] if definition.inputs else None
    current = data_blob
    steps: list = []
    ignored: list[str] = []
    identities: list[CaffeLayer] = []
    pools = 0
    for layer in definition.layers:
        if pools_kept is not None and pools >= pools_kept:
            ignored.append(layer.name)
            continue
        if layer.type in INPUT_TYPES:
            if current is None and layer.top:
                current = data_blob = layer.top[0]
            continue
        if layer.type in HEAD_TYPES:
            ignored.append(layer.name)
            continue
        if layer.type not in CHAIN_TYPES:
            hint = " (a VGG16 file? use network vgg16)" if layer.type == "InnerProduct" else ""
            raise DataError(path, f"layer {layer.name}: type '{layer.type}' has no counterpart in this SegNet{hint}")
        if current is None:
            raise DataError(path, f"layer {layer.name}: no input before it (no 'input:' and no data layer)")
        if not layer.bottom or layer.bottom[0] != current:
            found = repr(layer.bottom[0]) if layer.bottom else "nothing"
            raise DataError(path, f"layer {layer.name}: reads {found}, expected '{current}' (the blob before it: "
                                  "this importer maps SegNet's plain chain)")
        if not layer.top:
            raise DataError(path, f"layer {layer.name}: no top")
        last = steps[-1] if steps else None
        if layer.type == "Convolution":
            steps.append(ConvStep(layer))
        elif layer.type in ("BN", "BatchNorm", "Scale", "ReLU"):
            if not isinstance(last, ConvStep) or last.relu is not None or (
                    layer.type != "ReLU" and not _can_follow(last.norms, layer.type)):
                after = f" after {last.layer.name}" if last is not None else ""
                raise DataError(path, f"layer {layer.name}: a {layer.type} layer here{after} does not fit "
                                      "conv -> BN (or BatchNorm -> Scale) -> ReLU")
            if layer.type == "ReLU":
                last.relu = layer
            else:
                last.norms.append(layer)
        elif layer.type == "Pooling":
            pools += 1
            steps.append(PoolStep(layer, layer.top[1] if len(layer.top) > 1 else None))
        elif layer.type == "Upsample":
            if len(layer.bottom) != 2:
                raise DataError(path, f"layer {layer.name}: an Upsample needs 2 bottoms (values, pooling mask)")
            steps.append(UpsampleStep(layer))
        else:                                                       # Dropout: the identity at test time
            identities.append(layer)
        current = layer.top[0]
    if data_blob is None:
        raise DataError(path, "no input: neither 'input:' nor a data layer")
    return Chain(steps, data_blob, ignored, identities)
