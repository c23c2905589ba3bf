"""The terrain segmentation dataset (Sec. IV-A.1, App. D.1): ADE20K + OpenSurfaces images with
the study's seven labels (Table D.1), filtered for terrain, resized, split 65/35, with the
per-class pixel counts of Fig. D.1 and the median-frequency weights of App. C.3."""

from __future__ import annotations

import csv
import io
import os
import shutil
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from src.data import ade20k, opensurfaces
from src.data.images import read_color_image, write_png
from src.data.inventory import AnnotatedImage
from src.data.labels import (
    NUM_TERRAIN_CLASSES,
    TERRAIN_LABELS,
    ade150_table,
    apply_table,
    load_mapping,
    lookup_table,
)
from src.data.weights import median_frequency_weights
from src.errors import ConfigError, DataError


@dataclass(frozen=True)
class TerrainSettings:
    """The `terrain` params: see conf/config.yaml."""

    mapping: Path
    path_class: str
    min_terrain_fraction: float
    height: int
    width: int
    train_fraction: float
    on_bad_file: str

    @classmethod
    def from_params(cls, terrain: dict) -> TerrainSettings:
        settings = cls(Path(terrain["mapping"]), terrain["path_class"], float(terrain["min_terrain_fraction"]),
                       int(terrain["height"]), int(terrain["width"]), float(terrain["train_fraction"]),
                       terrain["on_bad_file"])
        settings.check()
        return settings

    def check(self) -> None:
        if not 0.0 <= self.min_terrain_fraction <= 1.0:
            raise ConfigError("terrain.min_terrain_fraction", f"{self.min_terrain_fraction} is outside 0..1")
        if not 0.0 < self.train_fraction < 1.0:
            raise ConfigError("terrain.train_fraction", f"{self.train_fraction} must be inside (0, 1)")
        if self.height < 8 or self.width < 8:
            raise ConfigError("terrain.height/width", f"{self.height}x{self.width} is too small")
        if self.on_bad_file not in ("skip", "error"):
            raise ConfigError("terrain.on_bad_file", f"'{self.on_bad_file}' must be skip or error")


class Source:
    """One raw dataset: its samples on disk and how to turn an annotation into terrain labels."""

    def __init__(self, name: str, samples: list[AnnotatedImage], problems: list[DataError], label_reader):
        self.name, self.samples, self.problems, self._read_labels = name, samples, problems, label_reader

    def labels(self, sample: AnnotatedImage, image_shape: tuple[int, int]) -> np.ndarray:
        return self._read_labels(sample.annotation_path, image_shape)


def ade20k_source(root: str, layout: str, mapping: dict, settings: TerrainSettings) -> Source:
    """ADE20K in its SceneParsing layout or the full release, with the mapping applied."""
    if layout == "sceneparsing":
        samples, problems = ade20k.list_sceneparsing(root)
        table = ade150_table(ade20k.read_object_info(Path(root) / "objectInfo150.txt"), mapping,
                             settings.mapping, settings.path_class)
        return Source("ade20k", samples, problems, lambda path, shape: apply_table(
            ade20k.read_sceneparsing_annotation(path, shape), table))
    if layout == "full":
        samples, problems = ade20k.list_full_release(root)
        names = ade20k.read_full_object_names(root)
        entries = dict(mapping.get("ade20k_full", {}))
        table = lookup_table({0: "nothing", **dict(enumerate(names, start=1))}, entries,
                             settings.mapping, "ade20k_full")
        return Source("ade20k", samples, problems, lambda path, shape: apply_table(
            ade20k.read_full_annotation(path, shape, len(names)), table))
    raise ConfigError("data.ade20k_layout", f"'{layout}' must be sceneparsing or full")


def opensurfaces_source(root: str, mapping: dict, settings: TerrainSettings) -> Source:
    samples, problems = opensurfaces.list_photos(root)
    substances = opensurfaces.read_substances(root)
    table = lookup_table({0: "unlabelled", **substances}, mapping.get("opensurfaces", {}),
                         settings.mapping, "opensurfaces")
    return Source("opensurfaces", samples, problems, lambda path, shape: apply_table(
        opensurfaces.read_substance_labels(path, shape, substances), table))


