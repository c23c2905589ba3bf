"""Which camera a GeoMat patch's `Intrinsics` describe, and how large the patch is on the ground.

Back-projecting a patch (App. D.2: x = (u - x0) z / fx) needs the camera of the PATCH's pixels. A
patch camera has its principal point near the patch centre; the camera of the photo the patch was
cropped from has it near the photo's centre, usually far outside a 100x100 patch, and then the
patch camera follows from the crop's position and size in the photo (a crop of `crop` photo pixels
resized to `size` patch pixels scales focal lengths by size / crop and moves the principal point
with the crop's origin). Back-projecting with the photo's camera instead would shear the patch and
make it several times too narrow: a silent error in the roughness ground truth, hence the check.
`roughness.camera=auto` takes a principal point near the patch centre for a patch camera, and
any other for the photo's when the file holds the crop's position; an off-centre patch camera
must be declared (`camera=patch`). docs/data.md, "GeoMat cameras".

The ground footprint checks the depth unit the same way: a wrong `depth_to_cm` scales it by the
error, far outside the millimetres per photo pixel that close-range photos of surfaces have."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from src.core.config.data import RoughnessSettings
from src.core.errors import DataError

UNKNOWN_CAMERA = "camera not known"             # the reasons a patch is skipped for, in stats.json
IMPLAUSIBLE_FOOTPRINT = "implausible footprint"

def principal_point_offset(intrinsics: np.ndarray, shape: tuple[int, int]) -> float:
    """How far the principal point lies from the patch centre, as a share of the patch size."""
    height, width = shape
    return max(abs(intrinsics[0, 2] - (width - 1) / 2) / width, abs(intrinsics[1, 2] - (height - 1) / 2) / height)


def crop_camera(photo_intrinsics: np.ndarray, origin: tuple[float, float], crop: tuple[float, float],
                shape: tuple[int, int]) -> np.ndarray:
    """The camera of a patch cut from a photo: `origin` (x, y) is the crop's top-left photo pixel,
    `crop` (width, height) its size in photo pixels, `shape` (rows, cols) the stored patch's size.
    Pixel centres map onto pixel centres: u_patch = (u_photo - x + 0.5) * cols / width - 0.5."""
    (x, y), (width, height), (rows, cols) = origin, crop, shape
    scale_x, scale_y = cols / width, rows / height
    camera = np.asarray(photo_intrinsics, np.float64).copy()
    camera[0] = [camera[0, 0] * scale_x, camera[0, 1] * scale_x, (camera[0, 2] - x + 0.5) * scale_x - 0.5]
    camera[1] = [0.0, camera[1, 1] * scale_y, (camera[1, 2] - y + 0.5) * scale_y - 0.5]
    return camera


def crop_of(path: Path, value: np.ndarray | None, field: str, scale: int | None) -> tuple[tuple, tuple]:
    """(origin, size) of a patch's crop from its `field`: [x, y] (the size is the file name's
    scale) or [x, y, width, height], in photo pixels."""
    values = None if value is None else np.asarray(value, np.float64).ravel()
    if values is None or values.size not in (2, 4) or not np.isfinite(values).all():
        found = "absent" if values is None else f"{values.size} value(s)"
        raise DataError(path, f"Intrinsics are the photo's camera, but field '{field}' (the crop's "
                              f"[x, y] or [x, y, width, height] in the photo) is {found}; set roughness.crop_field",
                        UNKNOWN_CAMERA)
    if values.size == 4:
        return (values[0], values[1]), (values[2], values[3])
    if scale is None:
        raise DataError(path, f"field '{field}' gives the crop's origin but no size, and the file name no scale",
                        UNKNOWN_CAMERA)
    return (values[0], values[1]), (float(scale), float(scale))


def patch_intrinsics(path: Path, intrinsics: np.ndarray, crop_value: np.ndarray | None,
                     shape: tuple[int, int], scale: int | None, settings: RoughnessSettings) -> tuple[np.ndarray, str]:
    """The patch's own camera and which kind the file stored ("patch" | "photo")."""
    offset = principal_point_offset(intrinsics, shape)
    near_centre = offset <= settings.principal_point_tolerance
    kind = settings.camera if settings.camera != "auto" else ("patch" if near_centre else "photo")
    if kind == "patch":
        return intrinsics, kind
    if settings.camera == "auto" and crop_value is None:
        raise DataError(path, f"Intrinsics fit neither a patch camera (principal point ({intrinsics[0, 2]:.1f}, "
                              f"{intrinsics[1, 2]:.1f}) is {offset:.0%} of the patch away from its centre, more than "
                              f"roughness.principal_point_tolerance) nor a photo camera (no '{settings.crop_field}' "
                              "field with the crop's position): set roughness.camera / roughness.crop_field",
                        UNKNOWN_CAMERA)
    origin, crop = crop_of(path, crop_value, settings.crop_field, scale)
    return crop_camera(intrinsics, origin, crop, shape), kind


def footprint_cm(depth: np.ndarray, intrinsics: np.ndarray, depth_to_cm: float) -> float:
    """The back-projected patch's extent on the ground (cm): the mean of its x and y extents over
    the valid pixels (depth > 0)."""
    rows, cols = np.nonzero(np.isfinite(depth) & (depth > 0))
    if rows.size == 0:
        return float("nan")
    z = depth[rows, cols]
    x = (cols - intrinsics[0, 2]) * z / intrinsics[0, 0]
    y = (rows - intrinsics[1, 2]) * z / intrinsics[1, 1]
    return float((np.ptp(x) + np.ptp(y)) / 2 * depth_to_cm)


def check_footprint(path: Path, footprint: float, scale: int | None, settings: RoughnessSettings) -> None:
    """A patch's millimetres per photo pixel must lie in roughness.mm_per_photo_pixel; outside, the
    depth unit (depth_to_cm) or the camera is wrong."""
    if scale is None or not np.isfinite(footprint):
        return
    low, high = settings.mm_per_photo_pixel
    mm_per_pixel = footprint * 10.0 / scale
    if not low <= mm_per_pixel <= high:
        raise DataError(path, f"implausible footprint: {footprint:.4g} cm across a {scale}-pixel crop is "
                              f"{mm_per_pixel:.3g} mm per photo pixel, outside roughness.mm_per_photo_pixel "
                              f"[{low:g}, {high:g}]: check depth_to_cm and the camera", IMPLAUSIBLE_FOOTPRINT)
