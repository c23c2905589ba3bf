"""The data sections of params.yaml: `data`, `synthesize`, `camera_split`, `terrain` (with its label
mapping), `roughness`, and the `augmentation` tables of both trainings (Sec. IV-A, App. C.2, App. D)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from src.core.config.rules import (
    MAX_ITEMS,
    MAX_NEIGHBOURS,
    MAX_REPEATS,
    MAX_SIDE,
    choice,
    count,
    pair,
    positive,
    positive_range,
    within,
)
from src.core.errors import ConfigError
from src.core.terrain_classes import TERRAIN_CLASSES, TERRAIN_LABELS

DATA_SOURCES = ("synthetic", "real")
ADE20K_LAYOUTS = ("sceneparsing", "full")      # the 150-class SceneParsing PNGs | the full release's *_seg.png
PATH_CLASSES = ("unlabelled", "sand", "road_sidewalk")
ON_BAD_FILE = ("skip", "error")                # count the file in stats.json | stop at the first one
GEOMAT_CAMERAS = ("auto", "patch", "photo")    # what a GeoMat patch's Intrinsics describe (src/data/patch_camera.py)
TERRAIN_SOURCES = ("ade20k", "opensurfaces")   # the raw datasets of the terrain set (Sec. IV-A.1)
BALANCE_RULES = ("uniform", "random")          # greedy towards equal class shares | a seeded random subset


@dataclass
class DataSettings:
    """`data`: where the raw datasets are (the embedded default's data/raw, or your copies)."""

    source: str
    ade20k_root: str
    ade20k_layout: str
    opensurfaces_root: str
    geomat_root: str
    camera_root: str                   # the held-out camera split (src/data/camera_split.py)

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
        count("train_images", self.train_images, 1, MAX_ITEMS)
        count("val_images", self.val_images, 1, MAX_ITEMS)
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
        count("photos", self.photos, 1, MAX_ITEMS)
        pair("height", self.height, 8)
        pair("width", self.width, 8)
        count("label_height", self.label_height, 8, MAX_SIDE)


@dataclass
class SyntheticGeoMatSettings:
    """`synthesize.geomat`: patches per class and scale, and the height fields' std range (cm)."""

    train_per_class_and_scale: int
    test_per_class_and_scale: int
    scales: list[int]
    patch_size: int
    height_std_cm: list[float]
    albedo_contrast: float
    photo_camera_share: float

    def __post_init__(self) -> None:
        count("train_per_class_and_scale", self.train_per_class_and_scale, 1, MAX_ITEMS)
        count("test_per_class_and_scale", self.test_per_class_and_scale, 1, MAX_ITEMS)
        count("patch_size", self.patch_size, 3, MAX_SIDE)
        positive_range("height_std_cm", self.height_std_cm)
        within("albedo_contrast", self.albedo_contrast, 0.0, 1.0)
        within("photo_camera_share", self.photo_camera_share, 0.0, 1.0)


@dataclass
class SynthesizeSettings:
    """`synthesize`: the embedded default, written in the datasets' public on-disk formats."""

    ade20k: SyntheticADE20KSettings
    opensurfaces: SyntheticOpenSurfacesSettings
    geomat: SyntheticGeoMatSettings


def _fraction_range(key: str, values: list[float], high: float, open_low: bool = False) -> None:
    """A [low, high] range within [0, `high`] (0 itself excluded when open_low)."""
    if len(values) != 2 or not all(math.isfinite(v) for v in values) or not values[0] <= values[1]:
        raise ConfigError(key, f"must be [low, high] with low <= high, got {list(values)}")
    within(f"{key}[0]", values[0], 0.0, high, open_low=open_low)
    within(f"{key}[1]", values[1], 0.0, high, open_low=open_low)


@dataclass
class CameraSplitSettings:
    """`camera_split`: the held-out camera split stage synthesize_camera writes (src/data/synthetic/
    camera_writer.py): how many photos of what size, and the ranges another camera's view and
    rendering are drawn from, uniformly, per photo."""

    images: int
    size: list[int]                    # height, width of the photos
    near_width: list[float]            # share of the scene's width the bottom row sees (< 1: nearer ground)
    far_row: list[float]               # where in the scene the top row looks (0 = the scene's top)
    white_balance: float               # red and blue gains within 1 +- this
    exposure_stops: float              # exposure within +- this many stops
    blur_sigma: list[float]            # px
    noise_std: list[float]             # of the [0, 1] intensities
    jpeg_quality: list[int]

    def __post_init__(self) -> None:
        count("images", self.images, 1, MAX_ITEMS)
        pair("size", self.size, 8)
        _fraction_range("near_width", self.near_width, 1.0, open_low=True)
        _fraction_range("far_row", self.far_row, 0.9)
        within("white_balance", self.white_balance, 0.0, 0.9)
        within("exposure_stops", self.exposure_stops, 0.0, 4.0)
        positive_range("blur_sigma", self.blur_sigma)
        positive_range("noise_std", self.noise_std)
        if len(self.jpeg_quality) != 2 or not 1 <= self.jpeg_quality[0] <= self.jpeg_quality[1] <= 100:
            raise ConfigError("jpeg_quality", f"must be [low, high] within 1..100, got {list(self.jpeg_quality)}")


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
class SelectionSettings:
    """`terrain.selection`: which candidates (images above `min_terrain_fraction`) make the dataset,
    and which classes each source may label (Sec. IV-A.1, App. D.1; src/data/selection.py)."""

    images: int | None                 # images selected in all (the study's 1380); None = every candidate
    balance: str                       # uniform: greedy towards equal class shares | random: a seeded subset
    sources: dict[str, list[str]]      # source -> the terrain classes it labels; its other classes -> unlabelled

    def __post_init__(self) -> None:
        if self.images is not None:
            count("images", self.images, 1, MAX_ITEMS)
        choice("balance", self.balance, BALANCE_RULES)
        if sorted(self.sources) != sorted(TERRAIN_SOURCES):
            raise ConfigError("sources", f"must list each of {', '.join(TERRAIN_SOURCES)}, got {sorted(self.sources)}")
        for source, classes in self.sources.items():
            if not classes or len(set(classes)) != len(classes):
                raise ConfigError(f"sources.{source}", f"{list(classes)} must list one or more classes, each once")
            unknown = [name for name in classes if name not in TERRAIN_CLASSES]
            if unknown:
                known = ", ".join(TERRAIN_CLASSES)
                raise ConfigError(f"sources.{source}", f"unknown class '{unknown[0]}' (known: {known})")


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
    selection: SelectionSettings

    def __post_init__(self) -> None:
        choice("path_class", self.path_class, PATH_CLASSES)
        within("min_terrain_fraction", self.min_terrain_fraction, 0.0, 1.0)
        within("train_fraction", self.train_fraction, 0.0, 1.0, open_low=True, open_high=True)
        count("height", self.height, 8, MAX_SIDE)
        count("width", self.width, 8, MAX_SIDE)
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
    camera: str                          # auto: a patch camera when the principal point is near the centre
    principal_point_tolerance: float     # ... within this share of the patch size
    crop_field: str                      # the field with the crop's position in its photo (photo cameras)
    mm_per_photo_pixel: list[float]      # plausible ground size of one photo pixel: [low, high]
    split_folders: SplitFolders
    histogram_bins: int
    histogram_max_cm: float
    on_bad_file: str

    def __post_init__(self) -> None:
        if not self.scales:
            raise ConfigError("scales", "must list at least one GeoMat scale")
        count("patch_size", self.patch_size, 3, MAX_SIDE)
        count("neighbours", self.neighbours, 3, MAX_NEIGHBOURS)          # a plane fit needs 3 points
        choice("depth_sign", self.depth_sign, (1.0, -1.0))
        positive("depth_to_cm", self.depth_to_cm)
        choice("camera", self.camera, GEOMAT_CAMERAS)
        within("principal_point_tolerance", self.principal_point_tolerance, 0.0, 1.0, open_low=True)
        positive_range("mm_per_photo_pixel", self.mm_per_photo_pixel)
        count("histogram_bins", self.histogram_bins, 1, MAX_REPEATS)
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
