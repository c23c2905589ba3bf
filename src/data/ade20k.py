"""ADE20K on disk (docs/data.md): the SceneParsing release (ADEChallengeData2016) and the
full release's `*_seg.png` masks. The study takes most terrain classes from ADE20K (Sec. IV-A.1)."""

from __future__ import annotations

import csv
import pickle
import re
import sys
from pathlib import Path

import numpy as np

from src.core.errors import DataError
from src.core.files import check_regular_file
from src.data.class_lists import ade20k_150_names
from src.data.images import read_label_png
from src.data.inventory import AnnotatedImage, read_text, require_directory
from src.data.mat_files import load_struct_field

SCENEPARSING_SPLITS = ("training", "validation")
NUM_SCENEPARSING_CLASSES = 150
OBJECT_INFO_FILES = ("objectInfo150.txt", "objectInfo150.csv")   # the release's; the devkit's CSV
# The full release's index. index_ade20k.pkl (2021) is 817,537,016 bytes (CSAILVision/ADE20K,
# notebooks/ade20k_starter.ipynb, downloading it); it and index_ade20k.mat name 3,688 (2021) or 3,148
# (2016) classes, and a _seg.png addresses at most (255 // 10) * 256 + 255 = 6,655 values.
INDEX_PICKLE_MAX_BYTES = 2 << 30
MAX_OBJECT_NAMES = 65_536
INDEX_NAMES_MAX_BYTES = 64 << 20     # index.objectnames of index_ade20k.mat: well under 1 MB in the releases
INDEX_PASS_OVER_MAX_BYTES = 4 << 30  # the index's other fields, inflated and dropped before objectnames


def object_info_file(root: str | Path) -> Path:
    """The class list of a SceneParsing root: objectInfo150.txt (in ADEChallengeData2016), else the
    devkit's objectInfo150.csv (github.com/CSAILVision/sceneparsing) put beside it."""
    for name in OBJECT_INFO_FILES:
        if (Path(root) / name).exists():
            return Path(root) / name
    raise DataError(root, f"no class list ({' or '.join(OBJECT_INFO_FILES)})")


def read_object_info(path: str | Path) -> dict[int, str]:
    """objectInfo150.txt or .csv -> {index: name}, the names as objectInfo150.txt writes them.

    The .txt is tab-separated (Idx Ratio Train Val Name); some index cells carry a stray space, so
    every cell is stripped. The .csv (Idx,Ratio,Train,Val,Stuff,Name) writes a name's words with ';'
    for both ', ' and ' ' ("chest;of;drawers;chest;bureau;dresser"): a name whose words are those of
    the release's name at that index is given as the release writes it, any other as its words
    joined by ', '."""
    path = Path(path)
    text = read_text(path, "the class list")
    rows = _csv_rows(path, text) if path.suffix == ".csv" else _txt_rows(path, text)
    names = dict(rows)
    if sorted(names) != list(range(1, NUM_SCENEPARSING_CLASSES + 1)):
        raise DataError(path, f"expected class indices 1..{NUM_SCENEPARSING_CLASSES}, found {len(names)} rows")
    return names


def _txt_rows(path: Path, text: str) -> list[tuple[int, str]]:
    rows = []
    for number, line in enumerate(text.splitlines()[1:], start=2):
        if not line.strip():
            continue
        cells = [cell.strip() for cell in line.split("\t")]
        if len(cells) != 5 or not cells[0].isdigit():
            raise DataError(path, f"line {number} is not 'Idx<TAB>Ratio<TAB>Train<TAB>Val<TAB>Name'")
        rows.append((int(cells[0]), cells[4]))
    return rows


def _words(name: str) -> list[str]:
    return [word for word in re.split(r"[;,\s]+", name) if word]


def _csv_rows(path: Path, text: str) -> list[tuple[int, str]]:
    table = list(csv.DictReader(text.splitlines()))
    if not table or not {"Idx", "Name"} <= set(table[0]):
        raise DataError(path, "not the devkit's class list (a CSV with columns Idx and Name)")
    release = dict(enumerate(ade20k_150_names(), start=1))
    rows = []
    for number, row in enumerate(table, start=2):
        index = (row["Idx"] or "").strip()
        if not index.isdigit():
            raise DataError(path, f"line {number}: Idx '{index}' is not a class index")
        words = _words(row["Name"] or "")
        canonical = release.get(int(index), "")
        rows.append((int(index), canonical if _words(canonical) == words else ", ".join(words)))
    return rows


