"""The traverse stage's files (Sec. V-C, Figs. 9 and 10): metrics/traverse.json and one
traverse/<course>.jsonl per course.

Checked as src/core/outputs.py checks every file (pydantic, strict); kept here, beside the robot code, so
that editing them leaves the trainings' code hash (src/train/checkpoint.py) alone."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from typing_extensions import NotRequired, TypedDict

from src.core import paths
from src.core.outputs import Count, State, Terrain, WrongState, output

# Why a frame is in the wrong state (src/robot/scoring.py, frame_causes).
CAUSES = ("segmentation", "roughness_threshold", "roughness_branch", "policy_carry")
Cause = Literal[CAUSES]


def course_decisions(course: str, root: Path = paths.TRAVERSE) -> Path:
    """A course's per-frame record."""
    return Path(root) / f"{course}.jsonl"


@output
class Posture(TypedDict):
    com_height_m: float
    support_polygon_m2: float


Switch = output(TypedDict("Switch", {
    "frame": Count, "from": Terrain, "to": Terrain, "target_state": State,
    "latency_frames": Count | None,           # None: the policy never switched before the next change
    "expected_latency_frames": Count | None}))


@output
class MedianSpread(TypedDict):
    min: float
    median: float
    max: float


@output
class TerrainRoughness(TypedDict):
    frames: Count
    median_cm: MedianSpread
    p95_cm_median: float
    seen_as: dict[Terrain, Count]


@output
class CourseTargets(TypedDict):
    """The application's targets on one course: each met or not."""

    wrong_state_share: bool                   # <= TARGET_WRONG_SHARE of the frames
    no_missed_switch: bool
    bent_latency: bool                        # every switch into bent within TARGET_LATENCY_FRAMES of the reference
    deformable_seen: bool                     # >= TARGET_DEFORMABLE_SEEN of the deformable frames seen so


@output
class CourseMetrics(TypedDict):
    """One course of metrics/traverse.json."""

    seed: Count
    frames: Count
    wrong_state_frames: Count
    wrong_state_share: float
    wrong_state: WrongState
    causes: dict[Cause, Count]                # the wrong-state frames by cause
    toggles: Count
    expected_toggles: Count
    missed_switches: Count                    # changes the reference follows and ours does not
    switches: list[Switch]
    bent_latency_excess_frames: Count | None  # the largest (ours - reference) over the switches into bent
    terrain_accuracy: float
    deformable_seen_share: float | None       # None: no deformable frame on the course
    roughness_by_terrain: dict[Terrain, TerrainRoughness]
    targets: CourseTargets


@output
class ThresholdCalibration(TypedDict):
    """How the deployed model's roughness threshold was chosen (stage export_model, src/robot/threshold.py)."""

    rule: str
    cut_cm: float
    threshold_cm: float
    true_positive_rate: float
    false_positive_rate: float
    pixels: Count
    pixels_above_cut: Count
    predicted_median_cm: dict[Literal["above_cut", "below_cut"], float]


@output
class Threshold(TypedDict):
    cm: float
    source: str                               # where the value came from
    calibration: NotRequired[ThresholdCalibration]


@output
class TraverseMetrics(TypedDict):
    """metrics/traverse.json: the CoM policy over every course (Sec. V-C, Fig. 9/10); the first of
    course_order is the default drive."""

    roughness_threshold: Threshold
    majority_fraction: float
    deformable_fraction: float
    confirm_frames: Count
    hold_frames: Count
    hold_distance_m: float
    speed_m_s: float
    frame_rate_hz: float
    states: dict[State, Posture]
    frame_size: list[int]
    roi: list[int]
    course_order: list[str]                   # as traverse.courses lists them (the file's keys are sorted)
    courses: dict[str, CourseMetrics]


@output
class FrameObservation(TypedDict):
    rough_fraction: float
    deformable_fraction: float
    mean_roughness_cm: float
    roughness_cm_p05: float
    roughness_cm_median: float
    roughness_cm_p95: float
    class_fractions: dict[str, float]


@output
class FrameDecision(TypedDict):
    state: State
    com_height_m: float
    support_polygon_m2: float
    terrain: Terrain
    reason: str


@output
class FrameRecord(TypedDict):
    """One line of traverse/<course>.jsonl: a frame of the drive, and why its state is wrong (or None)."""

    frame: Count
    segment: str
    truth: Terrain
    truth_coverage: float
    observation: FrameObservation
    decision: FrameDecision
    expected_state: State
    cause: Cause | None
