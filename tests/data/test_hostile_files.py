"""Dataset files that are broken or built to hurt: text that is not UTF-8, pickle and zlib bombs, a
MATLAB v7.3 file, FIFOs and devices. Each is a one-line DataError naming the file, or a counted skip
where the loaders skip. The bombs are read in a child process under an address-space limit, and a
FIFO under an alarm, so that a regression fails its test instead of eating memory or hanging."""

from __future__ import annotations

import io
import os
import pickle
import resource
import signal
import struct
import subprocess
import sys
import zlib
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
import scipy.io
import yaml

from src.core.errors import DataError
from src.data import ade20k, check, geomat, opensurfaces
from tests.data.test_formats import devkit_csv

REPOSITORY = Path(__file__).resolve().parents[2]
CHILD_ADDRESS_SPACE = 2 << 30   # importing src.data.ade20k or .geomat maps ~0.5 GiB (VmPeak)
CHILD_TIMEOUT_S = 60            # a regressed pickle bomb takes ~18 s to hit the limit
SMALL_MIB = 64                  # a refused bomb raises the peak RSS by far less than this

# The child measures the read alone: its peak RSS (VmHWM) is reset after the imports (Linux clear_refs 5).
CHILD = """
import importlib, sys
from pathlib import Path
from src.core.errors import one_line_errors
module, function = sys.argv[1].rsplit(".", 1)
reader = getattr(importlib.import_module(module), function)
def status(key):
    line = next(line for line in Path("/proc/self/status").read_text().splitlines() if line.startswith(key))
    return int(line.split()[1]) // 1024
Path("/proc/self/clear_refs").write_text("5")
before = status("VmRSS:")
try:
    with one_line_errors("check"):
        print(reader(sys.argv[2]))
finally:
    print(status("VmHWM:") - before)
"""


def read_bounded(reader: str, path: Path) -> tuple[subprocess.CompletedProcess, int]:
    """`reader(path)` (a dotted name) in a child process under CHILD_ADDRESS_SPACE, its errors as the
    CLI prints them: the process and how far the read raised the peak RSS, in MiB (the timeout catches a
    bomb that is being expanded; no wall-clock limit is asserted)."""
    def limit_memory() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (CHILD_ADDRESS_SPACE, CHILD_ADDRESS_SPACE))

    environment = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    done = subprocess.run([sys.executable, "-c", CHILD, reader, str(path)], cwd=REPOSITORY, env=environment,
                          capture_output=True, text=True, timeout=CHILD_TIMEOUT_S, preexec_fn=limit_memory)
    return done, int(done.stdout.split()[-1])


def assert_one_line(done: subprocess.CompletedProcess, path: Path, *parts: str) -> None:
    assert done.returncode == 1, done.stderr[-2000:]
    line = done.stderr.strip()
    assert "\n" not in line and line.startswith(f"error: check: {path}: "), done.stderr[-2000:]
    assert all(part in line for part in parts), line


@pytest.fixture
def smoke_params_file(tmp_path, smoke_params) -> Path:
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(smoke_params))
    return path


# --- 1. class lists that are not UTF-8 ------------------------------------------------------------

@pytest.mark.parametrize("name", ["objectInfo150.txt", "objectInfo150.csv", opensurfaces.SUBSTANCE_CSV])
def test_a_class_list_that_is_not_utf8_names_the_byte_and_where_it_is(raw_root, tmp_path, name):
    release = raw_root / "ade20k" / "ADEChallengeData2016" / "objectInfo150.txt"
    if name == "objectInfo150.csv":
        text = devkit_csv(ade20k.read_object_info(release))
    else:
        text = (release if name == "objectInfo150.txt" else raw_root / "opensurfaces" / name).read_text()
    lines = text.splitlines(keepends=True)
    lines[2] = lines[2].rstrip("\n") + "\u00e9\n"                   # Latin-1 0xe9 at the end of line 3
    data = "".join(lines).encode("latin-1")
    path = tmp_path / name
    path.write_bytes(data)
    with pytest.raises(DataError) as caught:
        opensurfaces.read_substances(tmp_path) if name == opensurfaces.SUBSTANCE_CSV else ade20k.read_object_info(path)
    what = "the substance list" if name == opensurfaces.SUBSTANCE_CSV else "the class list"
    offset = data.index(b"\xe9")
    assert str(caught.value) == f"{path}: {what} is not UTF-8 text (byte 0xe9 at offset {offset}, line 3)"


@pytest.mark.parametrize("dataset, relative", [("ade20k", "ade20k/ADEChallengeData2016/objectInfo150.txt"),
                                               ("opensurfaces", f"opensurfaces/{opensurfaces.SUBSTANCE_CSV}")])