def list_sceneparsing(root: str | Path) -> tuple[list[AnnotatedImage], list[DataError]]:
    """Every `images/<split>/*.jpg` with its `annotations/<split>/<stem>.png`; photos without an
    annotation (and annotations without a photo) come back as problems, to be counted."""
    root = require_directory(root, "ADE20K SceneParsing")
    samples, problems = [], []
    for split in SCENEPARSING_SPLITS:
        image_dir, annotation_dir = root / "images" / split, root / "annotations" / split
        images = {path.stem: path for path in sorted(image_dir.glob("*.jpg"))}
        annotations = {path.stem: path for path in sorted(annotation_dir.glob("*.png"))}
        for stem, image_path in images.items():
            if stem in annotations:
                samples.append(AnnotatedImage("ade20k", stem, image_path, annotations[stem]))
            else:
                problems.append(DataError(image_path, "no annotation PNG for this image"))
        problems += [DataError(path, "annotation without an image") for stem, path in annotations.items()
                     if stem not in images]
    if not samples:
        raise DataError(root, "no image/annotation pairs under images/{training,validation}")
    return samples, problems


def _check_size(path: str | Path, mask: np.ndarray, image_shape: tuple[int, int], what: str) -> None:
    """Both ADE20K releases store masks at their photo's exact size."""
    if mask.shape != tuple(image_shape):
        raise DataError(path, f"{what} is {mask.shape[1]}x{mask.shape[0]}, its image "
                              f"{image_shape[1]}x{image_shape[0]} (the format has them equal)")


def read_sceneparsing_annotation(path: str | Path, image_shape: tuple[int, int]) -> np.ndarray:
    """A SceneParsing annotation (uint8, 0 = other, 1..150 classes) of the photo's exact size."""
    annotation = read_label_png(path, channels=1)
    _check_size(path, annotation, image_shape, "annotation")
    largest = int(annotation.max())
    if largest > NUM_SCENEPARSING_CLASSES:
        raise DataError(path, f"class index {largest} out of range 0..{NUM_SCENEPARSING_CLASSES}")
    return annotation


# --- full release --------------------------------------------------------------------------------

