"""The CoM-height / support-polygon policy of CENTAURO (Sec. V-C, Figs. 9 and 10).

Per frame, the ROI in front of the front wheels (Sec. V-B: the bottom 192x384 crop of a 256x512
frame) is summarised (`observe`) and classified: "rough" when the majority of its pixels exceed the
roughness threshold on the model's output (0.3 cm, Sec. V-C and its footnote 2); "deformable" when
most of it is sand or grass, where roughness means little and the class decides (Sec. V intro:
"roughness is not very much applicable to non-rigid terrain ... the implicit knowledge associated
with a terrain class enables better decision making"); else "flat".

The robot goes bent (low CoM, large support polygon) on rough AND on deformable terrain: Sec. V-C
shows that the large support polygon is the stable configuration (fewer contact losses) and costs
only energy, so on terrain whose unevenness the model cannot measure (wheels sink, the support
shifts) bent is the conservative choice. `CoMPolicy` adds the hysteresis: flat -> bent only after
`confirm_frames` non-flat frames in a row (single noisy frames do not toggle), and after non-flat ->
flat it keeps rolling bent for hold_distance_m / speed_m_s seconds ("the robot is allowed to roll
for a certain duration after the transition from rough to flat is detected", Sec. V-C)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from src.data.labels import TERRAIN_LABELS, UNLABELLED
from src.errors import ConfigError

STATES = ("stretched", "bent")
TERRAINS = ("flat", "rough", "deformable")


@dataclass(frozen=True)
class PolicySettings:
    """The `robot:` config section, checked (Sec. V-B, V-C)."""

    reference_frame: tuple[int, int]          # (H, W) the ROI is given in
    roi: tuple[int, int, int, int]            # (top, left, height, width) in the reference frame
    roughness_threshold_cm: float
    majority_fraction: float
    deformable_classes: tuple[str, ...]
    deformable_fraction: float
    confirm_frames: int
    hold_distance_m: float
    speed_m_s: float
    frame_rate_hz: float
    states: dict[str, tuple[float, float]]    # state -> (com_height_m, support_polygon_m2)

    @property
    def hold_frames(self) -> int:
        """Frames to stay bent after non-flat -> flat: ceil(distance / speed * rate), Sec. V-C."""
        return math.ceil(self.hold_distance_m / self.speed_m_s * self.frame_rate_hz - 1e-9)

    @property
    def deformable_labels(self) -> tuple[int, ...]:
        return tuple(TERRAIN_LABELS.index(name) for name in self.deformable_classes)

    @classmethod
    def from_params(cls, robot: dict) -> PolicySettings:
        """Read and check the `robot:` section; a bad value is a ConfigError naming robot.<key>."""
        if not isinstance(robot, dict):
            raise ConfigError("robot", "must be a mapping")

        def get(key: str):
            if key not in robot:
                raise ConfigError(f"robot.{key}", "missing")
            return robot[key]

        def number(key: str, low: float, high: float = math.inf, low_open: bool = False,
                   high_open: bool = False) -> float:
            value = get(key)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ConfigError(f"robot.{key}", f"must be a number, got {value!r}")
            if value < low or (low_open and value == low) or value > high or (high_open and value == high):
                left, right = "(" if low_open else "[", ")" if high_open else "]"
                raise ConfigError(f"robot.{key}", f"must be in {left}{low}, {high}{right}, got {value}")
            return float(value)

        frame = get("reference_frame")
        if (not isinstance(frame, list | tuple) or len(frame) != 2
                or not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in frame)):
            raise ConfigError("robot.reference_frame", f"must be [height, width] of positive integers, got {frame!r}")
        roi = get("roi")
        keys = ("top", "left", "height", "width")
        if not isinstance(roi, dict) or set(roi) != set(keys) or not all(
                isinstance(roi[k], int) and not isinstance(roi[k], bool) for k in keys):
            raise ConfigError("robot.roi", f"must be {{top, left, height, width}} integers, got {roi!r}")
        top, left, height, width = (roi[k] for k in keys)
        if top < 0 or left < 0 or height < 1 or width < 1 or top + height > frame[0] or left + width > frame[1]:
            raise ConfigError("robot.roi", f"{roi} does not lie inside reference_frame {list(frame)}")
        classes = get("deformable_classes")
        if not isinstance(classes, list | tuple) or not all(c in TERRAIN_LABELS[:UNLABELLED] for c in classes):
            raise ConfigError("robot.deformable_classes",
                              f"must list terrain classes of {list(TERRAIN_LABELS[:UNLABELLED])}, got {classes!r}")
        confirm = get("confirm_frames")
        if isinstance(confirm, bool) or not isinstance(confirm, int) or confirm < 1:
            raise ConfigError("robot.confirm_frames", f"must be an integer >= 1, got {confirm!r}")
        states = get("states")
        if not isinstance(states, dict) or set(states) != set(STATES):
            raise ConfigError("robot.states", f"must define exactly {list(STATES)}, got {states!r}")
        parsed = {}
        for name in STATES:
            entry = states[name]
            values = [entry.get(k) if isinstance(entry, dict) else None for k in ("com_height_m", "support_polygon_m2")]
            if not all(isinstance(v, int | float) and not isinstance(v, bool) and v > 0 for v in values):
                raise ConfigError(f"robot.states.{name}",
                                  f"needs positive com_height_m and support_polygon_m2, got {entry!r}")
            parsed[name] = (float(values[0]), float(values[1]))
        if not parsed["bent"][0] < parsed["stretched"][0]:
            raise ConfigError("robot.states.bent", "com_height_m must be below the stretched one (Sec. V-C)")
        return cls(reference_frame=(int(frame[0]), int(frame[1])), roi=(top, left, height, width),
                   roughness_threshold_cm=number("roughness_threshold_cm", 0.0),
                   majority_fraction=number("majority_fraction", 0.0, 1.0, high_open=True),
                   deformable_classes=tuple(classes),
                   deformable_fraction=number("deformable_fraction", 0.0, 1.0, high_open=True),
                   confirm_frames=confirm,
                   hold_distance_m=number("hold_distance_m", 0.0),
                   speed_m_s=number("speed_m_s", 0.0, low_open=True),
                   frame_rate_hz=number("frame_rate_hz", 0.0, low_open=True),
                   states=parsed)


def roi_box(frame_shape: tuple[int, int], settings: PolicySettings) -> tuple[int, int, int, int]:
    """(top, left, height, width) of the ROI in a frame of `frame_shape`: the reference ROI scaled (Sec. V-B).

    Edges are scaled and rounded separately, so the box keeps its place (bottom-aligned when the
    reference ROI is) and is at least one pixel in each direction."""
    frame_h, frame_w = int(frame_shape[0]), int(frame_shape[1])
    if frame_h < 1 or frame_w < 1:
        raise ValueError(f"frame shape must be positive, got {frame_shape}")
    ref_h, ref_w = settings.reference_frame
    top, left, height, width = settings.roi

    def edges(start: int, size: int, reference: int, actual: int) -> tuple[int, int]:
        low = math.floor(start * actual / reference + 0.5)
        high = math.floor((start + size) * actual / reference + 0.5)
        low = min(low, actual - 1)
        return low, max(high, low + 1)

    row0, row1 = edges(top, height, ref_h, frame_h)
    col0, col1 = edges(left, width, ref_w, frame_w)
    return row0, col0, row1 - row0, col1 - col0


@dataclass(frozen=True)
class Observation:
    """What one frame's ROI shows (Sec. V-C)."""

    rough_fraction: float                 # share of valid ROI pixels with roughness > threshold
    deformable_fraction: float            # share of ROI pixels labelled a deformable class
    mean_roughness_cm: float
    class_fractions: dict[str, float]     # terrain class name (and "unlabelled") -> share of ROI pixels


