"""Synthetic GeoMat patches: a rough height field on a tilted plane, seen by a pinhole camera,
shaded under a directional light so that roughness is visible in the image (Sec. IV-A.2).

Each `.mat` holds Class, Depth (negative, metres: the GeoMat sign convention), Image, Intrinsics
and Extrinsics, at every crop scale (100/200/400/800, in the file name), laid out as the
per-class archives unpack: `<Class>/Train/` and `<Class>/Test/`. A share of the patches
(`photo_camera_share`) stores the camera of the photo the patch was cut from, with the crop's
top-left photo pixel in a `Location` field, so that both camera conventions are exercised
(src/data/patch_camera.py). `synthesis.json` beside them records each patch's height-field
amplitude, which is not part of the format but lets tests check that the roughness ground truth
follows it."""

from __future__ import annotations

import io
from functools import partial
from pathlib import Path

import numpy as np
import scipy.io

from src.core.atomic import write_bytes, write_json
from src.core.config.data import SyntheticGeoMatSettings
from src.core.progress import progress
from src.data import portable_math as pm
from src.data.geomat import CLASSES
from src.data.parallel import ordered_map
from src.data.patch_camera import crop_camera
from src.data.textures import render_material, shade_height_field, to_uint8

# GeoMat class -> (texture, relative roughness): smooth cement and metal, coarse gravel and mulch.
APPEARANCE = {
    "Asphalt": ("asphalt", 0.5), "Brick": ("brick", 0.6), "Cement - Granular": ("concrete", 0.5),
    "Cement - Smooth": ("concrete", 0.15), "Concrete - Cast-in-Place": ("concrete", 0.35),
    "Concrete - Precast": ("concrete", 0.25), "Foliage": ("foliage", 1.0), "Grass": ("grass", 0.8),
    "Gravel": ("stone", 1.0), "Marble": ("stone", 0.15), "Metal - Grills": ("metal", 0.3),
    "Paving": ("stone", 0.45), "Soil - Compact": ("earth", 0.4), "Soil - Dirt and Vegetation": ("earth", 0.7),
    "Soil - Loose": ("sand", 0.6), "Soil - Mulch": ("earth", 0.9), "Stone - Granular": ("stone", 0.8),
    "Stone - Limestone": ("stone", 0.5), "Wood": ("wood", 0.3),
}
# scipy writes the creation time into the 116-byte text header of a MAT v5 file: replace it, so the
# same seed gives the same bytes (DVC hashes them).
MAT_HEADER = b"MATLAB 5.0 MAT-file, written by TSRE stage synthesize".ljust(116, b" ")
FULL_FOCAL_PX = 3000.0       # focal length of the high-resolution photos the crops come from
PHOTO_SIZE = (3000, 4000)     # their height and width (px)
MM_PER_CROP_PX = 1.0          # ground footprint of one original pixel
SPLIT_FOLDERS = {"train": "Train", "test": "Test"}


def height_field(rng: np.random.Generator, size: int, amplitude_m: float) -> np.ndarray:
    """Multi-octave value noise with standard deviation `amplitude_m` (metres); bicubic
    interpolation by src/data/portable_math.py, the same bits on every CPU."""
    field = np.zeros((size, size), np.float64)
    for cells, weight in ((4, 0.6), (10, 0.8), (25, 1.0), (50, 1.0)):
        coarse = rng.standard_normal((cells, cells))
        field += pm.resize(coarse, (size, size), cubic=True) * weight
    field -= field.mean()
    return field * (amplitude_m / max(field.std(), 1e-12))


def photo_camera() -> np.ndarray:
    """The camera of the photos the patches are cut from: principal point at the photo's centre."""
    height, width = PHOTO_SIZE
    return np.array([[FULL_FOCAL_PX, 0.0, (width - 1) / 2], [0.0, FULL_FOCAL_PX, (height - 1) / 2], [0.0, 0.0, 1.0]])


