"""GeoMat patches on disk (DeGol, Golparvar-Fard, Hoiem, CVPR 2016), the study's roughness source
(Sec. IV-A.2). One MATLAB v5 `.mat` per patch with `Class` (1..19), `Depth` (HxW float),
`Image` (HxWx3 uint8), `Intrinsics` (3x3) and `Extrinsics` (3x4); the crop scale
(100/200/400/800 px) is in the file name, e.g. `..._400x400_...`. `Intrinsics` may be the
camera of the photo a patch was cut from: src/data/patch_camera.py decides.

Depth is stored negative (a camera looking down -z): public GeoMat loaders negate it before
back-projecting, so `depth_sign` (config) defaults to -1. See docs/data.md, "GeoMat depth"."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from src.core.errors import DataError
from src.data.inventory import require_directory
from src.data.mat_files import load_mat

CLASSES = (
    "Asphalt", "Brick", "Cement - Granular", "Cement - Smooth", "Concrete - Cast-in-Place",
    "Concrete - Precast", "Foliage", "Grass", "Gravel", "Marble", "Metal - Grills", "Paving",
    "Soil - Compact", "Soil - Dirt and Vegetation", "Soil - Loose", "Soil - Mulch",
    "Stone - Granular", "Stone - Limestone", "Wood",
)
_SCALE = re.compile(r"(?<!\d)(\d+)x\1(?!\d)")
REQUIRED_FIELDS = ("Class", "Depth", "Image", "Intrinsics", "Extrinsics")
PATCH_MAX_BYTES = 64 << 20   # what a patch's fields may inflate to or declare; a 100x100 patch holds ~110 KB


@dataclass(frozen=True)
class Patch:
    """One GeoMat patch, depth made positive along the optical axis."""

    path: Path
    class_index: int        # 1..19, GeoMat order
    depth: np.ndarray       # HxW float64, positive where valid
    image: np.ndarray       # HxWx3 uint8 RGB
    intrinsics: np.ndarray  # 3x3, as stored: the patch's or its photo's camera (src/data/patch_camera.py)
    extrinsics: np.ndarray  # 3x4
    crop: np.ndarray | None = None   # the crop's position in its photo, when the file has that field


def patch_scale(path: str | Path) -> int | None:
    """The crop scale of a patch (`..._400x400_...` -> 400): named in its file name, else in the
    nearest folder that names one; None when none does."""
    for part in reversed(Path(path).parts):
        match = _SCALE.search(part)
        if match:
            return int(match.group(1))
    return None


def split_folder_index(parts: tuple[str, ...], split_folders: dict[str, str]) -> int | None:
    """Which of a patch's folders (`parts`, relative to the root) names its split: any one of them,
    case-insensitively, so both `train/<class>/` and the per-class archives' `<class>/train/` work."""
    folders = {folder.lower() for folder in split_folders.values()}
    return next((index for index, part in enumerate(parts) if part.lower() in folders), None)


def list_patches(root: str | Path, scales: list[int], split_folders: dict[str, str]
                 ) -> tuple[dict[str, list[Path]], dict[str, int]]:
    """Patch files per split (by the folder that holds them) at the kept scales.

    Returns the files and a count of the files left out on purpose (other scales), by reason."""
    root = require_directory(root, "GeoMat")
    folder_to_split = {folder.lower(): split for split, folder in split_folders.items()}
    files: dict[str, list[Path]] = {split: [] for split in split_folders}
    left_out: dict[str, int] = {}
    for path in sorted(root.rglob("*.mat")):
        parts = path.relative_to(root).parts[:-1]
        index = split_folder_index(parts, split_folders)
        split = None if index is None else folder_to_split[parts[index].lower()]
        scale = patch_scale(path.relative_to(root))
        if split is None:
            reason = f"not under a split folder {sorted(folder_to_split)}"
        elif scale is None:
            reason = "no <N>x<N> scale in the file name"
        elif scale not in scales:
            reason = f"scale {scale} not kept"
        else:
            files[split].append(path)
            continue
        left_out[reason] = left_out.get(reason, 0) + 1
    if not any(files.values()):
        raise DataError(root, f"no .mat patches at scales {scales} under {sorted(folder_to_split)}")
    return files, left_out


def read_patch(path: str | Path, depth_sign: float = -1.0, crop_field: str | None = None) -> Patch:
    """Read and check one patch file (and its `crop_field`, if it has one), only those fields and
    under PATCH_MAX_BYTES (src/data/mat_files.py); any problem raises a DataError naming the file."""
    path = Path(path)
    fields = load_mat(path, [*REQUIRED_FIELDS, *([crop_field] if crop_field else [])], PATCH_MAX_BYTES)
    missing = [name for name in REQUIRED_FIELDS if name not in fields]
    if missing:
        raise DataError(path, f"missing field(s) {', '.join(missing)}")
    try:
        depth = np.asarray(fields["Depth"], dtype=np.float64)
        image = np.asarray(fields["Image"])
        intrinsics = np.asarray(fields["Intrinsics"], dtype=np.float64)
        extrinsics = np.asarray(fields["Extrinsics"], dtype=np.float64)
        class_index = int(np.asarray(fields["Class"]).ravel()[0])
    except (ValueError, TypeError, IndexError) as error:
        raise DataError(path, f"a field is not numeric or is empty ({error})") from error
    if depth.ndim != 2:
        raise DataError(path, f"Depth must be 2-D, found shape {depth.shape}")
    if image.shape != (*depth.shape, 3) or image.dtype != np.uint8:
        raise DataError(path, f"Image must be {depth.shape[0]}x{depth.shape[1]}x3 uint8, "
                              f"found {image.shape} {image.dtype}")
    if intrinsics.shape != (3, 3) or extrinsics.shape != (3, 4):
        raise DataError(path, f"Intrinsics must be 3x3 and Extrinsics 3x4, found "
                              f"{intrinsics.shape} and {extrinsics.shape}")
    if not 1 <= class_index <= len(CLASSES):
        raise DataError(path, f"Class {class_index} out of range 1..{len(CLASSES)}")
    crop = fields.get(crop_field) if crop_field else None
    return Patch(path, class_index, depth_sign * depth, image, intrinsics, extrinsics, crop)
