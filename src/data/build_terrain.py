"""The terrain segmentation dataset (Sec. IV-A.1, App. D.1): ADE20K + OpenSurfaces images with
the study's seven labels (Table D.1), filtered for terrain, selected for class balance
(src/data/selection.py), resized, split 65/35 per source, with the per-class pixel counts of Fig. D.1
and the median-frequency weights of App. C.3."""

from __future__ import annotations

import csv
import io
import os
import shutil
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path

import cv2
import numpy as np

from src.core.config.data import DataSettings, SelectionSettings, TerrainSettings
from src.core.errors import DataError
from src.core.progress import progress
from src.core.terrain_classes import NUM_TERRAIN_CLASSES, TERRAIN_CLASSES, TERRAIN_LABELS
from src.data import ade20k, opensurfaces
from src.data.images import read_color_image, write_png
from src.data.inventory import AnnotatedImage
from src.data.labels import (
    ADE_PATH_CLASS,
    ade150_table,
    apply_table,
    lookup_table,
    mapped_at_several_values,
    with_path_class,
)
from src.data.parallel import ordered_map
from src.data.selection import Candidate, restrict_classes, select, selection_stats
from src.data.weights import median_frequency_weights

SPLITS = ("train", "val")
NOT_SELECTED = "not selected"      # a candidate the selection left out (counted, not listed)


@dataclass
class Source:
    """One raw dataset: its samples on disk, the files that could not be paired, and how to turn
    a sample's annotation into terrain labels (`read_labels(annotation_path, image_shape)`, a partial of
    a module function, which pickles for the worker processes)."""

    name: str
    samples: list[AnnotatedImage]
    problems: list[DataError]
    read_labels: Callable[[Path, tuple[int, int]], np.ndarray]
    names_at_several_values: dict[str, list[int]] = field(default_factory=dict)   # mapped names, all mapped


def ade20k_source(root: str, layout: str, settings: TerrainSettings) -> Source:
    """ADE20K in its SceneParsing layout or the full release, with the mapping applied."""
    if layout == "sceneparsing":
        samples, problems = ade20k.list_sceneparsing(root)
        table = ade150_table(ade20k.read_object_info(ade20k.object_info_file(root)), settings.mapping,
                             settings.path_class)
        return Source("ade20k", samples, problems, partial(sceneparsing_labels, table=table))
    samples, problems = ade20k.list_full_release(root)      # layout "full"
    names = ade20k.read_full_object_names(root)
    entries = with_path_class(settings.mapping.ade20k_full, settings.path_class)
    if ADE_PATH_CLASS not in names:          # a release without "path" needs no entry
        entries.pop(ADE_PATH_CLASS)
    class_names = {0: "nothing", **dict(enumerate(names, start=1))}
    table = lookup_table(class_names, entries, "ade20k_full")
    return Source("ade20k", samples, problems, partial(full_release_labels, table=table, num_names=len(names)),
                  mapped_at_several_values(class_names, entries))


def opensurfaces_source(root: str, settings: TerrainSettings) -> Source:
    samples, problems = opensurfaces.list_photos(root)
    substances = opensurfaces.read_substances(root)
    table = lookup_table({0: "unlabelled", **substances}, settings.mapping.opensurfaces, "opensurfaces")
    return Source("opensurfaces", samples, problems, partial(substance_labels, table=table, substances=substances))


# Each source's annotation -> terrain labels: module functions, so that worker processes can run them.
def sceneparsing_labels(path: Path, shape: tuple[int, int], table: np.ndarray) -> np.ndarray:
    return apply_table(ade20k.read_sceneparsing_annotation(path, shape), table)


def full_release_labels(path: Path, shape: tuple[int, int], table: np.ndarray, num_names: int) -> np.ndarray:
    return apply_table(ade20k.read_full_annotation(path, shape, num_names), table)


def substance_labels(path: Path, shape: tuple[int, int], table: np.ndarray, substances: dict[int, str]
                     ) -> np.ndarray:
    return apply_table(opensurfaces.read_substance_labels(path, shape, substances), table)


@dataclass
class Collected:
    """What the read-filter-resize pass kept, in a pending folder, and what it left out."""

    kept: dict[str, list[str]] = field(default_factory=dict)          # source -> sample names
    origin: dict[str, str] = field(default_factory=dict)              # sample name -> source file
    pixel_counts: dict[str, np.ndarray] = field(default_factory=dict)  # sample name -> label histogram
    skipped: list[dict] = field(default_factory=list)
    not_selected: int = 0                                             # candidates the selection left out