def observe(roughness_cm: np.ndarray, labels: np.ndarray, settings: PolicySettings) -> Observation:
    """Summarise one ROI crop: roughness (H, W) in cm (NaN = invalid) and labels (H, W) 0..6."""
    roughness_cm = np.asarray(roughness_cm)
    if not np.issubdtype(roughness_cm.dtype, np.floating):
        roughness_cm = roughness_cm.astype(np.float64)
    labels = np.asarray(labels)
    if roughness_cm.ndim != 2 or roughness_cm.shape != labels.shape or roughness_cm.size == 0:
        raise ValueError(f"roughness {roughness_cm.shape} and labels {labels.shape} must be the same non-empty (H, W)")
    valid = np.isfinite(roughness_cm)
    values = roughness_cm[valid]
    threshold = roughness_cm.dtype.type(settings.roughness_threshold_cm)     # compared in the map's precision
    rough = float(np.count_nonzero(values > threshold) / values.size) if values.size else 0.0
    mean = float(values.mean(dtype=np.float64)) if values.size else 0.0
    counts = np.bincount(labels.astype(np.int64).ravel().clip(0, UNLABELLED), minlength=len(TERRAIN_LABELS))
    fractions = {name: float(counts[i] / labels.size) for i, name in enumerate(TERRAIN_LABELS)}
    deformable = float(sum(counts[i] for i in settings.deformable_labels) / labels.size)
    return Observation(rough_fraction=rough, deformable_fraction=deformable, mean_roughness_cm=mean,
                       class_fractions=fractions)


