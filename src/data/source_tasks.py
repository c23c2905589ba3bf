"""The pretraining source tasks (App. C.1): the study fine-tuned from weights trained on another
labelling (Cityscapes' street scenes, SUN RGB-D's indoor scenes; Fig. C.2 compares the two). Without
those files, the pipeline pretrains on two labellings the raw releases already hold:

- `scenes`: ADE20K's own scene classes (objectInfo150's 150, or the full release's object names),
  the stand-in for a street-scene source such as Cityscapes;
- `materials`: OpenSurfaces' substances (label-substance-colors.csv), the stand-in for an indoor
  source such as SUN RGB-D.

Every photo the terrain val split holds (data/terrain/val/index.csv) is left out, so the val scores
of a fine-tuned network never saw their images. Labels are 0..K-1 for the task's K classes and K for
unlabelled, resized as the camera split's (area for the photo, nearest on pixel centres for labels)."""

from __future__ import annotations

import csv
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from src.core.config.data import DataSettings
from src.core.errors import DataError
from src.data import ade20k, opensurfaces
from src.data.images import read_color_image
from src.data.inventory import AnnotatedImage, read_text

SOURCE_TASKS = ("scenes", "materials")


@dataclass
class SourceTask:
    """One task's samples, resized: images (N, H, W, 3) uint8, labels (N, H, W) uint16 with
    `unlabelled` = len(classes), and what was left out."""

    name: str
    classes: list[str]
    names: list[str]
    images: np.ndarray
    labels: np.ndarray
    held_out: int                       # photos of the terrain val split, left out
    unpaired: int                       # photos or annotations without their pair, counted

    @property
    def unlabelled(self) -> int:
        return len(self.classes)


@dataclass
class _Labelling:
    classes: list[str]
    samples: list[AnnotatedImage]
    unpaired: int
    read: Callable[[Path, tuple[int, int]], np.ndarray]      # annotation -> 0..K-1, K = unlabelled


def _scenes(data: DataSettings) -> _Labelling:
    """ADE20K's classes, index i + 1 of the release -> label i; 0 (other / nothing) -> unlabelled."""
    if data.ade20k_layout == "sceneparsing":
        samples, problems = ade20k.list_sceneparsing(data.ade20k_root)
        names = ade20k.read_object_info(ade20k.object_info_file(data.ade20k_root))
        classes = [names[index] for index in range(1, ade20k.NUM_SCENEPARSING_CLASSES + 1)]

        def read(path: Path, shape: tuple[int, int]) -> np.ndarray:
            return ade20k.read_sceneparsing_annotation(path, shape)
    else:
        samples, problems = ade20k.list_full_release(data.ade20k_root)
        classes = ade20k.read_full_object_names(data.ade20k_root)

        def read(path: Path, shape: tuple[int, int]) -> np.ndarray:
            return ade20k.read_full_annotation(path, shape, len(classes))
    unlabelled = len(classes)
    return _Labelling(classes, samples, len(problems),
                      lambda path, shape: _shifted(read(path, shape), unlabelled))


def _shifted(values: np.ndarray, unlabelled: int) -> np.ndarray:
    """Release index v (0 = nothing) -> label v - 1, and 0 -> unlabelled."""
    values = np.asarray(values, np.int64)
    return np.where(values == 0, unlabelled, values - 1).astype(np.uint16)


def _materials(data: DataSettings) -> _Labelling:
    """OpenSurfaces' substances in the order of their red value; 0 (not labelled) -> unlabelled."""
    samples, problems = opensurfaces.list_photos(data.opensurfaces_root)
    substances = opensurfaces.read_substances(data.opensurfaces_root)
    order = sorted(substances)
    table = np.full(256, len(order), np.uint16)
    table[order] = np.arange(len(order), dtype=np.uint16)

    def read(path: Path, shape: tuple[int, int]) -> np.ndarray:
        return table[opensurfaces.read_substance_labels(path, shape, substances)]
    return _Labelling([substances[value] for value in order], samples, len(problems), read)


LABELLINGS = {"scenes": _scenes, "materials": _materials}


def terrain_val_photos(index_csv: Path) -> set[Path]:
    """The source photos of the terrain val split (build_terrain's val/index.csv), resolved."""
    rows = list(csv.DictReader(read_text(index_csv, "the terrain val index").splitlines()))
    if rows and "source_file" not in rows[0]:
        raise DataError(index_csv, "no source_file column (expected sample,source_file)")
    return {Path(row["source_file"]).resolve() for row in rows}


def _resized(samples: list[AnnotatedImage], read: Callable, size: tuple[int, int], task: str
             ) -> Iterator[tuple[str, np.ndarray, np.ndarray]]:
    width, height = size
    for sample in tqdm(samples, desc=f"source task {task}", leave=False, disable=None):
        image = read_color_image(sample.image_path)
        labels = read(sample.annotation_path, image.shape[:2])
        yield (sample.sample_id, cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA),
               cv2.resize(labels, (width, height), interpolation=cv2.INTER_NEAREST_EXACT))


def read_source_task(task: str, data: DataSettings, terrain_val_index: Path, size: tuple[int, int]
                     ) -> SourceTask:
    """Task `task` of SOURCE_TASKS from the raw releases of `data`, at `size` (width, height), without the
    photos of the terrain val split. A bad file is a DataError naming it (the raw releases passed
    build_terrain, so one here is not skipped)."""
    if task not in LABELLINGS:
        raise DataError(task, f"unknown source task (choose from {', '.join(SOURCE_TASKS)})")
    labelling = LABELLINGS[task](data)
    held_out = terrain_val_photos(terrain_val_index)
    kept = [sample for sample in labelling.samples if Path(sample.image_path).resolve() not in held_out]
    if not kept:
        raise DataError(terrain_val_index, f"every photo of the {task} task is in the terrain val split")
    names, images, labels = zip(*_resized(kept, labelling.read, size, task), strict=True)
    classes, labels = present_classes(labelling.classes, np.stack(labels))
    return SourceTask(task, classes, list(names), np.stack(images), labels,
                      held_out=len(labelling.samples) - len(kept), unpaired=labelling.unpaired)


def present_classes(classes: list[str], labels: np.ndarray) -> tuple[list[str], np.ndarray]:
    """Only the classes some pixel holds, renumbered in their order (unlabelled = their count): a
    release's list names classes its photos may lack (the synthetic ADE20K draws 15 of the 150), and
    each would cost the classifier a full-resolution output channel that never learns."""
    unlabelled = len(classes)
    present = np.flatnonzero(np.bincount(labels.ravel(), minlength=unlabelled + 1)[:unlabelled])
    table = np.full(unlabelled + 1, len(present), np.uint16)
    table[present] = np.arange(len(present), dtype=np.uint16)
    return [classes[i] for i in present], table[labels]