def keep_selected(collected: Collected, settings: SelectionSettings, seed: int, pending: Path) -> dict:
    """Apply the selection (Sec. IV-A.1; src/data/selection.py) to the collected candidates: the others are
    dropped, their pending files deleted, and counted (not listed: on the real releases they are
    thousands). Returns stats.json's `selection`."""
    candidates = [Candidate(name, source, collected.pixel_counts[name])
                  for source, names in collected.kept.items() for name in names]
    selected = select(candidates, settings, seed)
    chosen = {item.name for item in selected}
    for item in candidates:
        if item.name not in chosen:
            for kind in ("images", "labels"):
                (pending / kind / f"{item.name}.png").unlink()
            del collected.origin[item.name], collected.pixel_counts[item.name]
    collected.kept = {source: [name for name in names if name in chosen] for source, names in collected.kept.items()}
    collected.not_selected = len(candidates) - len(selected)
    return selection_stats(candidates, selected, settings)


def skipped_stats(collected: Collected) -> dict:
    """stats.json's `skipped`: every file left out with its reason, and the candidates not selected
    counted under their own reason (not listed file by file)."""
    reasons = Counter(item["reason"] for item in collected.skipped)
    if collected.not_selected:
        reasons[NOT_SELECTED] = collected.not_selected
    return {"total": len(collected.skipped) + collected.not_selected, "by_reason": dict(reasons),
            "files": collected.skipped}


def read_sample(source: Source, sample: AnnotatedImage, settings: TerrainSettings) -> tuple[np.ndarray, np.ndarray]:
    """A sample's photo and its terrain labels, with only the classes `terrain.selection.sources`
    gives its source; a DataError names the file that cannot be used."""
    image = read_color_image(sample.image_path)
    labels = source.read_labels(sample.annotation_path, image.shape[:2])
    return image, restrict_classes(labels, settings.selection.sources[source.name])


def too_little_terrain(labels: np.ndarray, settings: TerrainSettings) -> str | None:
    """Why an image is filtered out (its terrain share below terrain.min_terrain_fraction), or None."""
    share = float(np.mean(labels < NUM_TERRAIN_CLASSES))
    return f"terrain covers {share:.3f} of the image" if share < settings.min_terrain_fraction else None


@dataclass(frozen=True)
class Resized:
    """A candidate written to the pending folder: its label histogram at the dataset's size."""

    pixel_counts: np.ndarray


def prepare_sample(source: Source, settings: TerrainSettings, pending: Path, sample: AnnotatedImage
                   ) -> Resized | str:
    """One sample read and mapped (read_sample); with enough terrain, resized (area for the image,
    nearest neighbour for the labels) and written under `pending/{images,labels}`; else why it was
    filtered out (too_little_terrain)."""
    image, labels = read_sample(source, sample, settings)
    shortfall = too_little_terrain(labels, settings)
    if shortfall:
        return shortfall
    size = (settings.width, settings.height)
    name = f"{source.name}_{sample.sample_id}"
    labels = cv2.resize(labels, size, interpolation=cv2.INTER_NEAREST)
    write_png(pending / "images" / f"{name}.png", cv2.resize(image, size, interpolation=cv2.INTER_AREA))
    write_png(pending / "labels" / f"{name}.png", labels)
    return Resized(np.bincount(labels.ravel(), minlength=len(TERRAIN_LABELS)))


def collect(sources: list[Source], settings: TerrainSettings, pending: Path, workers: int = 1) -> Collected:
    """Every sample through prepare_sample, on `workers` processes: the candidates of the selection.

    Unreadable or invalid files are skipped and counted (or raised with on_bad_file=error); an
    image with too little terrain is filtered out and counted, as the study's selection did; a file
    without its pair (a photo whose download failed: common in OpenSurfaces) is counted in every mode."""
    collected = Collected()

    def count(error: DataError, reason: str) -> None:
        collected.skipped.append({"file": error.path, "reason": reason, "detail": error.problem})

    for source in sources:
        for problem in source.problems:
            count(problem, "unpaired file")
        collected.kept[source.name] = []
        job = partial(prepare_sample, replace(source, samples=[], problems=[]), settings, pending)  # no file lists
        outcomes = ordered_map(job, source.samples, workers)
        for sample, outcome in zip(source.samples, progress(outcomes, f"build_terrain {source.name}",
                                                            len(source.samples)), strict=True):
            if isinstance(outcome, DataError):
                if settings.on_bad_file == "error":
                    raise outcome
                count(outcome, "unreadable or invalid file")
                continue
            if isinstance(outcome, str):
                collected.skipped.append({"file": str(sample.image_path), "reason": "too little terrain",
                                          "detail": outcome})
                continue
            name = f"{source.name}_{sample.sample_id}"
            if name in collected.origin:
                raise DataError(sample.image_path, f"same sample name as {collected.origin[name]}")
            collected.kept[source.name].append(name)
            collected.origin[name] = str(sample.image_path)
            collected.pixel_counts[name] = outcome.pixel_counts
    return collected