def decode_full_segmentation(seg_rgb: np.ndarray) -> np.ndarray:
    """Class mask of a full-release `*_seg.png` (RGB): R/10 * 256 + G; 0 = nothing."""
    red = seg_rgb[..., 0].astype(np.int32)
    green = seg_rgb[..., 1].astype(np.int32)
    return (red // 10) * 256 + green


class _ArraysOnlyUnpickler(pickle.Unpickler):
    """Reads index_ade20k.pkl without running code: only NumPy arrays and plain containers load."""

    _ALLOWED = {("numpy", "ndarray"), ("numpy", "dtype"), ("collections", "OrderedDict"),
                ("_codecs", "encode")}   # protocol 2 stores array bytes through _codecs.encode
    _ALLOWED |= {(f"numpy.{core}.{module}", name) for core in ("core", "_core")
                 for module, name in (("multiarray", "_reconstruct"), ("multiarray", "scalar"),
                                      ("numeric", "_frombuffer"))}

    def find_class(self, module: str, name: str):  # noqa: D401 - pickle hook
        if (module, name) not in self._ALLOWED:
            raise pickle.UnpicklingError(f"refusing to load {module}.{name}")
        found = super().find_class(module, name)
        return _empty_arrays_only(found) if name == "_reconstruct" else found


def _empty_arrays_only(reconstruct):
    """numpy's _reconstruct as array pickles call it, (ndarray, (0,), b'b'), the state after it
    filling the array from bytes in the file: a shape given here would allocate what no byte backs."""
    def empty_array(subtype, shape, dtype):
        if tuple(shape) != (0,):
            raise pickle.UnpicklingError(f"refusing an array of shape {shape} declared without its data")
        return reconstruct(subtype, shape, dtype)
    return empty_array


def _checked_names(path: Path, names: object) -> list[str]:
    """`objectnames` as a list of str, once it is found to be a flat sequence of str (a list, a tuple
    or a 1-D array) of at most MAX_OBJECT_NAMES: nothing is converted before that (str() of a
    nested list that shares its items can run to gigabytes)."""
    if not isinstance(names, (list, tuple, np.ndarray)):
        raise DataError(path, f"objectnames is a {type(names).__name__}, not a list of names")
    if isinstance(names, np.ndarray) and (names.ndim != 1 or names.dtype.kind not in "UO"):
        raise DataError(path, f"objectnames is a {names.ndim}-D {names.dtype} array, not a list of names")
    if len(names) > MAX_OBJECT_NAMES:
        raise DataError(path, f"objectnames holds {len(names)} entries, more than the {MAX_OBJECT_NAMES} "
                              "an ADE20K index can (the releases name 3,148 and 3,688 classes)")
    for position, name in enumerate(names):
        if not isinstance(name, str):
            raise DataError(path, f"objectnames[{position}] is a {type(name).__name__}, not a name (str)")
    return [str(name) for name in names]


def _pickle_object_names(path: Path) -> list[str]:
    """`objectnames` of index_ade20k.pkl; pickle.UnpicklingError when the unpickler refuses it."""
    size = check_regular_file(path)
    if size > INDEX_PICKLE_MAX_BYTES:
        raise DataError(path, f"{size} bytes, more than the {INDEX_PICKLE_MAX_BYTES} an ADE20K index "
                              "takes (the 2021 release's is 817,537,016)")
    try:
        with path.open("rb") as handle:
            index = _ArraysOnlyUnpickler(handle).load()  # noqa: S301 - restricted to arrays
    except (EOFError, OSError, ValueError, TypeError, AttributeError, KeyError, IndexError) as error:
        raise DataError(path, f"not a readable ADE20K index ({error})") from error
    if not isinstance(index, dict) or "objectnames" not in index:
        raise DataError(path, "not an ADE20K index (no 'objectnames' in it)")
    return _checked_names(path, index["objectnames"])


def _mat_object_names(path: Path) -> list[str]:
    """`objectnames` of the `index` struct of index_ade20k.mat, read alone (src/data/mat_files.py)."""
    names = load_struct_field(path, "index", "objectnames", INDEX_NAMES_MAX_BYTES, INDEX_PASS_OVER_MAX_BYTES,
                              squeeze_me=True)
    return _checked_names(path, np.atleast_1d(names))


def read_full_object_names(root: str | Path) -> list[str]:
    """`objectnames` of the full release index: `index_ade20k.pkl` (2021) or `index_ade20k.mat`
    (2016), found under `root`. Mask value j names `objectnames[j - 1]`.

    A pickle the restricted unpickler refuses (it names a class beyond arrays and plain containers)
    gives way to an index_ade20k.mat under `root`, with one line on stderr; without one, it is an
    error that says what was refused."""
    root = Path(root)
    pickles, mats = sorted(root.rglob("index_ade20k.pkl")), sorted(root.rglob("index_ade20k.mat"))
    if pickles:
        try:
            return _pickle_object_names(pickles[0])
        except pickle.UnpicklingError as refused:
            if not mats:
                raise DataError(pickles[0], f"the restricted unpickler refused it ({refused}; it loads NumPy "
                                            "arrays and plain containers only); an index_ade20k.mat beside "
                                            "it would be read instead") from refused
            print(f"ADE20K index: {pickles[0]} refused ({refused}), reading {mats[0]} instead", file=sys.stderr)
    if mats:
        return _mat_object_names(mats[0])
    raise DataError(root, "no index_ade20k.pkl or index_ade20k.mat under the full-release root")


def list_full_release(root: str | Path) -> tuple[list[AnnotatedImage], list[DataError]]:
    """Every `<name>.jpg` beside its `<name>_seg.png`, anywhere under `root`."""
    root = require_directory(root, "ADE20K full release")
    samples, problems = [], []
    for image_path in sorted(root.rglob("*.jpg")):
        seg_path = image_path.with_name(f"{image_path.stem}_seg.png")
        if seg_path.exists():
            samples.append(AnnotatedImage("ade20k", image_path.stem, image_path, seg_path))
        else:
            problems.append(DataError(image_path, "no _seg.png for this image"))
    problems += [DataError(path, "_seg.png without an image") for path in sorted(root.rglob("*_seg.png"))
                 if not path.with_name(path.name.removesuffix("_seg.png") + ".jpg").exists()]
    if not samples:
        raise DataError(root, "no <name>.jpg / <name>_seg.png pairs")
    return samples, problems


def read_full_annotation(path: str | Path, image_shape: tuple[int, int], num_names: int) -> np.ndarray:
    """A full-release class mask (int32, 0 = nothing, j = objectnames[j-1]) of the photo's size."""
    mask = decode_full_segmentation(read_label_png(path, channels=3))
    _check_size(path, mask, image_shape, "mask")
    largest = int(mask.max())
    if largest > num_names:
        raise DataError(path, f"class value {largest} beyond the {num_names} names of the index")
    return mask

