"""The robot sections of params.yaml: `robot`, the CoM policy of CENTAURO (Sec. V-B, V-C), and
`traverse`, the synthetic drives (courses) the traverse stage runs the policy over (Fig. 9).

No training reads these sections, so this file is left out of the trainings' code hash
(src/train/checkpoint.py): editing a course keeps every kept training valid."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from src.core.config.rules import MAX_BATCH, MAX_REPEATS, MAX_SEED, at_least, choice, count, pair, positive, within
from src.core.errors import ConfigError
from src.core.terrain_classes import TERRAIN_CLASSES, TERRAIN_LABELS, TERRAIN_MATERIALS

STATES = ("stretched", "bent")
TERRAINS = ("flat", "rough", "deformable")
COURSE_NAME = re.compile(r"[a-z0-9][a-z0-9_-]{0,63}")       # a course's record is traverse/<name>.jsonl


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
    roughness_threshold_cm: float | None  # None: the deployed model's calibrated one (export_model)
    roughness_cut_cm: float             # the ground truth the calibration separates: the study's 0.3 cm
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
        if self.roughness_threshold_cm is not None:
            at_least("roughness_threshold_cm", self.roughness_threshold_cm, 0.0)
        positive("roughness_cut_cm", self.roughness_cut_cm)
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

    def roi_in(self, frame_shape: tuple[int, int]) -> tuple[int, int, int, int]:
        """(top, left, height, width) of the ROI in a frame of `frame_shape`: the reference ROI scaled
        (Sec. V-B). Edges are scaled and rounded separately, so the box keeps its place
        (bottom-aligned when the reference ROI is) and is at least one pixel in each direction."""
        frame_h, frame_w = int(frame_shape[0]), int(frame_shape[1])
        if frame_h < 1 or frame_w < 1:
            raise ValueError(f"frame shape must be positive, got {tuple(frame_shape)}")
        (ref_h, ref_w), (top, left, height, width) = self.reference_frame, self.roi.box

        def edges(start: int, size: int, reference: int, actual: int) -> tuple[int, int]:
            low = min(math.floor(start * actual / reference + 0.5), actual - 1)
            high = math.floor((start + size) * actual / reference + 0.5)
            return low, max(high, low + 1)

        (row0, row1), (col0, col1) = edges(top, height, ref_h, frame_h), edges(left, width, ref_w, frame_w)
        return row0, col0, row1 - row0, col1 - col0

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
class Course:
    """One drive: its own ground (seed, segments in order) and light. The policy's ground truth is
    each segment's `terrain`."""

    name: str                            # its frames' record: traverse/<name>.jsonl
    seed: int                            # the ground's random draws
    light: list[float]                   # direction towards the light (x right, y down the image, z up)
    exposure: float                      # gain on the shaded ground's brightness (1: as shaded)
    segments: list[Segment]

    def __post_init__(self) -> None:
        if not COURSE_NAME.fullmatch(self.name):
            raise ConfigError("name", f"'{self.name}' must be 1-64 of a-z, 0-9, _ and - (it names a file)")
        count("seed", self.seed, 0, MAX_SEED)
        if len(self.light) != 3 or not all(map(math.isfinite, self.light)) or not self.light[2] > 0:
            raise ConfigError("light", f"must be [x, y, z] with z > 0 (towards the light), got {list(self.light)}")
        within("exposure", self.exposure, 0.25, 4.0)
        if not self.segments:
            raise ConfigError("segments", "must be a non-empty list")


@dataclass
class DriveSettings:
    """`traverse`: how the courses' frames are rendered and fed to the deployed model."""

    frame_size: list[int]                # camera frame (height, width)
    mm_per_pixel: float
    albedo_contrast: float
    courses: list[Course]                # the first is the default drive, the one the report draws
    batch_size: int = 16                 # frames per forward pass

    def __post_init__(self) -> None:
        pair("frame_size", self.frame_size, 8)
        positive("mm_per_pixel", self.mm_per_pixel)
        within("albedo_contrast", self.albedo_contrast, 0.0, 1.0)
        if not self.courses:
            raise ConfigError("courses", "must be a non-empty list")
        names = [course.name for course in self.courses]
        for index, name in enumerate(names):
            if name in names[:index]:
                raise ConfigError(f"courses[{index}].name", f"'{name}' names two courses")
        count("batch_size", self.batch_size, 1, MAX_BATCH)

    def check_against(self, robot: PolicySettings) -> None:
        """Each course is at least one frame long, and each segment covers more than half of the
        ground under the ROI, so that it can be the ground truth (the majority of the ROI's rows) of a
        frame: a shorter one never is."""
        roi_rows = robot.roi_in(self.frame_size)[2]
        for number, course in enumerate(self.courses):
            length_m = sum(segment.length_m for segment in course.segments)
            if length_m * 1000.0 / self.mm_per_pixel < self.frame_size[0]:
                raise ConfigError(f"traverse.courses[{number}].segments",
                                  f"{length_m:g} m in all is shorter than one frame ({self.frame_size[0]} rows "
                                  f"at {self.mm_per_pixel:g} mm)")
            for index, segment in enumerate(course.segments):
                if 2 * segment.length_m * 1000.0 / self.mm_per_pixel <= roi_rows:
                    half = roi_rows * self.mm_per_pixel / 2000.0
                    raise ConfigError(f"traverse.courses[{number}].segments[{index}].length_m",
                                      f"{segment.length_m:g} m is not more than half the ground under the ROI "
                                      f"({half:.3g} m of {roi_rows} rows at {self.mm_per_pixel:g} mm): no frame "
                                      "would see it as its ground truth")