def _split(names: list[str], train_fraction: float, seed: int) -> set[str]:
    """A seeded train subset of one source's kept samples."""
    order = np.random.default_rng([seed, 65]).permutation(len(names))
    return {names[i] for i in order[: round(train_fraction * len(names))]}


def build_terrain_dataset(data: dict, terrain: dict, seed: int, out_dir: Path) -> dict:
    """Write `out_dir/{train,val}/{images,labels}/<source>_<id>.png` and return the statistics."""
    settings = TerrainSettings.from_params(terrain)
    mapping = load_mapping(settings.mapping)
    sources = [ade20k_source(data["ade20k_root"], data["ade20k_layout"], mapping, settings),
               opensurfaces_source(data["opensurfaces_root"], mapping, settings)]
    skipped: list[dict] = []

    def skip(error: DataError, reason: str) -> None:
        if settings.on_bad_file == "error":
            raise error
        skipped.append({"file": error.path, "reason": reason, "detail": error.problem})

    pending = out_dir / "pending"
    kept: dict[str, list[str]] = {}
    origin: dict[str, str] = {}
    pixel_counts: dict[str, np.ndarray] = {}
    size = (settings.width, settings.height)
    for source in sources:
        for problem in source.problems:
            skip(problem, "unpaired file")
        kept[source.name] = []
        for sample in tqdm(source.samples, desc=f"build_terrain {source.name}", leave=False, disable=None):
            try:
                image = read_color_image(sample.image_path)
                labels = source.labels(sample, image.shape[:2])
            except DataError as error:
                skip(error, "unreadable or invalid file")
                continue
            terrain_share = float(np.mean(labels < NUM_TERRAIN_CLASSES))
            if terrain_share < settings.min_terrain_fraction:
                skip(DataError(sample.image_path, f"terrain covers {terrain_share:.3f} of the image"),
                     "too little terrain")
                continue
            name = f"{source.name}_{sample.sample_id}"
            labels = cv2.resize(labels, size, interpolation=cv2.INTER_NEAREST)
            write_png(pending / "images" / f"{name}.png", cv2.resize(image, size, interpolation=cv2.INTER_AREA))
            write_png(pending / "labels" / f"{name}.png", labels)
            kept[source.name].append(name)
            origin[name] = str(sample.image_path)
            pixel_counts[name] = np.bincount(labels.ravel(), minlength=len(TERRAIN_LABELS))

    if not origin:
        raise DataError(out_dir, f"no usable images: {len(skipped)} skipped "
                                 f"({dict(Counter(item['reason'] for item in skipped))})")
    train = set().union(*(_split(names, settings.train_fraction, seed) for names in kept.values()))
    counts = {split: np.zeros(len(TERRAIN_LABELS), np.int64) for split in ("train", "val")}
    index_rows: dict[str, list[tuple[str, str]]] = {"train": [], "val": []}
    for name in sorted(origin):
        split = "train" if name in train else "val"
        for kind in ("images", "labels"):
            (out_dir / split / kind).mkdir(parents=True, exist_ok=True)
            os.replace(pending / kind / f"{name}.png", out_dir / split / kind / f"{name}.png")
        counts[split] += pixel_counts[name]
        index_rows[split].append((name, origin[name]))
    shutil.rmtree(pending)
    for split, rows in index_rows.items():
        buffer = io.StringIO()
        csv.writer(buffer, lineterminator="\n").writerows([("sample", "source_file"), *rows])
        (out_dir / split / "index.csv").write_text(buffer.getvalue(), encoding="utf-8")

    weights = median_frequency_weights(counts["train"][:NUM_TERRAIN_CLASSES])
    return {
        "size": {"height": settings.height, "width": settings.width},
        "labels": list(TERRAIN_LABELS),
        "images": {split: len(rows) for split, rows in index_rows.items()},
        "images_by_source": {source.name: {"found": len(source.samples), "kept": len(kept[source.name])}
                             for source in sources},
        "pixel_counts": {split: dict(zip(TERRAIN_LABELS, map(int, c), strict=True)) for split, c in counts.items()},
        "class_weights": dict(zip(TERRAIN_LABELS[:NUM_TERRAIN_CLASSES], map(float, weights), strict=True)),
        "skipped": {"total": len(skipped), "by_reason": dict(Counter(item["reason"] for item in skipped)),
                    "files": skipped},
        "path_class": settings.path_class,
        "min_terrain_fraction": settings.min_terrain_fraction,
    }
