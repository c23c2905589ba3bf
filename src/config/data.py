"""The data sections of params.yaml: `data`, `synthesize`, `terrain` (with its label mapping),
`roughness`, and the `augmentation` tables of both trainings (Sec. IV-A, App. C.2, App. D)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from src.config.rules import at_least, choice, pair, positive, within
from src.errors import ConfigError
from src.terrain_classes import TERRAIN_LABELS

DATA_SOURCES = ("synthetic", "real")
ADE20K_LAYOUTS = ("sceneparsing", "full")      # the 150-class SceneParsing PNGs | the full release's *_seg.png
PATH_CLASSES = ("unlabelled", "sand", "road_sidewalk")
ON_BAD_FILE = ("skip", "error")                # count the file in stats.json | stop at the first one


@dataclass
class DataSettings:
    """`data`: where the raw datasets are (the embedded default's data/raw, or your copies)."""

    source: str
    ade20k_root: str
    ade20k_layout: str
    opensurfaces_root: str
    geomat_root: str

    def __post_init__(self) -> None:
        choice("source", self.source, DATA_SOURCES)
        choice("ade20k_layout", self.ade20k_layout, ADE20K_LAYOUTS)


@dataclass
class SyntheticADE20KSettings:
    """`synthesize.ade20k`: SceneParsing images, sizes drawn from [min, max]."""

    train_images: int
    val_images: int
    height: list[int]
    width: list[int]

    def __post_init__(self) -> None:
        at_least("train_images", self.train_images, 1)
        at_least("val_images", self.val_images, 1)
        pair("height", self.height, 8)
        pair("width", self.width, 8)


@dataclass
class SyntheticOpenSurfacesSettings:
    """`synthesize.opensurfaces`: photos and their label PNGs (rendered `label_height` px high)."""

    photos: int
    height: list[int]
    width: list[int]
    label_height: int

    def __post_init__(self) -> None:
        at_least("photos", self.photos, 1)
        pair("height", self.height, 8)
        pair("width", self.width, 8)
        at_least("label_height", self.label_height, 8)


@dataclass
class SyntheticGeoMatSettings:
    """`synthesize.geomat`: patches per class and scale, and the height fields' std range (cm)."""

    train_per_class_and_scale: int
    test_per_class_and_scale: int
    scales: list[int]
    patch_size: int
    height_std_cm: list[float]
    albedo_contrast: float

    def __post_init__(self) -> None:
        at_least("train_per_class_and_scale", self.train_per_class_and_scale, 1)
        at_least("test_per_class_and_scale", self.test_per_class_and_scale, 1)
        at_least("patch_size", self.patch_size, 3)
        if len(self.height_std_cm) != 2 or not 0 < self.height_std_cm[0] <= self.height_std_cm[1]:
            raise ConfigError("height_std_cm", f"must be [low, high] with 0 < low <= high, got {self.height_std_cm}")
        within("albedo_contrast", self.albedo_contrast, 0.0, 1.0)


@dataclass
class SynthesizeSettings:
    """`synthesize`: the embedded default, written in the datasets' public on-disk formats."""

    ade20k: SyntheticADE20KSettings
    opensurfaces: SyntheticOpenSurfacesSettings
    geomat: SyntheticGeoMatSettings


@dataclass
class LabelMapping:
    """`terrain.mapping` (conf/mapping/): source class name -> terrain label, per source (Table D.1).
    A class not listed is unlabelled; names must be the dataset's own (checked when it is read)."""

    labels: list[str]
    ade20k: dict[str, str] = field(default_factory=dict)         # SceneParsing: objectInfo150.txt names
    ade20k_full: dict[str, str] = field(default_factory=dict)    # the full release: its objectnames
    opensurfaces: dict[str, str] = field(default_factory=dict)   # label-substance-colors.csv names

    def __post_init__(self) -> None:
        if list(self.labels) != list(TERRAIN_LABELS):
            raise ConfigError("labels", f"must list {list(TERRAIN_LABELS)} in this order")
        for source in ("ade20k", "ade20k_full", "opensurfaces"):
            for name, label in getattr(self, source).items():
                if label not in TERRAIN_LABELS:
                    raise ConfigError(f"{source}.{name}", f"maps to unknown label '{label}'")


@dataclass
class TerrainSettings:
    """`terrain`: stage build_terrain (Sec. IV-A.1, App. D.1)."""

    mapping: LabelMapping
    path_class: str
    min_terrain_fraction: float
    height: int
    width: int
    train_fraction: float
    on_bad_file: str

    def __post_init__(self) -> None:
        choice("path_class", self.path_class, PATH_CLASSES)
        within("min_terrain_fraction", self.min_terrain_fraction, 0.0, 1.0)
        within("train_fraction", self.train_fraction, 0.0, 1.0, open_low=True, open_high=True)
        at_least("height", self.height, 8)
        at_least("width", self.width, 8)
        choice("on_bad_file", self.on_bad_file, ON_BAD_FILE)


@dataclass
class SplitFolders:
    """The GeoMat folders that hold each split."""

    train: str
    val: str


@dataclass
class RoughnessSettings:
    """`roughness`: stage build_roughness, the ground truth of App. D.2."""

    scales: list[int]
    patch_size: int
    neighbours: int
    depth_sign: float
    depth_to_cm: float
    split_folders: SplitFolders
    histogram_bins: int
    histogram_max_cm: float
    on_bad_file: str

    def __post_init__(self) -> None:
        if not self.scales:
            raise ConfigError("scales", "must list at least one GeoMat scale")
        at_least("patch_size", self.patch_size, 3)
        if not self.neighbours >= 3:
            raise ConfigError("neighbours", f"{self.neighbours}: a plane fit needs a whole number >= 3")
        choice("depth_sign", self.depth_sign, (1.0, -1.0))
        positive("depth_to_cm", self.depth_to_cm)
        at_least("histogram_bins", self.histogram_bins, 1)
        positive("histogram_max_cm", self.histogram_max_cm)
        choice("on_bad_file", self.on_bad_file, ON_BAD_FILE)


@dataclass
class AugmentationSettings:
    """The study's on-the-fly augmentation (App. C.2); `enabled=False` is Fig. 4's "without"."""

    enabled: bool = True
    flip_probability: float = 0.25          # horizontal and vertical, each drawn on its own
    photometric_probability: float = 0.25   # I = a * I0 + b
    contrast_values: list[float] = field(default_factory=lambda: [0.8, 0.9, 1.0, 1.1, 1.2])   # a
    brightness_values: list[int] = field(default_factory=lambda: list(range(-6, 7)))          # b

    def __post_init__(self) -> None:
        within("flip_probability", self.flip_probability, 0.0, 1.0)
        within("photometric_probability", self.photometric_probability, 0.0, 1.0)
        if not self.contrast_values or not all(math.isfinite(a) and a > 0 for a in self.contrast_values):
            raise ConfigError("contrast_values", f"{list(self.contrast_values)} must be positive numbers")
        if not self.brightness_values:
            raise ConfigError("brightness_values", "must not be empty")
