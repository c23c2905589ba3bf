"""Region layouts of synthetic scenes: an integer map saying which region each pixel belongs to.

Regions are a warped Voronoi partition, so boundaries are irregular like real terrain edges.
Coordinates are normalised, so the same layout can be drawn at two resolutions (OpenSurfaces
labels are 1024 px high while photos are not)."""

from __future__ import annotations

import cv2
import numpy as np

from src.data import portable_math as pm


def smooth_field(rng: np.random.Generator, height: int, width: int, cells: int = 6) -> np.ndarray:
    """A smooth random field in about [-1, 1]: a coarse random grid resized bicubically (the same
    bits on every CPU: src/data/portable_math.py)."""
    coarse = rng.uniform(-1.0, 1.0, size=(cells, max(2, round(cells * width / height)))).astype(np.float32)
    return pm.resize(coarse, (height, width), cubic=True)


def smooth_curve(rng: np.random.Generator, length: int, cells: int = 4) -> np.ndarray:
    """A smooth random 1-D profile in about [-1, 1] over `length` samples, `cells` bumps across."""
    coarse = rng.uniform(-1.0, 1.0, size=(1, cells)).astype(np.float32)
    return pm.resize(coarse, (1, length), cubic=True)[0]


def warped_voronoi(rng: np.random.Generator, height: int, width: int, seeds: np.ndarray,
                   warp: float = 0.06) -> np.ndarray:
    """Index of the nearest seed (rows of `seeds`, normalised (y, x)) for every pixel, after
    displacing the pixel grid by a smooth random field of amplitude `warp`."""
    rows = (np.arange(height, dtype=np.float32)[:, None] + 0.5) / height
    columns = (np.arange(width, dtype=np.float32)[None, :] + 0.5) / width
    y = rows + warp * smooth_field(rng, height, width)
    x = columns + warp * smooth_field(rng, height, width)
    distance = [(y - sy) ** 2 + ((x - sx) * width / height) ** 2 for sy, sx in seeds]
    return np.argmin(np.stack(distance), axis=0).astype(np.int32)


def outdoor_layout(rng: np.random.Generator, height: int, width: int, ground_regions: int
                   ) -> tuple[np.ndarray, int]:
    """Region 0 above a wavy horizon; regions 1..ground_regions below it. Returns (map, count)."""
    horizon = rng.uniform(0.15, 0.45)
    seeds = np.column_stack([rng.uniform(horizon + 0.1, 1.0, ground_regions),
                             rng.uniform(0.0, 1.0, ground_regions)])
    regions = warped_voronoi(rng, height, width, seeds) + 1
    rows = (np.arange(height, dtype=np.float32)[:, None] + 0.5) / height
    skyline = horizon + 0.05 * smooth_curve(rng, width)
    regions[rows < skyline[None, :]] = 0
    return regions, ground_regions + 1


def add_blobs(rng: np.random.Generator, regions: np.ndarray, first_index: int, count: int) -> int:
    """Paint `count` ellipses (objects in the scene) as new regions first_index..; returns the
    next free region index."""
    height, width = regions.shape
    for offset in range(count):
        centre = (int(rng.uniform(0.1, 0.9) * width), int(rng.uniform(0.3, 0.95) * height))
        axes = (int(rng.uniform(0.04, 0.14) * width), int(rng.uniform(0.04, 0.14) * height))
        cv2.ellipse(regions, centre, axes, float(rng.uniform(0, 180)), 0, 360,
                    int(first_index + offset), thickness=-1)
    return first_index + count


def render_regions(regions: np.ndarray, materials: list[str], rng: np.random.Generator,
                   render) -> np.ndarray:
    """Fill each region with its own texture instance, rendered over the region's bounding box:
    `render(name, h, w, rng)` -> HxWx3 float in [0, 1]."""
    image = np.zeros((*regions.shape, 3), np.float32)
    for index, material in enumerate(materials):
        rows, columns = np.nonzero(regions == index)
        if rows.size == 0:
            continue
        top, left = rows.min(), columns.min()
        patch = render(material, rows.max() - top + 1, columns.max() - left + 1, rng)
        image[rows, columns] = patch[rows - top, columns - left]
    return image
