"""Synthetic outdoor scenes written as ADE20K SceneParsing (ADEChallengeData2016): JPEG photos,
uint8 annotation PNGs with the real 150-class indices, and objectInfo150.txt."""

from __future__ import annotations

from functools import partial
from pathlib import Path

import numpy as np

from src.core.atomic import write_text
from src.core.config.data import SyntheticADE20KSettings
from src.core.progress import progress
from src.data.class_lists import ade20k_150_names
from src.data.images import write_jpeg, write_png
from src.data.parallel import ordered_map
from src.data.synthetic.layout import add_blobs, outdoor_layout, render_regions
from src.data.textures import apply_lighting, render_material, to_uint8

# ADE index -> (name for the reader, materials it may be drawn with). Real objectInfo150 indices.
GROUND = {47: ("sand", ["sand"]), 35: ("rock, stone", ["stone"]), 7: ("road, route", ["asphalt"]),
          12: ("sidewalk, pavement", ["concrete"]), 10: ("grass", ["grass"]),
          53: ("path", ["sand", "earth", "asphalt"]), 14: ("earth, ground", ["earth"]),
          22: ("water", ["water"])}
GROUND_WEIGHTS = {47: 3, 35: 3, 7: 2, 12: 2, 10: 3, 53: 1, 14: 1, 22: 0.5}
TOP = {3: ["sky"], 2: ["brick", "concrete"], 5: ["foliage"], 17: ["stone", "foliage"]}
OBJECTS = {13: ["fabric"], 44: ["plaster"], 18: ["foliage"], 0: ["plaster", "concrete"]}



def render_scene(rng: np.random.Generator, height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """One outdoor scene: (RGB uint8 photo, uint8 annotation with ADE indices)."""
    ground_classes = list(GROUND_WEIGHTS)
    weights = np.array([GROUND_WEIGHTS[c] for c in ground_classes], float)
    ground = rng.choice(ground_classes, size=int(rng.integers(1, 5)), p=weights / weights.sum())
    regions, count = outdoor_layout(rng, height, width, len(ground))
    objects = rng.choice(list(OBJECTS), size=int(rng.integers(0, 3)))
    add_blobs(rng, regions, count, len(objects))
    top = int(rng.choice(list(TOP)))
    region_classes = [top, *ground.tolist(), *objects.tolist()]
    materials = [str(rng.choice(TOP[top]))]
    materials += [str(rng.choice(GROUND[int(c)][1])) for c in ground]
    materials += [str(rng.choice(OBJECTS[int(c)])) for c in objects]
    image = apply_lighting(render_regions(regions, materials, rng, render_material), rng)
    annotation = np.asarray(region_classes, np.uint8)[regions]
    return to_uint8(image), annotation


def _object_info(names: tuple[str, ...], pixel_counts: np.ndarray, train_images: np.ndarray,
                 val_images: np.ndarray) -> str:
    """objectInfo150.txt with the synthetic data's own statistics; a stray space after some
    indices, as in the public file, so readers must strip cells."""
    total = max(int(pixel_counts[1:].sum()), 1)
    lines = ["Idx\tRatio\tTrain\tVal\tName"]
    for index, name in enumerate(names, start=1):
        stray = " " if 22 <= index <= 27 else ""
        lines.append(f"{index}{stray}\t{pixel_counts[index] / total:.4f}\t{train_images[index]}\t"
                     f"{val_images[index]}\t{name}")
    return "\n".join(lines) + "\n"


def write_scene(root: Path, settings: SyntheticADE20KSettings, seed: int, job: tuple[str, int]) -> np.ndarray:
    """One scene's photo and annotation, from its own seed; returns the annotation's class histogram."""
    split, index = job
    rng = np.random.default_rng([seed, 20, index, split == "validation"])
    height = int(rng.integers(settings.height[0], settings.height[1] + 1))
    width = int(rng.integers(settings.width[0], settings.width[1] + 1))
    image, annotation = render_scene(rng, height, width)
    stem = f"ADE_{'train' if split == 'training' else 'val'}_{index:08d}"
    write_jpeg(root / "images" / split / f"{stem}.jpg", image)
    write_png(root / "annotations" / split / f"{stem}.png", annotation)
    return np.bincount(annotation.ravel(), minlength=len(ade20k_150_names()) + 1)


def write_ade20k(root: Path, settings: SyntheticADE20KSettings, seed: int, workers: int = 1) -> dict:
    """Write the SceneParsing layout under `root` (the scenes on `workers` processes, the same bytes for
    any number); returns counts for the stage summary."""
    names = ade20k_150_names()
    pixel_counts = np.zeros(len(names) + 1, np.int64)
    present = {"training": np.zeros(len(names) + 1, np.int64),
               "validation": np.zeros(len(names) + 1, np.int64)}
    counts = {"training": settings.train_images, "validation": settings.val_images}
    jobs = [(split, index) for split, number in counts.items() for index in range(1, number + 1)]
    histograms = ordered_map(partial(write_scene, root, settings, seed), jobs, workers)
    for (split, _), values in zip(jobs, progress(histograms, "synthesize ade20k", len(jobs)), strict=True):
        pixel_counts += values
        present[split] += values > 0
    write_text(root / "objectInfo150.txt",
               _object_info(names, pixel_counts, present["training"], present["validation"]))
    return {"images": sum(counts.values())}
