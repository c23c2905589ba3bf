"""MATLAB v5 .mat files (GeoMat patches, ADE20K's index_ade20k.mat) read under a byte budget.

scipy.io.loadmat believes what a file declares: a compressed variable inflates to whatever it holds,
and a cell or struct array is allocated at its declared size before its elements are read, so a file
of a few kilobytes can take gigabytes. Here the variables to load are walked first, inflated as they
are read and never held whole, and a variable that would inflate to or declare more than the budget,
or whose element counts its bytes cannot hold, is a DataError naming the file and the variable; only
then does scipy load it. (scipy.io.whosmat reads the same top-level headers, but not what a struct
holds: index_ade20k.mat is one 1x1 struct.)

Layout (MathWorks, "MAT-File Format", matfile_format.pdf, Level 5): a 128-byte header whose last 4
bytes are the version (0x0100; 0x0200 for v7.3, which is HDF5) and the endian indicator 'IM'; then
data elements, each an 8-byte tag (type, byte count) and its data padded to 8 bytes, or a small
element (byte count and type in the tag's first 4 bytes, up to 4 data bytes in the other 4). A
variable is miMATRIX, or miCOMPRESSED (zlib around one miMATRIX): array flags (class in the low
byte, complex bit 0x800), dimensions, name, then by class: each cell a miMATRIX; a struct's field
name length, field names, each element's fields as miMATRIX; an object's class name before those;
numeric, char or sparse data."""

from __future__ import annotations

import io
import math
import struct
import zlib
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import BinaryIO, NamedTuple

import numpy as np
import scipy.io

from src.core.errors import DataError
from src.core.files import check_regular_file

MI_INT8, MI_MATRIX, MI_COMPRESSED = 1, 14, 15
CELL, STRUCT, OBJECT, CHAR, SPARSE = 1, 2, 3, 4, 5
# bytes per element of what scipy makes of a char (numpy "U") or numeric class (6 double ... 15 uint64)
ELEMENT_BYTES = {CHAR: 4, 6: 8, 7: 4, 8: 1, 9: 1, 10: 2, 11: 2,
                 12: 4, 13: 4, 14: 8, 15: 8}
MAX_DEPTH = 32              # cells in cells; the formats read here nest two deep
MAX_HEADER_BYTES = 4096     # dimensions, a name, field names: a few bytes each in real files
_CHUNK = 1 << 20
_READ_ERRORS = (scipy.io.matlab.MatReadError, ValueError, TypeError, OSError, NotImplementedError,
                zlib.error, struct.error)


class _Refused(Exception):
    """What is wrong with a variable, for the DataError of its file."""


class _Header(NamedTuple):
    mclass: int
    complex: bool
    nzmax: int
    dims: tuple[int, ...]
    name: str


class _VariableBytes:
    """One variable's bytes as they are read from the file, inflated when it is compressed; never
    more than `limit` of them."""

    def __init__(self, handle: BinaryIO, size: int, compressed: bool, limit: int):
        self._handle, self._left, self._limit = handle, size, limit
        self._inflater = zlib.decompressobj() if compressed else None
        self._buffer = b""
        self.position = 0

    def read(self, count: int) -> bytes:
        if self.position + count > self._limit:
            raise _Refused(f"inflates to more than {_size(self._limit)}")
        parts, held = [self._buffer], len(self._buffer)
        while held < count:
            parts.append(self._more())
            if not parts[-1]:
                raise _Refused("is cut short (its bytes end inside it)")
            held += len(parts[-1])
        data = b"".join(parts)
        self._buffer = data[count:]
        self.position += count
        return data[:count]

    def skip(self, count: int) -> None:
        if self.position + count > self._limit:
            raise _Refused(f"inflates to more than {_size(self._limit)}")
        self.position += count
        while len(self._buffer) < count:
            count -= len(self._buffer)
            self._buffer = self._more()
            if not self._buffer:
                raise _Refused("is cut short (its bytes end inside it)")
        self._buffer = self._buffer[count:]

    def _more(self) -> bytes:
        while True:
            if self._inflater is not None and self._inflater.unconsumed_tail:
                source = self._inflater.unconsumed_tail
            else:
                source = self._handle.read(min(self._left, _CHUNK))
                self._left -= len(source)
                if self._inflater is None or not source:
                    return source
            try:
                data = self._inflater.decompress(source, _CHUNK)
            except zlib.error as error:
                raise _Refused(f"is not valid zlib data ({error})") from None
            if data:
                return data