def train_subset(names: list[str], train_fraction: float, seed: int) -> set[str]:
    """A seeded train subset of one source's kept samples (the study's 65 % / 35 %)."""
    order = np.random.default_rng([seed, 65]).permutation(len(names))
    return {names[i] for i in order[: round(train_fraction * len(names))]}


def distribute(collected: Collected, pending: Path, out_dir: Path, train: set[str]
               ) -> tuple[dict[str, int], dict[str, np.ndarray]]:
    """Move the pending files into out_dir/{train,val}, write each split's index.csv, and return
    the number of images and the per-class pixel counts of each split."""
    counts = {split: np.zeros(len(TERRAIN_LABELS), np.int64) for split in SPLITS}
    rows: dict[str, list[tuple[str, str]]] = {split: [] for split in SPLITS}
    for name in sorted(collected.origin):
        split = "train" if name in train else "val"
        for kind in ("images", "labels"):
            (out_dir / split / kind).mkdir(parents=True, exist_ok=True)
            os.replace(pending / kind / f"{name}.png", out_dir / split / kind / f"{name}.png")
        counts[split] += collected.pixel_counts[name]
        rows[split].append((name, collected.origin[name]))
    for split in SPLITS:
        buffer = io.StringIO()
        csv.writer(buffer, lineterminator="\n").writerows([("sample", "source_file"), *rows[split]])
        (out_dir / split).mkdir(parents=True, exist_ok=True)
        (out_dir / split / "index.csv").write_text(buffer.getvalue(), encoding="utf-8")
    return {split: len(rows[split]) for split in SPLITS}, counts


def build_terrain_dataset(data: DataSettings, terrain: TerrainSettings, seed: int, out_dir: Path, workers: int = 1
                          ) -> dict:
    """Write `out_dir/{train,val}/{images,labels}/<source>_<id>.png` and return the statistics; the
    samples are read and resized on `workers` processes, with the same bytes for any number."""
    sources = [ade20k_source(data.ade20k_root, data.ade20k_layout, terrain),
               opensurfaces_source(data.opensurfaces_root, terrain)]
    pending = out_dir / "pending"
    collected = collect(sources, terrain, pending, workers)
    if not collected.origin:
        reasons = dict(Counter(item["reason"] for item in collected.skipped))
        roots = f"{data.ade20k_root}, {data.opensurfaces_root}"     # the inputs, not the staging folder
        raise DataError(roots, f"no usable images: {len(collected.skipped)} left out ({reasons})")
    selection = keep_selected(collected, terrain.selection, seed, pending)
    train = set().union(*(train_subset(names, terrain.train_fraction, seed) for names in collected.kept.values()))
    images, counts = distribute(collected, pending, out_dir, train)
    shutil.rmtree(pending)
    weights = median_frequency_weights(counts["train"][:NUM_TERRAIN_CLASSES])
    return {
        "size": {"height": terrain.height, "width": terrain.width},
        "labels": list(TERRAIN_LABELS),
        "images": images,
        "images_by_source": {source.name: {"found": len(source.samples), "kept": len(collected.kept[source.name])}
                             for source in sources},
        "pixel_counts": {split: dict(zip(TERRAIN_LABELS, map(int, c), strict=True)) for split, c in counts.items()},
        "class_weights": dict(zip(TERRAIN_CLASSES, map(float, weights), strict=True)),
        "skipped": skipped_stats(collected),
        "path_class": terrain.path_class,
        "min_terrain_fraction": terrain.min_terrain_fraction,
        "selection": selection,
        "mapped_names_at_several_values": {source.name: source.names_at_several_values for source in sources},
    }
