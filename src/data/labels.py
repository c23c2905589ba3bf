"""Source classes -> the study's seven terrain labels (Table D.1):
0 sand, 1 wood, 2 stone, 3 metal, 4 road/sidewalk, 5 grass, 6 unlabelled (ignored by the loss).

The mapping is a YAML file in conf/ (conf/mapping/terrain.yaml); each source's class list comes
from the dataset itself, so a mapping entry that names no class of the dataset is an error."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
import yaml

from src.data.class_lists import ade20k_150_names, opensurfaces_substances
from src.errors import DataError

TERRAIN_LABELS = ("sand", "wood", "stone", "metal", "road_sidewalk", "grass", "unlabelled")
UNLABELLED = TERRAIN_LABELS.index("unlabelled")
NUM_TERRAIN_CLASSES = UNLABELLED          # the six classes a network predicts
ADE_PATH_CLASS = "path"                   # ADE "path": sand or road, decided by terrain.path_class

DEFAULT_MAPPING = Path(__file__).resolve().parents[2] / "conf" / "mapping" / "terrain.yaml"
PATH_CLASSES = ("unlabelled", "sand", "road_sidewalk")


def load_mapping(path: str | Path) -> dict[str, dict[str, str]]:
    """Read and check the mapping file: {source: {source class name: terrain label name}}."""
    path = Path(path)
    try:
        mapping = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as error:
        raise DataError(path, f"cannot read the label mapping ({error})") from error
    if not isinstance(mapping, dict) or list(mapping.get("labels", [])) != list(TERRAIN_LABELS):
        raise DataError(path, f"'labels' must list {list(TERRAIN_LABELS)} in this order")
    sections = {key: value or {} for key, value in mapping.items() if key != "labels"}
    for source, entries in sections.items():
        for name, label in entries.items():
            if label not in TERRAIN_LABELS:
                raise DataError(path, f"{source}: class '{name}' maps to unknown label '{label}'")
    return sections


def lookup_table(class_names: dict[int, str], class_to_label: dict[str, str], mapping_path: str | Path,
                 section: str) -> np.ndarray:
    """A uint8 table from source class value to terrain label; unlisted classes -> unlabelled.

    `class_names` is the dataset's own {value: name}; a mapped name it lacks is a DataError."""
    by_name = {name: value for value, name in class_names.items()}
    unknown = sorted(set(class_to_label) - set(by_name))
    if unknown:
        raise DataError(mapping_path, f"{section}: unknown class '{unknown[0]}' "
                                      f"(not in the dataset's class list)")
    table = np.full(max(class_names) + 1, UNLABELLED, dtype=np.uint8)
    for name, label in class_to_label.items():
        table[by_name[name]] = TERRAIN_LABELS.index(label)
    return table


def with_path_class(entries: dict[str, str], path_class: str) -> dict[str, str]:
    """A mapping section with ADE "path" set to `path_class` (sand and road share that class)."""
    if path_class not in PATH_CLASSES:
        raise ValueError(f"path class '{path_class}' must be one of {', '.join(PATH_CLASSES)}")
    return {**entries, ADE_PATH_CLASS: path_class}


def ade150_table(object_info: dict[int, str], mapping: dict[str, dict[str, str]],
                 mapping_path: str | Path, path_class: str = "unlabelled") -> np.ndarray:
    """Lookup table for SceneParsing annotations (0..150), with ADE "path" -> `path_class`."""
    entries = with_path_class(mapping.get("ade20k", {}), path_class)
    return lookup_table({0: "other objects", **object_info}, entries, mapping_path, "ade20k")


def apply_table(values: np.ndarray, table: np.ndarray) -> np.ndarray:
    """Map class values through `table`; a value beyond the table is a ValueError."""
    values = np.asarray(values)
    if values.size and int(values.max()) >= len(table):
        raise ValueError(f"class value {int(values.max())} outside 0..{len(table) - 1}")
    return table[values]


@lru_cache(maxsize=1)
def _default_tables() -> tuple[np.ndarray, np.ndarray]:
    mapping = load_mapping(DEFAULT_MAPPING)
    ade = ade150_table(dict(enumerate(ade20k_150_names(), start=1)), mapping, DEFAULT_MAPPING)
    substances = opensurfaces_substances()
    surfaces = lookup_table({0: "unlabelled", **dict(enumerate(substances, start=1))},
                            mapping.get("opensurfaces", {}), DEFAULT_MAPPING, "opensurfaces")
    return ade, surfaces


def map_ade150(annotation: np.ndarray, table: np.ndarray | None = None) -> np.ndarray:
    """A SceneParsing annotation (0 other, 1..150) -> terrain labels 0..6 (uint8).

    Without `table`, the repository's mapping and the public 150-class list are used."""
    return apply_table(annotation, _default_tables()[0] if table is None else table)


def map_opensurfaces(label_rgb: np.ndarray, table: np.ndarray | None = None) -> np.ndarray:
    """An OpenSurfaces label image (RGB, R = substance id) or its R channel -> terrain labels."""
    substance = label_rgb[..., 0] if np.ndim(label_rgb) == 3 else label_rgb
    return apply_table(substance, _default_tables()[1] if table is None else table)