class _Declared:
    """The bytes the arrays walked so far declare, against a limit."""

    def __init__(self, limit: int):
        self.limit, self.total = limit, 0

    def add(self, count: int, element_bytes: int, what: str) -> None:
        self.total += count * element_bytes
        if self.total > self.limit:
            raise _Refused(f"declares {what} ({count} elements), more than {_size(self.limit)} in all")


def _size(count: int) -> str:
    return f"{count >> 20} MiB" if count >= 1 << 20 else f"{count} bytes"


def _padded(count: int) -> int:
    return -(-count // 8) * 8


def _tag(data: _VariableBytes, order: str) -> tuple[int, int, bytes | None]:
    """(data type, byte count, the data of a small element or None)."""
    raw = data.read(8)
    first, count = struct.unpack(order + "II", raw)
    if first >> 16:
        return first & 0xFFFF, first >> 16, raw[4:4 + (first >> 16)]
    return first, count, None


def _part(data: _VariableBytes, end: int, order: str, keep: int = 0) -> tuple[int, bytes]:
    """One part of an array, its padding passed over: (its byte count, its data when that is at
    most `keep` bytes, a header part, else b"")."""
    _, count, small = _tag(data, order)
    if small is not None:
        return count, small
    if data.position + _padded(count) > end:
        raise _Refused(f"has a part of {count} bytes that does not fit in it")
    if count > keep:
        data.skip(_padded(count))
        return count, b""
    value = data.read(count)
    data.skip(_padded(count) - count)
    return count, value


def _int32(data: _VariableBytes, end: int, order: str) -> int:
    _, raw = _part(data, end, order, 4)
    if len(raw) != 4:
        raise _Refused("has a malformed struct field name length")
    return struct.unpack(order + "i", raw)[0]


def _array_bytes(data: _VariableBytes, end: int, order: str) -> int:
    """The byte count of the miMATRIX element that comes next (a cell or a field: an empty array
    when 0), which must fit before `end`."""
    kind, count, small = _tag(data, order)
    if kind != MI_MATRIX or small is not None or data.position + count > end:
        raise _Refused(f"holds an element of type {kind} and {count} bytes where an array should be")
    return count


def _header(data: _VariableBytes, end: int, order: str) -> _Header:
    flags = _part(data, end, order, 8)[1]
    dims_count, dims = _part(data, end, order, MAX_HEADER_BYTES)
    name_count, name = _part(data, end, order, MAX_HEADER_BYTES)
    if len(flags) != 8 or len(dims) != dims_count or len(dims) % 4 or len(dims) < 8 or len(name) != name_count:
        raise _Refused("has malformed array flags or dimensions")
    word, nzmax = struct.unpack(order + "II", flags)
    shape = struct.unpack(f"{order}{len(dims) // 4}i", dims)
    if min(shape) < 0:
        raise _Refused(f"has negative dimensions {shape}")
    return _Header(word & 0xFF, bool(word & 0x800), nzmax, shape, name.decode("latin-1"))


def _check_body(data: _VariableBytes, end: int, order: str, header: _Header, declared: _Declared,
                depth: int) -> None:
    """Walk what follows an array's header up to `end`: every count backed by bytes, every part
    inside its array, the declared bytes added up."""
    if depth > MAX_DEPTH:
        raise _Refused(f"nests arrays more than {MAX_DEPTH} deep")
    count, mclass = math.prod(header.dims), header.mclass
    shape = "x".join(map(str, header.dims))
    if mclass in (CELL, STRUCT, OBJECT):
        fields = 1
        if mclass != CELL:
            if mclass == OBJECT:
                _part(data, end, order)                          # class name
            length = _int32(data, end, order)
            names_bytes, _ = _part(data, end, order)             # field names, `length` bytes each
            fields = names_bytes // length if length > 0 else 0
        kind = "cell" if mclass == CELL else "struct"
        if 8 * count * fields > end - data.position:             # an array takes its 8-byte tag at least
            raise _Refused(f"declares a {shape} {kind} of {count * fields} arrays, which its "
                           f"{end - data.position} bytes cannot hold")
        declared.add(count * max(fields, 1), 8, f"a {shape} {kind}")
        for _ in range(count * fields):
            size = _array_bytes(data, end, order)
            if size:
                inner_end = data.position + size
                _check_body(data, inner_end, order, _header(data, inner_end, order), declared, depth + 1)
    elif mclass == SPARSE:
        declared.add(header.nzmax, 16, f"a {shape} sparse array")
        declared.add(header.dims[-1] + 1, 8, f"the columns of a {shape} sparse array")
    elif mclass in ELEMENT_BYTES:
        declared.add(count, ELEMENT_BYTES[mclass] * (2 if header.complex else 1), f"a {shape} array")
    else:
        raise _Refused(f"holds a MATLAB array of class {mclass} (a function or opaque object)")
    while data.position < end:
        _part(data, end, order)
    if data.position != end:
        raise _Refused("has parts that run past its end")


def _byte_order(header: bytes) -> str:
    """'<' or '>' from a Level 5 header; a v7.3 (HDF5) or any other file is refused."""
    if len(header) < 128 or header[126:128] not in (b"IM", b"MI"):
        raise _Refused("not a readable MATLAB v5 file (no 128-byte Level 5 header ending in IM or MI)")
    order = "<" if header[126:128] == b"IM" else ">"
    version = struct.unpack(order + "H", header[124:126])[0]
    if version == 0x0200:
        raise _Refused("is a MATLAB v7.3 .mat file (HDF5), which scipy.io cannot read: re-save it as "
                       "v7 (in MATLAB: load it, then save(filename, '-v7'))")
    if version != 0x0100:
        raise _Refused(f"has MAT-file version 0x{version:04x}, not 0x0100 (Level 5)")
    return order


def _variables(handle: BinaryIO, order: str, limit: int) -> Iterator[tuple[_Header, _VariableBytes, int]]:
    """Each variable's header, its bytes (read up to the header) and where they end; a variable the
    caller does not walk further is passed over without being inflated."""
    while raw := handle.read(8):
        if len(raw) < 8:
            raise _Refused("ends inside a variable's tag")
        start = handle.tell()
        kind, count = struct.unpack(order + "II", raw)
        if kind not in (MI_MATRIX, MI_COMPRESSED):
            raise _Refused(f"has a data element of type {kind} where a variable should be")
        data = _VariableBytes(handle, count, kind == MI_COMPRESSED, limit)
        end = count
        if kind == MI_COMPRESSED:
            inner, inner_count, small = _tag(data, order)
            if inner != MI_MATRIX or small is not None:
                raise _Refused(f"compresses a data element of type {inner}, not an array")
            end = data.position + inner_count
        yield _header(data, end, order), data, end
        handle.seek(start + count)


def _opened(path: Path) -> BinaryIO:
    check_regular_file(path)
    try:
        return path.open("rb")
    except OSError as error:
        raise DataError(path, f"cannot read file ({error.strerror})") from error


def load_mat(path: str | Path, names: Sequence[str], budget: int, **options) -> dict:
    """The variables `names` of a MATLAB v5 file (those it has), from scipy.io.loadmat with
    `options`, once they are found to inflate to and declare at most `budget` bytes together."""
    path = Path(path)
    with _opened(path) as handle:
        try:
            order = _byte_order(handle.read(128))
            declared, inflated = _Declared(budget), 0
            for header, data, end in _variables(handle, order, budget):
                if header.name in names:
                    try:
                        _check_body(data, end, order, header, declared, depth=0)
                    except _Refused as refused:
                        raise _Refused(f"variable '{header.name}' {refused}") from None
                    inflated += data.position
                    if inflated > budget:
                        raise _Refused(f"variables {list(names)} inflate to more than {_size(budget)}")
            handle.seek(0)
            return scipy.io.loadmat(handle, variable_names=list(names), **options)
        except _Refused as refused:
            raise DataError(path, str(refused)) from None
        except _READ_ERRORS as error:
            raise DataError(path, f"not a readable MATLAB v5 file ({error})") from error


def load_struct_field(path: str | Path, variable: str, field: str, budget: int, pass_over_limit: int,
                      **options) -> np.ndarray:
    """Field `field` of the 1x1 struct `variable` of a MATLAB v5 file, alone: the fields before it
    are inflated and dropped (at most `pass_over_limit` bytes of them), the field itself must
    inflate to and declare at most `budget` bytes, and scipy.io.loadmat (with `options`) reads it
    as a variable of its own."""
    path = Path(path)
    with _opened(path) as handle:
        try:
            order = _byte_order(handle.read(128))
            for header, data, end in _variables(handle, order, pass_over_limit):
                if header.name == variable:
                    try:
                        element = _field_element(data, end, order, header, field, budget)
                    except _Refused as refused:
                        raise _Refused(f"variable '{variable}' {refused}") from None
                    break
            else:
                raise _Refused(f"has no variable '{variable}'")
            return scipy.io.loadmat(io.BytesIO(_as_file(element, field, order)), **options)[field]
        except _Refused as refused:
            raise DataError(path, str(refused)) from None
        except _READ_ERRORS as error:
            raise DataError(path, f"not a readable MATLAB v5 file ({error})") from error


def _field_element(data: _VariableBytes, end: int, order: str, header: _Header, field: str,
                   budget: int) -> bytes:
    """The miMATRIX data of one field of a 1x1 struct, checked against `budget`."""
    if header.mclass != STRUCT or math.prod(header.dims) != 1:
        raise _Refused(f"is not a 1x1 struct (class {header.mclass}, dimensions {header.dims})")
    length = _int32(data, end, order)
    _, names = _part(data, end, order, MAX_HEADER_BYTES)
    fields = [names[i:i + length].split(b"\0")[0].decode("latin-1")
              for i in range(0, len(names), length)] if length > 0 else []
    if field not in fields:
        raise _Refused(f"has no field '{field}' (fields: {', '.join(fields) or 'none'})")
    for _ in range(fields.index(field)):
        data.skip(_array_bytes(data, end, order))
    count = _array_bytes(data, end, order)
    if count > budget:
        raise _Refused(f"field '{field}' is {count} bytes, more than {_size(budget)}")
    element = data.read(count)
    inner = _VariableBytes(io.BytesIO(element), count, compressed=False, limit=count)
    try:
        _check_body(inner, count, order, _header(inner, count, order), _Declared(budget), depth=0)
    except _Refused as refused:
        raise _Refused(f"field '{field}' {refused}") from None
    return element


def _as_file(element: bytes, name: str, order: str) -> bytes:
    """A Level 5 file holding one struct field's array as the variable `name` (a field's own array
    name is empty)."""
    data = _VariableBytes(io.BytesIO(element), len(element), compressed=False, limit=len(element))
    _part(data, len(element), order)                             # array flags
    _part(data, len(element), order)                             # dimensions
    kept = data.position
    _part(data, len(element), order)                             # the empty name
    encoded = name.encode("ascii")
    renamed = (element[:kept] + struct.pack(order + "II", MI_INT8, len(encoded))
               + encoded.ljust(_padded(len(encoded)), b"\0") + element[data.position:])
    header = b"MATLAB 5.0 MAT-file".ljust(124) + struct.pack(order + "H", 0x0100)
    return header + (b"IM" if order == "<" else b"MI") + struct.pack(order + "II", MI_MATRIX, len(renamed)) + renamed
