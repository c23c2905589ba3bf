"""The embedded default's held-out camera split: terrain scenes drawn like the training sets' and seen
by another camera, the stand-in for the study's "images collected from mobile RGB cameras" (Sec. IV-A.1)
on which it judges generalisation (Sec. IV-B.1, Fig. 4; App. C.1, Fig. C.3).

What the other camera changes, per photo (the ranges: `camera_split` in params.yaml):
- the view: looking down at the ground, so the near ground at the bottom is magnified and the far
  ground foreshortened (a perspective map of the scene, labels carried along exactly);
- the rendering: another white balance and exposure, defocus blur, sensor noise, strong JPEG.

Written in the camera split's format (src/data/camera_split.py), from its own random streams: no
scene is one of the training or val sets'. The float math is src/data/portable_math.py's, so the
files have the same bytes on every CPU."""

from __future__ import annotations

from functools import partial
from pathlib import Path

import numpy as np

from src.core.config.data import CameraSplitSettings
from src.core.progress import progress
from src.core.terrain_classes import NUM_TERRAIN_CLASSES, TERRAIN_MATERIALS, UNLABELLED
from src.data import portable_math as pm
from src.data.images import write_jpeg, write_png
from src.data.parallel import ordered_map
from src.data.synthetic.layout import add_blobs, outdoor_layout, render_regions
from src.data.textures import apply_lighting, render_material, to_uint8

ABOVE_GROUND = ("sky", "foliage", "brick")      # what the top of a scene shows: unlabelled
CLUTTER = ("fabric", "plaster", "foliage")      # objects on the ground: unlabelled
ROAD_SIDEWALK = TERRAIN_MATERIALS.index("asphalt")
LN2 = 0.6931471805599453


def render_terrain_scene(rng: np.random.Generator, height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """One outdoor scene with the study's labels: (HxWx3 float32 in [0, 1], HxW uint8 Table D.1 labels)."""
    classes = rng.integers(0, NUM_TERRAIN_CLASSES, size=int(rng.integers(1, 5)))
    regions, count = outdoor_layout(rng, height, width, len(classes))
    clutter = int(rng.integers(0, 3))
    add_blobs(rng, regions, count, clutter)
    materials = [str(rng.choice(ABOVE_GROUND))]
    materials += [str(rng.choice(["asphalt", "concrete"])) if c == ROAD_SIDEWALK else TERRAIN_MATERIALS[c]
                  for c in classes]
    materials += [str(rng.choice(CLUTTER)) for _ in range(clutter)]
    image = apply_lighting(render_regions(regions, materials, rng, render_material), rng)
    labels = np.asarray([UNLABELLED, *classes.tolist(), *[UNLABELLED] * clutter], np.uint8)[regions]
    return image, labels


def ground_view(height: int, width: int, near_width: float, far_row: float) -> tuple[np.ndarray, np.ndarray]:
    """Where each pixel of a (height, width) photo looks in a scene of the same size: (sx, sy), float64.

    The photo's top row sees the scene's row `far_row` (a fraction of its height) across its whole
    width; its bottom row sees the scene's bottom row, the middle `near_width` of it. In between,
    a projective map with the denominator w = 1 + c v (v = 0 at the top, 1 at the bottom), c chosen
    so the widths match: as a camera tilted towards the ground sees it. Division and the other
    operations are IEEE-exact, so the map has the same bits on every CPU."""
    u = (np.arange(width, dtype=np.float64)[None, :] + 0.5) / width
    v = (np.arange(height, dtype=np.float64)[:, None] + 0.5) / height
    c = 1.0 / near_width - 1.0
    w = 1.0 + c * v
    s = 0.5 + (u - 0.5) / w                              # scene column, fraction of its width
    t = (far_row + (1.0 + c - far_row) * v) / w          # scene row: far_row at v = 0, 1 at v = 1
    return s * width - 0.5, np.repeat(t * height - 0.5, width, axis=1)


def through_camera(image: np.ndarray, labels: np.ndarray, rng: np.random.Generator,
                   config: CameraSplitSettings) -> tuple[np.ndarray, np.ndarray, int]:
    """The scene as the other camera takes it: (uint8 photo, its labels, the JPEG quality to save it at)."""
    height, width = labels.shape
    sx, sy = ground_view(height, width, rng.uniform(*config.near_width), rng.uniform(*config.far_row))
    column = np.clip(np.floor(sx + 0.5), 0, width - 1).astype(np.intp)
    row = np.clip(np.floor(sy + 0.5), 0, height - 1).astype(np.intp)
    seen = labels[row, column]
    gains = np.array([1.0 + rng.uniform(-config.white_balance, config.white_balance), 1.0,
                      1.0 + rng.uniform(-config.white_balance, config.white_balance)])
    gains *= float(pm.exp(rng.uniform(-config.exposure_stops, config.exposure_stops) * LN2))
    sigma, noise = rng.uniform(*config.blur_sigma), rng.uniform(*config.noise_std)
    channels = []
    for channel in range(3):
        viewed = pm.sample(image[..., channel], sx, sy, cubic=True)
        exposed = np.clip(viewed * np.float32(gains[channel]), 0.0, 1.0)
        channels.append(pm.gaussian_blur(exposed, sigma))
    photo = np.stack(channels, axis=-1)
    photo += (rng.random(photo.shape, dtype=np.float32) - np.float32(0.5)) * np.float32(noise * np.sqrt(12.0))
    quality = int(rng.integers(config.jpeg_quality[0], config.jpeg_quality[1] + 1))
    return to_uint8(photo), seen, quality


def write_camera_photo(root: Path, settings: CameraSplitSettings, seed: int, index: int) -> int:
    """One photo and its labels, from its own seed; returns its labelled pixels."""
    rng = np.random.default_rng([seed, 50, index])     # stream 50: no other writer draws from it
    scene, labels = render_terrain_scene(rng, *settings.size)
    photo, seen, quality = through_camera(scene, labels, rng, settings)
    write_jpeg(root / "images" / f"camera_{index:05d}.jpg", photo, quality=quality)
    write_png(root / "labels" / f"camera_{index:05d}.png", seen)
    return int((seen != UNLABELLED).sum())


def write_camera_split(root: Path, settings: CameraSplitSettings, seed: int, workers: int = 1) -> dict:
    """images/camera_<n>.jpg and labels/camera_<n>.png under `root` (the photos on `workers` processes,
    the same bytes for any number); returns counts for the stage summary."""
    indices = list(range(1, settings.images + 1))
    labelled = sum(progress(ordered_map(partial(write_camera_photo, root, settings, seed), indices, workers),
                            "synthesize_camera", len(indices)))
    return {"images": settings.images, "labelled_pixels": labelled}