def test_the_check_prints_a_binary_class_list_as_one_line(raw_copy, smoke_params_file, capsys, dataset, relative):
    path = raw_copy / relative
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)))       # a PNG saved under the list's name
    root = raw_copy / relative.rsplit("/", 1)[0]
    with pytest.raises(SystemExit) as exit_:
        check.main([dataset, str(root), "--params", str(smoke_params_file)])
    assert exit_.value.code == 1
    error = capsys.readouterr().err.strip()
    assert "\n" not in error and error.startswith(f"error: check: {path}: ")
    assert error.endswith("is not UTF-8 text (byte 0x89 at offset 0, line 1)")


def test_a_class_list_larger_than_any_is_refused_unread(tmp_path):
    from src.data.inventory import TEXT_MAX_BYTES

    path = tmp_path / "objectInfo150.txt"
    with path.open("wb") as handle:                             # sparse: takes no disk
        handle.truncate(TEXT_MAX_BYTES + 1)
    with pytest.raises(DataError, match=rf"the class list is {TEXT_MAX_BYTES + 1} bytes, over the "):
        ade20k.read_object_info(path)


# --- 2. index_ade20k.pkl: read under a budget, its names checked before any conversion ------------

def _index_root(tmp_path: Path, index: object) -> Path:
    root = tmp_path / "ADE20K_2021_17_01"
    root.mkdir()
    (root / "index_ade20k.pkl").write_bytes(pickle.dumps(index, protocol=4))
    return root


def test_a_pickle_of_shared_nested_lists_fails_fast_in_bounded_memory(tmp_path):
    """30 levels of [x, x]: a few hundred bytes on disk (pickle's memo shares the lists), 2**30
    copies of 'wall' for str() of the first name; the loader used to run out of memory on it."""
    names: list = ["wall"]
    for _ in range(30):
        names = [names, names]
    root = _index_root(tmp_path, {"objectnames": names, "filename": ["ADE_train_00000001.jpg"]})
    pkl = root / "index_ade20k.pkl"
    assert pkl.stat().st_size < 1024
    done, growth_mib = read_bounded("src.data.ade20k.read_full_object_names", root)
    assert_one_line(done, pkl, "objectnames[0] is a list, not a name (str)")
    assert growth_mib < SMALL_MIB


@pytest.mark.parametrize("names, problem", [
    ({"wall": 1}, "objectnames is a dict, not a list of names"),
    ("wall", "objectnames is a str, not a list of names"),
    (np.array([["wall", "floor"]]), "objectnames is a 2-D <U5 array, not a list of names"),
    (np.arange(3), "objectnames is a 1-D int64 array, not a list of names"),
    (["wall", 7], "objectnames[1] is a int, not a name (str)"),
    (np.array(["wall", ("a", "b")], dtype=object), "objectnames[1] is a tuple, not a name (str)"),
    (["x"] * 100_000, "objectnames holds 100000 entries, more than the 65536 an ADE20K index can"),
], ids=["dict", "str", "2-D", "numbers", "a-number", "a-tuple", "too-many"])
def test_objectnames_must_be_a_flat_sequence_of_names(tmp_path, names, problem):
    root = _index_root(tmp_path, {"objectnames": names})
    with pytest.raises(DataError) as caught:
        ade20k.read_full_object_names(root)
    assert str(caught.value).startswith(f"{root / 'index_ade20k.pkl'}: {problem}")


def test_the_names_of_a_1d_array_index_are_read(tmp_path):
    root = _index_root(tmp_path, {"objectnames": np.array(["wall", "floor, flooring"])})
    assert ade20k.read_full_object_names(root) == ["wall", "floor, flooring"]


def test_a_pickle_larger_than_the_cap_is_refused_unread(tmp_path):
    root = tmp_path / "ADE20K_2021_17_01"
    root.mkdir()
    with (root / "index_ade20k.pkl").open("wb") as handle:     # sparse: takes no disk
        handle.truncate(ade20k.INDEX_PICKLE_MAX_BYTES + 1)
    with pytest.raises(DataError, match=rf"{ade20k.INDEX_PICKLE_MAX_BYTES + 1} bytes, more than the "
                                        rf"{ade20k.INDEX_PICKLE_MAX_BYTES} an ADE20K index takes"):
        ade20k.read_full_object_names(root)


class _HugeArray:
    """Pickles as numpy's _reconstruct of a 2**50-byte array: a few bytes that would allocate a PiB."""

    def __reduce__(self):
        return (np._core.multiarray._reconstruct, (np.ndarray, (1 << 50,), b"b"))


