"""Synthetic indoor scenes written as the OpenSurfaces release: `photos/<id>.jpg`,
`photos-labels/<id>.png` rendered `label_height` px high whatever the photo size, and
`label-substance-colors.csv`. A label is R = substance (0 = unlabelled), G = object name, B = the
photo's scene on every pixel; an unlabelled region is (0, 0, scene), as the release's
process_opensurfaces_release_0.py renders a pixel that no shape covers.

Two quirks of the release are written too, so that the default run reads them:
- one photo in 8 (the 3rd, 11th, 19th, ...) carries an EXIF Orientation tag (3, 6 or 8, drawn from
  the seed) over unchanged pixels, its label drawn on the stored grid (Flickr originals keep their EXIF);
- after the `photos` pairs come labels without their photo (a failed download): one per 24 pairs,
  so one label in 25, and at least one from 4 photos up (`labels_without_photo`)."""

from __future__ import annotations

from functools import partial
from pathlib import Path

import cv2
import numpy as np

from src.core.atomic import write_text
from src.core.config.data import SyntheticOpenSurfacesSettings
from src.core.progress import progress
from src.data import portable_math as pm
from src.data.class_lists import opensurfaces_substances
from src.data.images import write_jpeg, write_png
from src.data.parallel import ordered_map
from src.data.synthetic.layout import render_regions, smooth_curve
from src.data.textures import apply_lighting, render_material, to_uint8

# substance id (release ids, 1-based in name order) -> materials it may be drawn with
WALLS = {27: ["plaster"], 1: ["brick"], 24: ["plaster"], 6: ["concrete"]}
FLOORS = {43: ["wood"], 44: ["wood"], 34: ["stone"], 6: ["concrete"], 3: ["fabric"]}
OBJECTS = {22: ["metal"], 43: ["wood"], 44: ["wood"], 45: ["wood"], 9: ["fabric"], 34: ["stone"],
           29: ["plaster"]}
OBJECT_WEIGHTS = {22: 6, 43: 2, 44: 1, 45: 1, 9: 1, 34: 1, 29: 1}
UNLABELLED_SHARE = 0.25   # OpenSurfaces labels are sparse: some surfaces carry no label
EXIF_EVERY, EXIF_ORIENTATIONS = 8, (3, 6, 8)   # rotated 180, 90 clockwise, 90 counter-clockwise
PAIRS_PER_MISSING_PHOTO = 24



def box_corners(centre: tuple[float, float], size: tuple[float, float], degrees: float) -> np.ndarray:
    """The 4x2 corners (x, y) of a box of `size` (width, height) about `centre`, turned by `degrees`,
    in cv2.boxPoints' order; its cos and sin from src/data/portable_math.py (the same bits on
    every CPU, where boxPoints takes libm's)."""
    radians = degrees * (np.pi / 180.0)
    c, s = float(pm.cos(radians)) * 0.5, float(pm.sin(radians)) * 0.5
    (x, y), (width, height) = centre, size
    first = (x - s * height - c * width, y + c * height - s * width)
    second = (x + s * height - c * width, y - c * height - s * width)
    return np.array([first, second, (2 * x - first[0], 2 * y - first[1]), (2 * x - second[0], 2 * y - second[1])])


def indoor_layout(rng: np.random.Generator, height: int, width: int, objects: int) -> np.ndarray:
    """Region 0 wall, 1 floor below a wavy floor line, 2.. rotated boxes (furniture, panels)."""
    rows = (np.arange(height, dtype=np.float32)[:, None] + 0.5) / height
    floor_line = rng.uniform(0.35, 0.7) + 0.03 * smooth_curve(rng, width)
    regions = np.where(rows < floor_line[None, :], 0, 1).astype(np.int32)
    for index in range(objects):
        centre = (float(rng.uniform(0.15, 0.85) * width), float(rng.uniform(0.25, 0.9) * height))
        size = (float(rng.uniform(0.12, 0.4) * width), float(rng.uniform(0.12, 0.4) * height))
        box = box_corners(centre, size, float(rng.uniform(-25, 25)))
        cv2.fillPoly(regions, [np.round(box).astype(np.int32)], 2 + index)
    return regions


