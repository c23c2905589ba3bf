"""The robot sections of params.yaml: `robot`, the CoM policy of CENTAURO (Sec. V-B, V-C), and
`traverse`, the synthetic drive the traverse stage runs the policy over (Fig. 9)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from src.config.rules import MAX_BATCH, MAX_REPEATS, at_least, choice, count, pair, positive, within
from src.errors import ConfigError
from src.terrain_classes import TERRAIN_CLASSES, TERRAIN_LABELS, TERRAIN_MATERIALS

STATES = ("stretched", "bent")
TERRAINS = ("flat", "rough", "deformable")


@dataclass
class RoiSettings:
    """The region in front of the front wheels, in the reference frame (Sec. V-B)."""

    top: int
    left: int
    height: int
    width: int

    @property
    def box(self) -> tuple[int, int, int, int]:
        return self.top, self.left, self.height, self.width


@dataclass
class PostureSettings:
    """One CoM state: its height and the support polygon's area (Sec. V-C)."""

    com_height_m: float
    support_polygon_m2: float

    def __post_init__(self) -> None:
        positive("com_height_m", self.com_height_m)
        positive("support_polygon_m2", self.support_polygon_m2)


@dataclass
class PolicySettings:
    """`robot`: the ROI, the rough / deformable rule and the hysteresis of the CoM policy."""

    reference_frame: list[int]          # (height, width) the ROI is given in
    roi: RoiSettings
    roughness_threshold_cm: float
    majority_fraction: float
    deformable_classes: list[str]
    deformable_fraction: float
    confirm_frames: int
    hold_distance_m: float
    speed_m_s: float
    frame_rate_hz: float
    states: dict[str, PostureSettings]

    def __post_init__(self) -> None:
        pair("reference_frame", self.reference_frame)
        top, left, height, width = self.roi.box
        if top < 0 or left < 0 or height < 1 or width < 1 or top + height > self.reference_frame[0] \
                or left + width > self.reference_frame[1]:
            raise ConfigError("roi", f"{self.roi.box} does not lie inside reference_frame {list(self.reference_frame)}")
        at_least("roughness_threshold_cm", self.roughness_threshold_cm, 0.0)
        within("majority_fraction", self.majority_fraction, 0.0, 1.0, open_high=True)
        for name in self.deformable_classes:
            choice("deformable_classes", name, TERRAIN_CLASSES)
        within("deformable_fraction", self.deformable_fraction, 0.0, 1.0, open_high=True)
        count("confirm_frames", self.confirm_frames, 1, MAX_REPEATS)
        at_least("hold_distance_m", self.hold_distance_m, 0.0)
        positive("speed_m_s", self.speed_m_s)
        positive("frame_rate_hz", self.frame_rate_hz)
        if sorted(self.states) != sorted(STATES):
            raise ConfigError("states", f"must define exactly {list(STATES)}, got {sorted(self.states)}")
        if not self.states["bent"].com_height_m < self.states["stretched"].com_height_m:
            raise ConfigError("states.bent", "com_height_m must be below the stretched one (Sec. V-C)")

    @property
    def hold_frames(self) -> int:
        """Frames to stay bent after non-flat -> flat: ceil(distance / speed * rate), Sec. V-C."""
        return math.ceil(self.hold_distance_m / self.speed_m_s * self.frame_rate_hz - 1e-9)

    @property
    def deformable_labels(self) -> tuple[int, ...]:
        return tuple(TERRAIN_LABELS.index(name) for name in self.deformable_classes)


@dataclass
class Segment:
    """One stretch of the drive: what it is (the ground truth), what it looks like, how long it is."""

    name: str
    terrain: str            # flat | rough | deformable: what the policy should react to
    material: str           # a terrain texture of src/data/textures.py
    length_m: float
    height_std_cm: float    # standard deviation of the relief

    def __post_init__(self) -> None:
        choice("terrain", self.terrain, TERRAINS)
        choice("material", self.material, TERRAIN_MATERIALS)
        positive("length_m", self.length_m)
        positive("height_std_cm", self.height_std_cm)


@dataclass
class DriveSettings:
    """`traverse`: how the drive's frames are rendered and fed to the deployed model."""

    frame_size: list[int]                # camera frame (height, width)
    mm_per_pixel: float
    albedo_contrast: float
    light: list[float]                   # direction towards the light (x right, y down the image, z up)
    segments: list[Segment]
    batch_size: int = 16                 # frames per forward pass

    def __post_init__(self) -> None:
        pair("frame_size", self.frame_size, 8)
        positive("mm_per_pixel", self.mm_per_pixel)
        within("albedo_contrast", self.albedo_contrast, 0.0, 1.0)
        if len(self.light) != 3 or not self.light[2] > 0:
            raise ConfigError("light", f"must be [x, y, z] with z > 0 (towards the light), got {list(self.light)}")
        if not self.segments:
            raise ConfigError("segments", "must be a non-empty list")
        count("batch_size", self.batch_size, 1, MAX_BATCH)