def test_an_array_declared_without_its_data_is_refused(tmp_path):
    root = _index_root(tmp_path, {"objectnames": ["wall"], "objectPresence": _HugeArray()})
    with pytest.raises(DataError, match=r"refusing an array of shape \(1125899906842624,\) declared without its data"):
        ade20k.read_full_object_names(root)


# --- 3. .mat files under a budget -----------------------------------------------------------------

MX_STRUCT, MX_CELL, MX_CHAR, MX_DOUBLE, MX_UINT8 = 2, 1, 4, 6, 9
MI_INT8, MI_UINT8, MI_INT32, MI_UINT32, MI_DOUBLE, MI_UTF8 = 1, 2, 5, 6, 9, 16


def _part(kind: int, data: bytes) -> bytes:
    """A data element (MAT-File Format, Level 5): its tag and its data padded to 8 bytes."""
    return struct.pack("<II", kind, len(data)) + data + bytes(-len(data) % 8)


def _array(mclass: int, shape: tuple[int, ...], body: bytes = b"", name: str = "", data_bytes: int = 0) -> bytes:
    """A miMATRIX element: array flags, dimensions, name, then `body`; `data_bytes` more bytes of
    data that the caller writes after it (its byte count includes them)."""
    content = (_part(MI_UINT32, struct.pack("<II", mclass, 0)) + _part(MI_INT32, struct.pack(f"<{len(shape)}i", *shape))
               + _part(MI_INT8, name.encode()) + body)
    return struct.pack("<II", 14, len(content) + data_bytes) + content


def _mat_file(*variables: bytes) -> bytes:
    header = b"MATLAB 5.0 MAT-file, written by tests/data/test_hostile_files.py".ljust(124)
    return header + struct.pack("<H", 0x0100) + b"IM" + b"".join(variables)


def _compressed(element: bytes) -> bytes:
    data = zlib.compress(element)
    return struct.pack("<II", 15, len(data)) + data


def _deflated(prefix: bytes, zeros: int, suffix: bytes = b"") -> bytes:
    """A zlib stream of `prefix`, `zeros` zero bytes (a multiple of 1 MiB) and `suffix`, deflated at
    ~1000:1 without ever holding the zeros: one 1 MiB block is deflated after a full flush, which
    resets the compressor, so every block deflates to the same bytes; the Adler-32 of the whole is
    put at the end (RFC 1950: a zero byte adds the low sum to the high one and leaves the low one)."""
    compressor = zlib.compressobj(9)
    head = compressor.compress(prefix) + compressor.flush(zlib.Z_FULL_FLUSH)
    block = compressor.compress(bytes(1 << 20)) + compressor.flush(zlib.Z_FULL_FLUSH)
    tail = compressor.compress(suffix) + compressor.flush()
    adler = zlib.adler32(prefix)
    adler = ((adler >> 16) + zeros * (adler & 0xFFFF)) % 65521 << 16 | adler & 0xFFFF
    return head + block * (zeros >> 20) + tail[:-4] + struct.pack(">I", zlib.adler32(suffix, adler))


def _zlib_bomb(mclass: int, kind: int, shape: tuple[int, ...], name: str, zeros: int) -> bytes:
    """A compressed variable whose data is `zeros` zero bytes."""
    stream = _deflated(_array(mclass, shape, struct.pack("<II", kind, zeros), name, data_bytes=zeros), zeros)
    return struct.pack("<II", 15, len(stream)) + stream


def _patch_fields_but(name: str) -> bytes:
    """A GeoMat patch's variables (Level 5, as savemat writes them) but `name`."""
    fields = {"Class": np.array([[3.0]]), "Depth": -np.ones((100, 100)), "Image": np.zeros((100, 100, 3), np.uint8),
              "Intrinsics": np.eye(3), "Extrinsics": np.zeros((3, 4))}
    buffer = io.BytesIO()
    scipy.io.savemat(buffer, {key: value for key, value in fields.items() if key != name})
    return buffer.getvalue()


@pytest.mark.parametrize("name, mclass, kind, shape, zeros, problem", [
    ("Depth", MX_DOUBLE, MI_DOUBLE, (16384, 16384), 1 << 31,
     "variable 'Depth' declares a 16384x16384 array (268435456 elements), more than 64 MiB in all"),
    ("Image", MX_UINT8, MI_UINT8, (100, 100, 3), 256 << 20, "variable 'Image' inflates to more than 64 MiB"),
], ids=["declares-2GiB", "inflates-256MiB-under-a-small-shape"])
def test_a_zlib_bomb_patch_is_refused_fast_in_bounded_memory(tmp_path, name, mclass, kind, shape, zeros, problem):
    path = tmp_path / "Asphalt_001_400x400_001.mat"
    path.write_bytes(_patch_fields_but(name) + _zlib_bomb(mclass, kind, shape, name, zeros))
    assert path.stat().st_size < 4 << 20
    done, growth_mib = read_bounded("src.data.geomat.read_patch", path)
    assert_one_line(done, path, problem)
    assert growth_mib < SMALL_MIB