def render_patch(rng: np.random.Generator, class_name: str, scale: int, size: int,
                 amplitude_cm: float, albedo_contrast: float, crop_origin: tuple[int, int] | None = None
                 ) -> dict[str, np.ndarray]:
    """The fields of one patch file. `albedo_contrast` scales the material texture about its mean
    colour: in a close-up of a surface, fine detail comes mostly from its relief (the shading).
    With `crop_origin` (x, y in the photo), the patch is that crop of the photo and its file holds
    the photo's camera and the origin (`Location`); without, a patch camera on its own axis."""
    texture, _ = APPEARANCE[class_name]
    focal = FULL_FOCAL_PX * size / scale                     # the crop is resized to `size`
    centre = (size - 1) / 2.0
    camera = np.array([[focal, 0.0, centre], [0.0, focal, centre], [0.0, 0.0, 1.0]])
    if crop_origin is not None:
        camera = crop_camera(photo_camera(), crop_origin, (scale, scale), (size, size))
    distance = FULL_FOCAL_PX * MM_PER_CROP_PX / 1000.0 * rng.uniform(0.8, 1.25)
    tilt = rng.uniform(-0.4, 0.4, size=2)                     # plane slopes dz/dx, dz/dy
    v, u = np.mgrid[0:size, 0:size].astype(np.float64)
    rays_x, rays_y = (u - camera[0, 2]) / focal, (v - camera[1, 2]) / focal
    plane_depth = distance / (1.0 - tilt[0] * rays_x - tilt[1] * rays_y)
    bumps = height_field(rng, size, amplitude_cm / 100.0)
    depth = plane_depth - bumps                               # bumps rise towards the camera
    if rng.random() < 0.15:                                   # SfM holes: a few invalid pixels
        holes = rng.random((size, size)) < 0.02
        depth[holes] = 0.0
    light = np.array([*rng.uniform(-0.7, 0.7, size=2), 1.0])
    albedo = render_material(texture, size, size, rng)
    mean_colour = albedo.reshape(-1, 3).mean(axis=0)
    albedo = mean_colour + albedo_contrast * (albedo - mean_colour)
    pixel_m = distance / focal
    image = to_uint8(shade_height_field(bumps, albedo, light, pixel_size=pixel_m))
    angle = rng.uniform(-np.pi, np.pi)
    c, s = float(pm.cos(angle)), float(pm.sin(angle))
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    extrinsics = np.hstack([rotation, rng.uniform(-5, 5, size=(3, 1))])
    fields = {"Class": np.array([[CLASSES.index(class_name) + 1]], np.float64),
              "Depth": -depth, "Image": image, "Intrinsics": camera, "Extrinsics": extrinsics}
    if crop_origin is not None:
        fields.update(Intrinsics=photo_camera(), Location=np.array([crop_origin], np.float64))
    return fields


def crop_origin(rng: np.random.Generator, scale: int) -> tuple[int, int]:
    """A crop's top-left pixel, anywhere in the photo."""
    height, width = PHOTO_SIZE
    return int(rng.integers(0, width - scale + 1)), int(rng.integers(0, height - scale + 1))


def write_patch(root: Path, settings: SyntheticGeoMatSettings, seed: int, job: tuple[str, int, int, int]
                ) -> tuple[str, float, bool]:
    """One patch file, from its own seed; returns its path below `root`, its height std's scale and
    whether a photo's camera describes it."""
    split, class_number, scale, index = job
    class_name = CLASSES[class_number - 1]
    low, high = pm.log(settings.height_std_cm)
    rng = np.random.default_rng([seed, 40, split == "test", class_number, scale, index])
    amplitude = float(pm.exp(rng.uniform(low, high)) * APPEARANCE[class_name][1])   # log-uniform
    origin = crop_origin(rng, scale) if rng.random() < settings.photo_camera_share else None
    fields = render_patch(rng, class_name, scale, settings.patch_size, amplitude, settings.albedo_contrast, origin)
    image_id = int(rng.integers(1, 1000))
    relative_path = f"{class_name}/{SPLIT_FOLDERS[split]}/{class_name}_{image_id:03d}_{scale}x{scale}_{index:03d}.mat"
    buffer = io.BytesIO()
    scipy.io.savemat(buffer, fields, do_compression=True)
    write_bytes(root / relative_path, MAT_HEADER + buffer.getvalue()[len(MAT_HEADER):])
    return relative_path, amplitude, origin is not None


def write_geomat(root: Path, settings: SyntheticGeoMatSettings, seed: int, workers: int = 1) -> dict:
    """Write `<Class>/Train/` and `<Class>/Test/` patches under `root` (on `workers` processes, the same
    bytes for any number); returns counts for the stage summary."""
    per_split = {"train": settings.train_per_class_and_scale, "test": settings.test_per_class_and_scale}
    jobs = [(split, class_number, scale, index) for split, number in per_split.items()
            for class_number in range(1, len(CLASSES) + 1) for scale in settings.scales for index in range(number)]
    amplitudes: dict[str, float] = {}
    photo_cameras: list[str] = []
    written = ordered_map(partial(write_patch, root, settings, seed), jobs, workers)
    for relative_path, amplitude, photo_camera in progress(written, "synthesize geomat", len(jobs)):
        amplitudes[relative_path] = round(amplitude, 6)
        if photo_camera:
            photo_cameras.append(relative_path)
    write_json(root / "synthesis.json", {"height_std_cm": amplitudes, "photo_cameras": sorted(photo_cameras)})
    return {"patches": len(amplitudes), "photo_cameras": len(photo_cameras)}
