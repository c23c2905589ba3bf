"""A `.prototxt` (protobuf text format) read by a small parser, without the protobuf package, and
the net definition it holds: layers (V1 `layers` blocks upgraded to Caffe's type strings, BVLC
`src/caffe/util/upgrade_proto.cpp`), the TEST-phase net (BVLC caffe.proto NetStateRule), the
net-level input shapes. A prototxt that does not parse is a one-line `DataError(path, problem)` with
its line number; so is one that is not a regular file, not UTF-8, over MAX_PROTOTXT_BYTES, or nested
deeper than MAX_DEPTH (the parser recurses once per block)."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from src.caffe_import.caffemodel import V1_LAYER_TYPES, V1_TYPE_BY_NAME, CaffeLayer
from src.core.errors import DataError
from src.core.files import read_regular_file

# caffe.proto's messages nest a few blocks deep in a prototxt (layer > convolution_param > weight_filler:
# 3; one more in a solver's net_param); the parser recurses per block, so a deeper file is refused
MAX_DEPTH = 100
# a net definition is some kilobytes to some tens of kilobytes of text (a few hundred layers); the
# parser's tokens take ~50 times a file's size in memory, so a bigger file is refused before it is read
MAX_PROTOTXT_BYTES = 4 * 2**20


class Identifier(str):
    """An unquoted word of the text format: an enum value (MAX, INFERENCE, CONVOLUTION) or a bool."""


class Message:
    """A parsed text-format message: its fields in order, repeated keys kept."""

    def __init__(self, fields: list[tuple[str, object]] | None = None):
        self.fields = fields or []

    def all(self, key: str) -> list:
        return [value for name, value in self.fields if name == key]

    def has(self, key: str) -> bool:
        return any(name == key for name, _ in self.fields)

    def get(self, key: str, default=None):
        """The last value of `key` (the text format's rule for a non-repeated field), else `default`."""
        values = self.all(key)
        return values[-1] if values else default

    def message(self, key: str) -> Message:
        """The sub-message `key` (an empty one if absent)."""
        value = self.get(key)
        return value if isinstance(value, Message) else Message()

    def __repr__(self) -> str:
        return f"Message({self.fields!r})"


_TOKEN = re.compile(r"""
    (?P<space>[ \t\r\f\v]+) | (?P<newline>\n) | (?P<comment>\#[^\n]*)
  | (?P<string>"(?:[^"\\\n]|\\.)*"|'(?:[^'\\\n]|\\.)*')
  | (?P<number>[-+]?(?:0[xX][0-9a-fA-F]+|(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)[fF]?(?![A-Za-z_0-9]))
  | (?P<word>-?[A-Za-z_][A-Za-z0-9_]*)
  | (?P<punct>[{}:<>\[\],;])
""", re.VERBOSE)
_ESCAPES = {"n": "\n", "t": "\t", "r": "\r", "\\": "\\", "'": "'", '"': '"', "a": "\a", "b": "\b",
            "f": "\f", "v": "\v", "?": "?"}


def _unescape(body: str) -> str:
    out, i = [], 0
    while i < len(body):
        char = body[i]
        if char != "\\":
            out.append(char)
            i += 1
            continue
        following = body[i + 1]
        if following in _ESCAPES:
            out.append(_ESCAPES[following])
            i += 2
        elif following in "xX" and re.match(r"[0-9a-fA-F]{1,2}", body[i + 2:]):
            digits = re.match(r"[0-9a-fA-F]{1,2}", body[i + 2:]).group()
            out.append(chr(int(digits, 16)))
            i += 2 + len(digits)
        elif following in "01234567":
            digits = re.match(r"[0-7]{1,3}", body[i + 1:]).group()
            out.append(chr(int(digits, 8)))
            i += 1 + len(digits)
        else:
            raise ValueError(f"unknown escape \\{following}")
    return "".join(out)


def _number(text: str) -> int | float:
    body = text[:-1] if text[-1] in "fF" and not text.lower().startswith(("0x", "-0x", "+0x")) else text
    if re.fullmatch(r"[-+]?0[xX][0-9a-fA-F]+", body):
        return int(body, 16)
    if re.fullmatch(r"[-+]?\d+", body) and text[-1] not in "fF":
        return int(body)
    return float(body)


class _Parser:
    def __init__(self, text: str, path: str | Path):
        self.path = path
        self.tokens: list[tuple[str, str, int]] = []          # (kind, text, line)
        line, position = 1, 0
        while position < len(text):
            match = _TOKEN.match(text, position)
            if match is None:
                raise DataError(path, f"line {line}: cannot read {text[position:position + 20]!r}")
            kind = match.lastgroup
            if kind == "newline":
                line += 1
            elif kind not in ("space", "comment"):
                self.tokens.append((kind, match.group(), line))
            position = match.end()
        self.index = 0
        self.end_line = line
        self.depth = 0

    def fail(self, problem: str, line: int | None = None):
        raise DataError(self.path, f"line {line or self.line()}: {problem}")

    def line(self) -> int:
        return self.tokens[self.index][2] if self.index < len(self.tokens) else self.end_line

    def peek(self) -> tuple[str, str, int] | None:
        return self.tokens[self.index] if self.index < len(self.tokens) else None

    def take(self) -> tuple[str, str, int]:
        token = self.peek()
        if token is None:
            self.fail("unexpected end of file")
        self.index += 1
        return token

    def block(self, opening: str, line: int) -> Message:
        """The block that `opening` ('{' or '<') on `line` opens, at most MAX_DEPTH blocks deep."""
        if self.depth == MAX_DEPTH:
            self.fail(f"blocks nested more than {MAX_DEPTH} deep", line)
        self.depth += 1
        value = self.message("}" if opening == "{" else ">", line)
        self.depth -= 1
        return value

    def message(self, closing: str | None, opened_at: int = 0) -> Message:
        fields: list[tuple[str, object]] = []
        while True:
            token = self.peek()
            if token is None:
                if closing is not None:
                    self.fail(f"the block opened on line {opened_at} is never closed", self.end_line)
                return Message(fields)
            kind, text, line = token
            if kind == "punct" and text in "}>":
                if closing != text:
                    self.fail(f"unexpected '{text}'")
                self.index += 1
                return Message(fields)
            if kind != "word" or text.startswith("-"):
                self.fail(f"expected a field name, found {text!r}")
            self.index += 1
            fields.extend((text, value) for value in self.field_values(text))
            following = self.peek()
            if following is not None and following[0] == "punct" and following[1] in ",;":
                self.index += 1

    def field_values(self, key: str) -> list:
        kind, text, line = self.take()
        if kind == "punct" and text == ":":
            following = self.peek()
            if following is not None and following[0] == "punct" and following[1] in "{<":
                kind, text, line = self.take()
            elif following is not None and following[0] == "punct" and following[1] == "[":
                self.take()
                return self.list_values(key)
            else:
                return [self.scalar(key)]
        if kind == "punct" and text in "{<":
            return [self.block(text, line)]
        self.fail(f"expected ':' or '{{' after '{key}', found {text!r}", line)
        return []

    def list_values(self, key: str) -> list:
        values: list = []
        following = self.peek()
        if following is not None and following[1] == "]":
            self.take()
            return values
        while True:
            following = self.peek()
            if following is not None and following[0] == "punct" and following[1] in "{<":
                _, text, line = self.take()
                values.append(self.block(text, line))
            else:
                values.append(self.scalar(key))
            kind, text, line = self.take()
            if text == "]":
                return values
            if text != ",":
                self.fail(f"expected ',' or ']' in the list of '{key}', found {text!r}", line)

    def scalar(self, key: str):
        kind, text, line = self.take()
        if kind == "string":
            pieces = [text]
            while (following := self.peek()) is not None and following[0] == "string":   # "a" "b" -> "ab"
                pieces.append(self.take()[1])
            try:
                return "".join(_unescape(piece[1:-1]) for piece in pieces)
            except ValueError as error:
                self.fail(f"'{key}': {error}", line)
        if kind == "number":
            return _number(text)
        if kind == "word":
            lowered = text.lower()
            if lowered in ("inf", "infinity", "-inf", "-infinity", "nan", "-nan"):
                return float(lowered.replace("infinity", "inf"))
            if not text.startswith("-"):
                return Identifier(text)
        self.fail(f"expected a value for '{key}', found {text!r}", line)
        return None


def parse_prototxt(text: str, path: str | Path = "<prototxt>") -> Message:
    """A protobuf text-format document as a Message: `key: value` (strings with C escapes, numbers,
    enum words, `[a, b]` lists), `key { ... }` / `key: { ... }` / `key < ... >` blocks, `#` comments,
    optional `,` / `;` separators. DataError(path, "line N: problem") if it does not parse or nests
    blocks deeper than MAX_DEPTH."""
    return _Parser(text, path).message(None)


def as_bool(value, default: bool = False) -> bool:
    """A text-format bool (true/false, True/False, t/f, 1/0)."""
    if value is None:
        return default
    if isinstance(value, int | float) and not isinstance(value, bool):
        return bool(value)
    return str(value).lower() in ("true", "t", "1")


@dataclass
class NetDefinition:
    """A prototxt: the net's name, its layers in order (the TEST-phase net: layers that only the
    TRAIN phase includes are dropped), the net-level inputs and their shapes (input_shape / input_dim),
    and whether it uses the deprecated `layers` blocks."""

    name: str
    layers: list[CaffeLayer]
    inputs: list[str]
    input_shapes: list[tuple[int, ...]]
    v1: bool


def _in_test_phase(layer: Message) -> bool:
    """Caffe's NetStateRule for a net in the TEST phase (phase only: levels and stages are not used
    by the published prototxts)."""
    def phase(rule) -> str:
        return str(rule.get("phase", "")) if isinstance(rule, Message) else ""

    includes, excludes = layer.all("include"), layer.all("exclude")
    if includes:
        return any(phase(rule) in ("", "TEST", "1") for rule in includes)
    return not any(phase(rule) in ("TEST", "1") for rule in excludes)


def read_prototxt(path: str | Path) -> NetDefinition:
    """The layers (name, type, bottom, top, and the whole layer block as `params`) of a prototxt,
    `layer` or V1 `layers` blocks (V1 enum types upgraded to Caffe's type strings)."""
    try:
        text = read_regular_file(path, MAX_PROTOTXT_BYTES).decode("utf-8")
    except UnicodeDecodeError as error:
        raise DataError(path, f"cannot read: not UTF-8 text (byte {error.start}: a binary file?)") from None
    document = parse_prototxt(text, path)
    if document.has("layer") and document.has("layers"):      # Caffe refuses to upgrade such a net too
        raise DataError(path, "mixes 'layer' and the deprecated 'layers' blocks")
    v1 = document.has("layers")
    blocks = [(block, v1) for block in document.all("layers" if v1 else "layer")]
    layers = []
    for index, (block, v1) in enumerate(blocks):
        if not isinstance(block, Message):
            raise DataError(path, f"layer #{index} is not a {{ ... }} block")
        name = block.get("name")
        if not isinstance(name, str) or not name:
            raise DataError(path, f"layer #{index} has no name")
        kind = block.get("type", "")
        if v1 and isinstance(kind, Identifier):
            kind = V1_TYPE_BY_NAME.get(str(kind), str(kind))
        elif v1 and isinstance(kind, int):
            kind = V1_LAYER_TYPES.get(kind, (None, f"V1 type {kind}"))[1]
        if not isinstance(kind, str):
            raise DataError(path, f"layer {name}: type {kind!r} is not a name")
        if not _in_test_phase(block):
            continue
        bottoms, tops = block.all("bottom"), block.all("top")
        if not all(isinstance(blob, str) for blob in bottoms + tops):
            raise DataError(path, f"layer {name}: bottom/top must be quoted blob names")
        layers.append(CaffeLayer(name, str(kind), list(bottoms), list(tops), params=block))
    shapes = []
    for shape in document.all("input_shape"):
        dims = shape.all("dim") if isinstance(shape, Message) else []
        if not all(isinstance(d, int) for d in dims):
            raise DataError(path, f"input_shape: dims {dims}, expected integers")
        shapes.append(tuple(dims))
    dims = document.all("input_dim")
    if dims:
        if len(dims) % 4 or not all(isinstance(d, int) for d in dims):
            raise DataError(path, f"input_dim: {len(dims)} values, expected 4 integers per input")
        shapes.extend(tuple(dims[i:i + 4]) for i in range(0, len(dims), 4))
    inputs = [str(name) for name in document.all("input")]
    return NetDefinition(str(document.get("name", "")), layers, inputs, shapes, v1=v1)