def _index_mat(root: Path, *fields: tuple[str, bytes]) -> Path:
    """index_ade20k.mat whose `index` is a 1x1 struct of these (name, miMATRIX) fields, compressed."""
    root.mkdir(parents=True, exist_ok=True)
    names = b"".join(name.encode().ljust(32, b"\0") for name, _ in fields)
    body = _part(MI_INT32, struct.pack("<i", 32)) + _part(MI_INT8, names) + b"".join(array for _, array in fields)
    path = root / "index_ade20k.mat"
    path.write_bytes(_mat_file(_compressed(_array(MX_STRUCT, (1, 1), body, "index"))))
    return path


def _names_cell(shape: tuple[int, int], names: list[str]) -> bytes:
    return _array(MX_CELL, shape, b"".join(_array(MX_CHAR, (1, len(n)), _part(MI_UTF8, n.encode())) for n in names))


def test_an_index_mat_declaring_more_cells_than_it_holds_is_refused_fast(tmp_path):
    """A cell's elements are allocated (16 GiB here) before they are read; its bytes hold one."""
    path = _index_mat(tmp_path / "ADE20K_2016_07_26", ("objectnames", _names_cell((1, 2**31 - 1), ["wall"])))
    done, growth_mib = read_bounded("src.data.ade20k.read_full_object_names", path.parent)
    assert_one_line(done, path, "variable 'index' field 'objectnames' declares a 1x2147483647 cell of "
                                "2147483647 arrays, which its")
    assert growth_mib < SMALL_MIB


def test_only_the_names_of_an_index_mat_are_loaded(tmp_path):
    """The fields before objectnames are inflated and dropped, never held: 256 MiB of them here."""
    root = tmp_path / "ADE20K_2016_07_26"
    root.mkdir()
    zeros, names = 256 << 20, ["wall", "floor, flooring", "path"]
    presence = _array(MX_DOUBLE, (4096, 8192), struct.pack("<II", MI_DOUBLE, zeros), data_bytes=zeros)
    objectnames = _names_cell((1, 3), names)
    fields = _part(MI_INT32, struct.pack("<i", 32)) + _part(MI_INT8, b"objectPresence".ljust(32, b"\0")
                                                             + b"objectnames".ljust(32, b"\0"))
    index = _array(MX_STRUCT, (1, 1), fields + presence, "index", data_bytes=zeros + len(objectnames))
    stream = _deflated(index, zeros, objectnames)
    (root / "index_ade20k.mat").write_bytes(_mat_file(struct.pack("<II", 15, len(stream)) + stream))
    done, growth_mib = read_bounded("src.data.ade20k.read_full_object_names", root)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.splitlines()[0] == str(names) and growth_mib < SMALL_MIB


@pytest.mark.parametrize("limit, problem", [
    ("INDEX_PASS_OVER_MAX_BYTES", "variable 'index' inflates to more than 1 MiB"),
    ("INDEX_NAMES_MAX_BYTES", "variable 'index' field 'objectnames' is 232 bytes, more than 16 bytes"),
], ids=["fields-passed-over", "objectnames"])
def test_the_index_mat_limits_hold(tmp_path, monkeypatch, limit, problem):
    """The fields passed over, and objectnames itself, each within its own limit (here made small)."""
    monkeypatch.setattr(ade20k, limit, 1 << 20 if limit == "INDEX_PASS_OVER_MAX_BYTES" else 16)
    presence = _array(MX_DOUBLE, (512, 512), _part(MI_DOUBLE, bytes(2 << 20)))
    path = _index_mat(tmp_path / "ADE20K_2016_07_26", ("objectPresence", presence),
                      ("objectnames", _names_cell((1, 3), ["wall", "floor", "path"])))
    with pytest.raises(DataError) as caught:
        ade20k.read_full_object_names(path.parent)
    assert str(caught.value).startswith(f"{path}: {problem}")


