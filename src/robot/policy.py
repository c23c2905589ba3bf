"""The CoM-height / support-polygon policy of CENTAURO (Sec. V-C, Figs. 9 and 10): each frame's ROI
is observed, classified flat, rough or deformable, and the stateful CoMPolicy bends or stretches with
hysteresis (robot.confirm_frames, robot.hold_distance_m). docs/robot.md gives the rule and its reasons."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from src.core.config import as_settings
from src.core.config.robot import STATES, TERRAINS, PolicySettings
from src.core.errors import ConfigError, DataError
from src.core.terrain_classes import TERRAIN_LABELS, UNLABELLED

__all__ = ["STATES", "TERRAINS", "CoMPolicy", "Decision", "Observation", "PolicySettings", "classify",
           "com_decision", "observe", "roi_box", "with_threshold"]


def with_threshold(settings: PolicySettings, model_metadata: Mapping, model: str) -> tuple[PolicySettings, dict]:
    """The settings with their roughness threshold decided, and where it came from:
    robot.roughness_threshold_cm when set, else the calibration that stage export_model stored in the
    deployed model `model` (src/robot/threshold.py)."""
    if settings.roughness_threshold_cm is not None:
        return settings, {"cm": settings.roughness_threshold_cm, "source": "robot.roughness_threshold_cm"}
    calibration = model_metadata.get("roughness_threshold")
    value = calibration.get("threshold_cm") if isinstance(calibration, Mapping) else None
    if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
        raise DataError(model, "holds no calibrated roughness threshold (stage export_model writes one): "
                               "set robot.roughness_threshold_cm")
    threshold = {"cm": float(value), "source": f"calibrated on the val split ({model})",
                 "calibration": dict(calibration)}
    return replace(settings, roughness_threshold_cm=float(value)), threshold


def roi_box(frame_shape: tuple[int, int], settings: PolicySettings) -> tuple[int, int, int, int]:
    """(top, left, height, width) of the ROI in a frame of `frame_shape`: the reference ROI scaled (Sec. V-B)."""
    return settings.roi_in(frame_shape)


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
    if settings.roughness_threshold_cm is None:
        raise ConfigError("robot.roughness_threshold_cm", "is null (the deployed model's calibrated threshold), "
                                                          "but no model's threshold was applied (with_threshold)")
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
        posture = self.settings.states[self.state]
        return Decision(state=self.state, com_height_m=posture.com_height_m,
                        support_polygon_m2=posture.support_polygon_m2, terrain=terrain, reason=reason)


def com_decision(roughness_cm: np.ndarray, labels: np.ndarray, robot: PolicySettings | Mapping) -> dict:
    """One frame's stateless decision: the state a fresh policy with confirm_frames=1 takes. `robot`
    is the `robot` section as a plain mapping, an OmegaConf DictConfig or PolicySettings, converted
    here, at this public boundary, once."""
    settings = as_settings(PolicySettings, robot, "robot")
    observation = observe(roughness_cm, labels, settings)
    terrain = classify(observation, settings)
    state = "stretched" if terrain == "flat" else "bent"
    posture = settings.states[state]
    return {"state": state, "com_height_m": posture.com_height_m, "support_polygon_m2": posture.support_polygon_m2,
            "terrain": terrain,
            "rough_fraction": observation.rough_fraction, "deformable_fraction": observation.deformable_fraction,
            "mean_roughness_cm": observation.mean_roughness_cm}
