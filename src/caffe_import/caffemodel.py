"""A `.caffemodel` (a binary protobuf `NetParameter`) read by a small wire-format reader, and the layers' blobs.

Field numbers are BVLC caffe.proto's: NetParameter layers 2 (V1), layer 100; LayerParameter name 1, type 2,
bottom 3, top 4, blobs 7; BlobProto data 5 (packed), shape 7; every field not mapped is skipped.
docs/networks.md, "What the importer reads, and where each fact was checked", has the full list and sources.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from src.core.errors import DataError
from src.core.files import read_regular_file

if TYPE_CHECKING:
    from src.caffe_import.prototxt import Message

# wire types (protobuf encoding): 3 and 4 are groups, which caffe.proto does not use
VARINT, FIXED64, LENGTH, FIXED32 = 0, 1, 2, 5

# V1LayerParameter.LayerType number -> (enum name, the type string Caffe upgrades it to)
V1_LAYER_TYPES = {
    0: ("NONE", ""), 35: ("ABSVAL", "AbsVal"), 1: ("ACCURACY", "Accuracy"), 30: ("ARGMAX", "ArgMax"),
    2: ("BNLL", "BNLL"), 3: ("CONCAT", "Concat"), 37: ("CONTRASTIVE_LOSS", "ContrastiveLoss"),
    4: ("CONVOLUTION", "Convolution"), 5: ("DATA", "Data"), 39: ("DECONVOLUTION", "Deconvolution"),
    6: ("DROPOUT", "Dropout"), 32: ("DUMMY_DATA", "DummyData"), 7: ("EUCLIDEAN_LOSS", "EuclideanLoss"),
    25: ("ELTWISE", "Eltwise"), 38: ("EXP", "Exp"), 8: ("FLATTEN", "Flatten"), 9: ("HDF5_DATA", "HDF5Data"),
    10: ("HDF5_OUTPUT", "HDF5Output"), 28: ("HINGE_LOSS", "HingeLoss"), 11: ("IM2COL", "Im2col"),
    12: ("IMAGE_DATA", "ImageData"), 13: ("INFOGAIN_LOSS", "InfogainLoss"), 14: ("INNER_PRODUCT", "InnerProduct"),
    15: ("LRN", "LRN"), 29: ("MEMORY_DATA", "MemoryData"),
    16: ("MULTINOMIAL_LOGISTIC_LOSS", "MultinomialLogisticLoss"), 34: ("MVN", "MVN"), 17: ("POOLING", "Pooling"),
    26: ("POWER", "Power"), 18: ("RELU", "ReLU"), 19: ("SIGMOID", "Sigmoid"),
    27: ("SIGMOID_CROSS_ENTROPY_LOSS", "SigmoidCrossEntropyLoss"), 36: ("SILENCE", "Silence"),
    20: ("SOFTMAX", "Softmax"), 21: ("SOFTMAX_LOSS", "SoftmaxWithLoss"), 22: ("SPLIT", "Split"),
    33: ("SLICE", "Slice"), 23: ("TANH", "TanH"), 24: ("WINDOW_DATA", "WindowData"), 31: ("THRESHOLD", "Threshold"),
}
V1_TYPE_BY_NAME = {name: upgraded for name, upgraded in V1_LAYER_TYPES.values()}


class _Malformed(Exception):
    """Raised inside the wire reader; turned into a DataError naming the file (and the layer)."""


class _Truncated(_Malformed):
    """A length-delimited field that runs past the end of its message (or of the file)."""

    def __init__(self, number: int, start: int, size: int, end: int):
        super().__init__(f"field {number}: {size} bytes announced at byte {start}, {end - start} left (truncated file)")
        self.number, self.start, self.size, self.end = number, start, size, end


@dataclass(frozen=True)
class Blob:
    """One BlobProto: its shape (BlobShape.dim, else the legacy num/channels/height/width, else the
    value count) and its values, flat (float32, or float64 from double_data)."""

    shape: tuple[int, ...]
    data: np.ndarray

    def array(self) -> np.ndarray:
        return self.data.reshape(self.shape)


@dataclass
class CaffeLayer:
    """A layer of a caffemodel (or of a prototxt: then `blobs` is empty and `params` holds its text)."""

    name: str
    type: str
    bottom: list[str] = field(default_factory=list)
    top: list[str] = field(default_factory=list)
    blobs: list[Blob] = field(default_factory=list)
    params: Message | None = None


@dataclass
class CaffeModel:
    """The layers of a caffemodel, by name; `v1`: the file uses the deprecated `layers` field."""

    name: str
    layers: dict[str, CaffeLayer]
    v1: bool


# ------------------------------------------------------------------------------------ wire format


def _varint(data: bytes, position: int, end: int) -> tuple[int, int]:
    result, shift = 0, 0
    while True:
        if position >= end:
            raise _Malformed(f"truncated varint at byte {position}")
        byte = data[position]
        position += 1
        result |= (byte & 0x7F) << shift
        if not byte & 0x80:
            return result, position
        shift += 7
        if shift >= 70:
            raise _Malformed(f"varint longer than 10 bytes at byte {position}")


def _fields(data: bytes, start: int, end: int):
    """(field number, wire type, value) of a message: an int for VARINT, (start, end) for LENGTH,
    FIXED32 and FIXED64 (the byte range)."""
    position = start
    while position < end:
        key, position = _varint(data, position, end)
        number, wire = key >> 3, key & 7
        if number == 0:
            raise _Malformed(f"field number 0 at byte {position}")
        if wire == VARINT:
            value, position = _varint(data, position, end)
        elif wire == LENGTH:
            size, position = _varint(data, position, end)
            if position + size > end:
                raise _Truncated(number, position, size, end)
            value, position = (position, position + size), position + size
        elif wire in (FIXED32, FIXED64):
            size = 4 if wire == FIXED32 else 8
            if position + size > end:
                raise _Malformed(f"field {number}: truncated {8 * size}-bit value at byte {position}")
            value, position = (position, position + size), position + size
        elif wire in (3, 4):
            raise _Malformed(f"a group (wire type {wire}) at byte {position}, which caffe.proto does not use")
        else:
            raise _Malformed(f"wire type {wire} at byte {position}: no such type, not protobuf")
        yield number, wire, value


def _expect(number: int, wire: int, allowed: tuple[int, ...], what: str) -> None:
    if wire not in allowed:
        raise _Malformed(f"{what} (field {number}) has wire type {wire}")


def _string(data: bytes, span: tuple[int, int], what: str) -> str:
    try:
        return bytes(data[span[0]:span[1]]).decode("utf-8")
    except UnicodeDecodeError as error:
        raise _Malformed(f"{what} is not UTF-8 text") from error


def _varints(data: bytes, wire: int, value, what: str) -> list[int]:
    """A repeated integer field's values from one occurrence (packed or not)."""
    if wire == VARINT:
        return [value]
    _expect(0, wire, (LENGTH,), what)
    values, position = [], value[0]
    while position < value[1]:
        number, position = _varint(data, position, value[1])
        values.append(number)
    return values