def render_photo(rng: np.random.Generator, height: int, width: int, label_height: int
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(RGB uint8 photo, RGB uint8 label image of height `label_height`, same aspect ratio)."""
    label_width = round(label_height * width / height)
    wall, floor = int(rng.choice(list(WALLS))), int(rng.choice(list(FLOORS)))
    weights = np.array(list(OBJECT_WEIGHTS.values()), float)
    objects = rng.choice(list(OBJECT_WEIGHTS), size=int(rng.integers(2, 5)), p=weights / weights.sum())
    label_regions = indoor_layout(rng, label_height, label_width, len(objects))
    regions = cv2.resize(label_regions, (width, height), interpolation=cv2.INTER_NEAREST)
    substances = [wall, floor, *objects.tolist()]
    materials = [str(rng.choice(WALLS[wall])), str(rng.choice(FLOORS[floor]))]
    materials += [str(rng.choice(OBJECTS[int(s)])) for s in objects]
    photo = to_uint8(apply_lighting(render_regions(regions, materials, rng, render_material), rng))
    labelled = rng.random(len(substances)) >= UNLABELLED_SHARE
    red = np.where(labelled, substances, 0).astype(np.uint8)
    green = np.where(labelled, rng.integers(1, 200, len(substances)), 0).astype(np.uint8)
    scene = np.full(label_regions.shape, int(rng.integers(1, 60)), np.uint8)   # the photo's, everywhere
    return photo, np.stack([red[label_regions], green[label_regions], scene], axis=-1)


def labels_without_photo(photos: int) -> int:
    """How many labels follow `photos` pairs without their photo: one per 24 pairs, and one from
    4 photos up, so that a smoke-sized root has a failed download too."""
    return max(1, photos // PAIRS_PER_MISSING_PHOTO) if photos >= 4 else 0


def exif_orientation(rng: np.random.Generator, index: int) -> int | None:
    """The EXIF Orientation tag of photo `index` (1-based): one of EXIF_ORIENTATIONS for every
    EXIF_EVERY-th photo from the 3rd on, else None (no tag)."""
    return int(rng.choice(EXIF_ORIENTATIONS)) if index % EXIF_EVERY == 3 else None


def write_photo(root: Path, settings: SyntheticOpenSurfacesSettings, seed: int, index: int) -> bool:
    """One photo and its label image, from its own seed (past `settings.photos`, the label alone: a
    failed download); returns whether the photo has an EXIF orientation tag."""
    rng = np.random.default_rng([seed, 30, index])
    height = int(rng.integers(settings.height[0], settings.height[1] + 1))
    width = int(rng.integers(settings.width[0], settings.width[1] + 1))
    photo, label = render_photo(rng, height, width, settings.label_height)
    photo_id = 100000 + index
    write_png(root / "photos-labels" / f"{photo_id}.png", label)
    if index > settings.photos:
        return False                     # a failed download: the label is there, its photo is not
    orientation = exif_orientation(rng, index)
    write_jpeg(root / "photos" / f"{photo_id}.jpg", photo, orientation=orientation)
    return orientation is not None


def write_opensurfaces(root: Path, settings: SyntheticOpenSurfacesSettings, seed: int, workers: int = 1) -> dict:
    """Write the release layout under `root` (the photos on `workers` processes, the same bytes for any
    number); returns counts for the stage summary: the photos (with their labels), the labels without a
    photo and the photos with an EXIF orientation tag."""
    names = opensurfaces_substances()
    rows = ["substance_id,substance_name,red_color"]
    rows += [f"{index},{name},{index}" for index, name in enumerate(names, start=1)]
    write_text(root / "label-substance-colors.csv", "\n".join(rows) + "\n")
    missing = labels_without_photo(settings.photos)
    indices = list(range(1, settings.photos + missing + 1))
    oriented = sum(progress(ordered_map(partial(write_photo, root, settings, seed), indices, workers),
                            "synthesize opensurfaces", len(indices)))
    return {"photos": settings.photos, "labels_without_photo": missing, "exif_oriented_photos": oriented}