def classify(observation: Observation, settings: PolicySettings) -> str:
    """"deformable" (the class decides, checked first), "rough" (majority above threshold) or "flat"."""
    if observation.deformable_fraction > settings.deformable_fraction:
        return "deformable"
    if observation.rough_fraction > settings.majority_fraction:
        return "rough"
    return "flat"


@dataclass(frozen=True)
class Decision:
    """One frame's output of the policy."""

    state: str                 # "stretched" | "bent"
    com_height_m: float
    support_polygon_m2: float
    terrain: str               # what this frame looked like: "flat" | "rough" | "deformable"
    reason: str                # one short human-readable line


class CoMPolicy:
    """Stateful stretched/bent controller with hysteresis and hold time (Sec. V-C)."""

    def __init__(self, settings: PolicySettings):
        self.settings = settings
        self.reset()

    def reset(self) -> None:
        """Back to the start: stretched, no streak, no hold."""
        self.state = "stretched"
        self._non_flat_streak = 0
        self._flat_since_bent = 0

    def step(self, observation: Observation) -> Decision:
        """The decision for the next frame."""
        terrain = classify(observation, self.settings)
        confirm, hold = self.settings.confirm_frames, self.settings.hold_frames
        if terrain != "flat":
            self._non_flat_streak += 1
            self._flat_since_bent = 0
            if self.state == "bent":
                reason = f"{terrain}: stay bent"
            elif self._non_flat_streak >= confirm:
                self.state = "bent"
                reason = f"{terrain} for {self._non_flat_streak} frame(s): lower the CoM"
            else:
                reason = f"{terrain} for {self._non_flat_streak}/{confirm} frame(s): confirming"
        else:
            self._non_flat_streak = 0
            if self.state == "bent":
                self._flat_since_bent += 1
                if self._flat_since_bent > hold:
                    self.state = "stretched"
                    reason = f"flat for {self._flat_since_bent - 1} frame(s), hold over: stretch"
                else:
                    reason = f"flat, holding bent {self._flat_since_bent}/{hold}"
            else:
                reason = "flat: stay stretched"
        com, polygon = self.settings.states[self.state]
        return Decision(state=self.state, com_height_m=com, support_polygon_m2=polygon, terrain=terrain,
                        reason=reason)


def com_decision(roughness_cm: np.ndarray, labels: np.ndarray, robot: dict | PolicySettings) -> dict:
    """One frame's stateless decision (DESIGN.md's API): the state a fresh policy with confirm_frames=1 takes."""
    settings = robot if isinstance(robot, PolicySettings) else PolicySettings.from_params(robot)
    observation = observe(roughness_cm, labels, settings)
    terrain = classify(observation, settings)
    state = "stretched" if terrain == "flat" else "bent"
    com, polygon = settings.states[state]
    return {"state": state, "com_height_m": com, "support_polygon_m2": polygon, "terrain": terrain,
            "rough_fraction": observation.rough_fraction, "deformable_fraction": observation.deformable_fraction,
            "mean_roughness_cm": observation.mean_roughness_cm}