class _Reals:
    """The values of a repeated float (size 4) or double (size 8) field, kept as runs of the file's
    bytes: a packed occurrence is one run, consecutive unpacked ones (tag, value, tag, value, ...) one
    strided run, so that a million unpacked values cost one array, not a million."""

    def __init__(self, data: bytes, size: int, what: str):
        self.data, self.size, self.what = data, size, what
        self.runs: list[tuple[int, int, int, bool]] = []       # (start, count, stride, unpacked)

    def add(self, wire: int, value: tuple[int, int]) -> None:
        """One occurrence of the field."""
        _expect(0, wire, (LENGTH, FIXED32 if self.size == 4 else FIXED64), self.what)
        start, end = value
        if wire == LENGTH:
            if (end - start) % self.size:
                raise _Malformed(f"{self.what}: {end - start} bytes of packed {8 * self.size}-bit values")
            self.runs.append((start, (end - start) // self.size, self.size, False))
            return
        if self.runs and self.runs[-1][3]:
            first, count, stride, _ = self.runs[-1]
            stride = start - first if count == 1 else stride
            if start == first + count * stride:
                self.runs[-1] = (first, count + 1, stride, True)
                return
        self.runs.append((start, 1, self.size, True))

    def array(self) -> np.ndarray | None:
        """The values in order, None if the field never occurred."""
        if not self.runs:
            return None
        dtype = "<f4" if self.size == 4 else "<f8"
        return np.concatenate([np.ndarray((count,), dtype, self.data, start, (stride,))
                               for start, count, stride, _ in self.runs])


# --------------------------------------------------------------------------------------- messages


def _blob_shape(data: bytes, span: tuple[int, int]) -> list[int]:
    dims: list[int] = []
    for number, wire, value in _fields(data, *span):
        if number == 1:
            dims.extend(_varints(data, wire, value, "BlobShape.dim"))
    return dims


def _blob(data: bytes, span: tuple[int, int]) -> Blob:
    shape: list[int] | None = None
    legacy = {}
    floats, doubles = _Reals(data, 4, "BlobProto.data"), _Reals(data, 8, "BlobProto.double_data")
    for number, wire, value in _fields(data, *span):
        if number == 7:
            _expect(number, wire, (LENGTH,), "BlobProto.shape")
            shape = _blob_shape(data, value)
        elif number == 5:
            floats.add(wire, value)
        elif number == 8:
            doubles.add(wire, value)
        elif number in (1, 2, 3, 4):
            _expect(number, wire, (VARINT,), "BlobProto.num/channels/height/width")
            legacy[number] = value
    if (single := floats.array()) is not None:
        values = single.astype(np.float32, copy=False)
    elif (double := doubles.array()) is not None:
        values = double.astype(np.float64, copy=False)
    else:
        values = np.zeros(0, dtype=np.float32)
    if shape is None:
        # Blob::FromProto: the legacy 4-D shape when any of num/channels/height/width is set
        shape = [legacy.get(i, 0) for i in (1, 2, 3, 4)] if legacy else [values.size]
    if math.prod(shape) != values.size:
        raise _Malformed(f"a blob of shape {tuple(shape)} holds {values.size} values")
    return Blob(tuple(int(d) for d in shape), values)


def _layer(data: bytes, span: tuple[int, int], v1: bool) -> CaffeLayer:
    """A LayerParameter, or with `v1` a V1LayerParameter (its enum type upgraded to the string)."""
    name_field, type_field, bottom_field, top_field, blobs_field = (4, 5, 2, 3, 6) if v1 else (1, 2, 3, 4, 7)
    layer = CaffeLayer(name="", type="")
    blob_spans = []
    for number, wire, value in _fields(data, *span):
        if number == name_field:
            _expect(number, wire, (LENGTH,), "layer name")
            layer.name = _string(data, value, "a layer name")
        elif number == type_field:
            if v1:
                _expect(number, wire, (VARINT,), "V1 layer type")
                layer.type = V1_LAYER_TYPES.get(value, (None, f"V1 type {value}"))[1]
            else:
                _expect(number, wire, (LENGTH,), "layer type")
                layer.type = _string(data, value, "a layer type")
        elif number in (bottom_field, top_field):
            _expect(number, wire, (LENGTH,), "bottom/top")
            (layer.bottom if number == bottom_field else layer.top).append(_string(data, value, "a blob name"))
        elif number == blobs_field:
            _expect(number, wire, (LENGTH,), "blobs")
            blob_spans.append(value)
        elif v1 and number == 1:
            raise _Malformed("a V0 layer (the pre-2014 format): upgrade the file with Caffe's "
                             "upgrade_net_proto_binary first")
    for index, blob_span in enumerate(blob_spans):
        try:
            layer.blobs.append(_blob(data, blob_span))
        except _Malformed as error:
            raise _Malformed(f"layer {layer.name or '?'}: blob {index}: {error}") from None
    return layer


def _partial_name(data: bytes, start: int, v1: bool) -> str:
    """The name of a layer the file cuts short, if its name field came before the cut."""
    try:
        for number, wire, value in _fields(data, start, len(data)):
            if number == (4 if v1 else 1) and wire == LENGTH:
                return _string(data, value, "a layer name")
    except _Malformed:
        pass
    return "?"


def read_caffemodel(path: str | Path) -> CaffeModel:
    """The layers (name, type, bottom, top, blobs) of a binary NetParameter; DataError if the file
    is missing, not a regular file, truncated, not protobuf, or holds no named layer."""
    data = read_regular_file(path)
    if not data:
        raise DataError(path, "empty file, not a caffemodel")
    if data.startswith(b"\x89HDF"):
        raise DataError(path, "an HDF5 caffemodel (.caffemodel.h5); only the protobuf format is read")
    name, spans = "", []
    try:
        try:
            for number, wire, value in _fields(data, 0, len(data)):
                if number == 1:
                    _expect(number, wire, (LENGTH,), "NetParameter.name")
                    name = _string(data, value, "the net name")
                elif number in (2, 100):
                    _expect(number, wire, (LENGTH,), "NetParameter.layer(s)")
                    spans.append((value, number == 2))
        except _Truncated as error:
            if error.number not in (2, 100) or error.end != len(data):
                raise
            layer = _partial_name(data, error.start, error.number == 2)
            raise DataError(path, f"truncated: layer {layer} announces {error.size} bytes at byte {error.start}, "
                                  f"the file ends {error.end - error.start} bytes later") from None
        layers = [_layer(data, span, v1) for span, v1 in spans]
    except _Malformed as error:
        raise DataError(path, f"not a readable caffemodel: {error}") from None
    if not layers:
        raise DataError(path, "no layers: not a Caffe NetParameter (caffemodel)")
    by_name: dict[str, CaffeLayer] = {}
    for index, layer in enumerate(layers):
        if not layer.name:
            raise DataError(path, f"layer #{index} has no name")
        if layer.name in by_name:
            raise DataError(path, f"layer {layer.name}: named twice")
        by_name[layer.name] = layer
    return CaffeModel(name, by_name, v1=any(v1 for _, v1 in spans))


# ------------------------------------------------------------------------------------ blobs of a layer


def _file_layer(weights: CaffeModel, layer: CaffeLayer, path: Path) -> CaffeLayer:
    found = weights.layers.get(layer.name)
    if found is None:
        raise DataError(path, f"layer {layer.name}: absent from the caffemodel")
    if found.type and found.type != layer.type:
        raise DataError(path, f"layer {layer.name}: a {found.type} layer in the caffemodel, {layer.type} in the "
                              "prototxt")
    return found


def layer_blobs(weights: CaffeModel, layer: CaffeLayer, counts: tuple[int, ...], path: Path) -> list[np.ndarray]:
    """The blobs the caffemodel holds for the prototxt's `layer` (same name, same type), as arrays;
    DataError unless there are `counts` of them."""
    found = _file_layer(weights, layer, path)
    if len(found.blobs) not in counts:
        expected = " or ".join(str(c) for c in counts)
        raise DataError(path, f"layer {layer.name}: {len(found.blobs)} blob(s), a {layer.type} layer here has "
                              f"{expected}")
    return [blob.array() for blob in found.blobs]


def check_blob_shape(array: np.ndarray, expected: tuple[int | None, ...], where: str, path: Path) -> None:
    """DataError unless `array` has the dims `expected` (None: any size there, e.g. a classifier's
    class count; a dim the prototxt does not tell)."""
    if array.ndim != len(expected) or any(want is not None and dim != want
                                          for dim, want in zip(array.shape, expected, strict=True)):
        shown = ", ".join("any" if want is None else str(want) for want in expected)
        raise DataError(path, f"{where}: shape {tuple(array.shape)}, the prototxt implies ({shown})")


def shaped(array: np.ndarray, shape: tuple[int, ...], where: str, path: Path) -> np.ndarray:
    """`array` as `shape`: as it is, or for a vector any shape of singleton dims around it (Caffe's
    legacy 1x1x1xC bias, the BN layer's 1xCx1x1)."""
    if array.shape == shape:
        return array
    if len(shape) == 1 and array.size == shape[0] and sum(d != 1 for d in array.shape) <= 1:
        return array.reshape(shape)
    raise DataError(path, f"{where}: shape {tuple(array.shape)}, expected {shape}")
