"""Source classes -> the study's seven terrain labels (Table D.1):
0 sand, 1 wood, 2 stone, 3 metal, 4 road/sidewalk, 5 grass, 6 unlabelled (ignored by the loss).

The mapping is the config group conf/mapping/ (params.yaml's `terrain.mapping`, a LabelMapping);
each source's class list comes from the dataset itself, so a mapping entry that names no class of
the dataset is an error."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

from src.core.config import read_settings
from src.core.config.data import PATH_CLASSES, LabelMapping
from src.core.errors import ConfigError
from src.core.terrain_classes import NUM_TERRAIN_CLASSES, TERRAIN_LABELS, UNLABELLED
from src.data.class_lists import ade20k_150_names, opensurfaces_substances

__all__ = ["NUM_TERRAIN_CLASSES", "PATH_CLASSES", "TERRAIN_LABELS", "UNLABELLED", "ade150_table", "apply_table",
           "load_mapping", "lookup_table", "map_ade150", "map_opensurfaces", "with_path_class"]

ADE_PATH_CLASS = "path"                   # ADE "path": sand or road, decided by terrain.path_class
DEFAULT_MAPPING = Path(__file__).resolve().parents[2] / "conf" / "mapping" / "terrain.yaml"
MAPPING_KEY = "terrain.mapping"


def load_mapping(path: str | Path) -> LabelMapping:
    """A label mapping read from a conf/mapping/*.yaml file (the stages take theirs from `terrain.mapping`)."""
    return read_settings(LabelMapping, path, MAPPING_KEY)


def values_of(class_names: dict[int, str]) -> dict[str, list[int]]:
    """{name: every value with that name} of a dataset's class list (the ADE20K full release names
    some classes at several indices)."""
    values: dict[str, list[int]] = {}
    for value, name in sorted(class_names.items()):
        values.setdefault(name, []).append(value)
    return values


def lookup_table(class_names: dict[int, str], class_to_label: dict[str, str], section: str) -> np.ndarray:
    """A uint8 table from source class value to terrain label; unlisted classes -> unlabelled; a
    mapped name gives its label to every value of that name.

    `class_names` is the dataset's own {value: name}; a mapped name it lacks is a ConfigError
    naming terrain.mapping.<section>."""
    values = values_of(class_names)
    unknown = sorted(set(class_to_label) - set(values))
    if unknown:
        raise ConfigError(f"{MAPPING_KEY}.{section}", f"unknown class '{unknown[0]}' (not in the dataset's class list)")
    table = np.full(max(class_names) + 1, UNLABELLED, dtype=np.uint8)
    for name, label in class_to_label.items():
        table[values[name]] = TERRAIN_LABELS.index(label)
    return table


def mapped_at_several_values(class_names: dict[int, str], class_to_label: dict[str, str]) -> dict[str, list[int]]:
    """The mapped names that the class list gives several values (each of them is mapped): for stats.json."""
    values = values_of(class_names)
    return {name: values[name] for name in sorted(class_to_label) if len(values.get(name, ())) > 1}


def with_path_class(entries: dict[str, str], path_class: str) -> dict[str, str]:
    """A mapping section with ADE "path" set to `path_class` (sand and road share that class)."""
    return {**entries, ADE_PATH_CLASS: path_class}


def ade150_table(object_info: dict[int, str], mapping: LabelMapping, path_class: str = "unlabelled") -> np.ndarray:
    """Lookup table for SceneParsing annotations (0..150), with ADE "path" -> `path_class`."""
    entries = with_path_class(mapping.ade20k, path_class)
    return lookup_table({0: "other objects", **object_info}, entries, "ade20k")


def apply_table(values: np.ndarray, table: np.ndarray) -> np.ndarray:
    """Map class values through `table`; a value beyond the table is a ValueError."""
    values = np.asarray(values)
    if values.size and int(values.max()) >= len(table):
        raise ValueError(f"class value {int(values.max())} outside 0..{len(table) - 1}")
    return table[values]


@lru_cache(maxsize=1)
def _default_tables() -> tuple[np.ndarray, np.ndarray]:
    mapping = load_mapping(DEFAULT_MAPPING)
    ade = ade150_table(dict(enumerate(ade20k_150_names(), start=1)), mapping)
    substances = opensurfaces_substances()
    surfaces = lookup_table({0: "unlabelled", **dict(enumerate(substances, start=1))}, mapping.opensurfaces,
                            "opensurfaces")
    return ade, surfaces


def map_ade150(annotation: np.ndarray, table: np.ndarray | None = None) -> np.ndarray:
    """A SceneParsing annotation (0 other, 1..150) -> terrain labels 0..6 (uint8).

    Without `table`, the repository's mapping and the public 150-class list are used."""
    return apply_table(annotation, _default_tables()[0] if table is None else table)


def map_opensurfaces(label_rgb: np.ndarray, table: np.ndarray | None = None) -> np.ndarray:
    """An OpenSurfaces label image (RGB, R = substance id) or its R channel -> terrain labels."""
    substance = label_rgb[..., 0] if np.ndim(label_rgb) == 3 else label_rgb
    return apply_table(substance, _default_tables()[1] if table is None else table)