def test_arrays_nested_deeper_than_the_formats_go_are_refused(tmp_path):
    nested = _array(MX_DOUBLE, (1, 1), _part(MI_DOUBLE, struct.pack("<d", 1.0)))
    for _ in range(40):
        nested = _array(MX_CELL, (1, 1), nested)
    path = tmp_path / "Asphalt_001_400x400_001.mat"
    path.write_bytes(_patch_fields_but("Depth") + _array(MX_CELL, (1, 1), nested, "Depth"))
    with pytest.raises(DataError, match=r"variable 'Depth' nests arrays more than 32 deep"):
        geomat.read_patch(path)


def _v73(path: Path) -> Path:
    """The start of a MATLAB v7.3 file: the Level 5 header with version 0x0200, then HDF5 at 512."""
    text = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  4 10:00:00 2021 HDF5 schema 1.00 ."
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(text.ljust(116) + bytes(8) + struct.pack("<H", 0x0200) + b"IM" + bytes(384)
                     + b"\x89HDF\r\n\x1a\n" + bytes(64))
    return path


@pytest.mark.parametrize("reader, relative", [(geomat.read_patch, "Asphalt_001_400x400_001.mat"),
                                              (ade20k.read_full_object_names, "ADE20K_2016_07_26/index_ade20k.mat")],
                         ids=["geomat", "ade20k-index"])
def test_a_v73_mat_says_what_it_is_and_how_to_resave_it(tmp_path, reader, relative):
    path = _v73(tmp_path / relative)
    with pytest.raises(DataError) as caught:
        reader(path if reader is geomat.read_patch else path.parent)
    assert str(caught.value) == (f"{path}: is a MATLAB v7.3 .mat file (HDF5), which scipy.io cannot read: "
                                 "re-save it as v7 (in MATLAB: load it, then save(filename, '-v7'))")


def test_load_mat_loads_only_the_variables_asked_for(tmp_path):
    from src.data import mat_files

    path = tmp_path / "patch.mat"
    scipy.io.savemat(path, {"Depth": np.ones((4, 4)), "Photo": np.ones((200, 300))}, do_compression=True)
    assert set(mat_files.load_mat(path, ["Depth"], 1024)) == {"__header__", "__version__", "__globals__", "Depth"}


# --- 4. FIFOs and devices: refused before they are opened -----------------------------------------

@contextmanager
def fails_if_blocked(seconds: float = 2.0):
    """SIGALRM after `seconds` raises in the main thread, so an open() blocked on a FIFO fails the test."""
    def blocked(signum, frame):
        raise TimeoutError(f"blocked for {seconds} s")

    previous = signal.signal(signal.SIGALRM, blocked)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _special(path: Path, kind: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    if kind == "fifo":
        os.mkfifo(path)
    else:
        path.symlink_to(os.devnull)
    return path


READERS = {
    "objectInfo150.txt": ("objectInfo150.txt", ade20k.read_object_info),
    "label-substance-colors.csv": (opensurfaces.SUBSTANCE_CSV, lambda path: opensurfaces.read_substances(path.parent)),
    "index_ade20k.pkl": ("index_ade20k.pkl", lambda path: ade20k.read_full_object_names(path.parent)),
    "index_ade20k.mat": ("index_ade20k.mat", lambda path: ade20k.read_full_object_names(path.parent)),
    "geomat-patch": ("Asphalt_001_400x400_001.mat", geomat.read_patch),
}                   # photos and label PNGs: src/data/images.py (tests/data/test_images.py)


@pytest.mark.parametrize("kind, described", [("fifo", "a named pipe"), ("device", "a character device")])
@pytest.mark.parametrize("case", sorted(READERS))
def test_a_fifo_or_device_is_refused_before_it_is_opened(tmp_path, case, kind, described):
    name, read = READERS[case]
    path = _special(tmp_path / "root" / name, kind)
    with fails_if_blocked(), pytest.raises(DataError) as caught:
        read(path)
    assert str(caught.value) == f"{path}: not a regular file ({described})"


def test_the_check_counts_a_fifo_photo_and_a_fifo_patch_instead_of_hanging(raw_copy, smoke_params_file, capsys):
    photo = sorted((raw_copy / "opensurfaces" / "photos").glob("*.jpg"))[0]
    photo.unlink()
    _special(photo, "fifo")
    patch = sorted((raw_copy / "geomat").rglob("*_400x400_*.mat"))[0]
    patch.unlink()
    _special(patch, "fifo")
    with fails_if_blocked(30):
        check.main(["opensurfaces", str(raw_copy / "opensurfaces"), "--params", str(smoke_params_file)])
        check.main(["geomat", str(raw_copy / "geomat"), "--params", str(smoke_params_file)])
    printed = capsys.readouterr().out
    assert f"e.g. {photo}: not a regular file (a named pipe)" in printed       # src/data/images.py's check
    assert f"e.g. {patch}: not a regular file (a named pipe)" in printed
