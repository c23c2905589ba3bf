"""One camera frame through the robot's path (thesis Sec. V-B/V-C): crop the region of interest in
front of the front wheels (the bottom 192x384 of a 256x512 frame, scaled for other frame sizes:
src.robot.policy.roi_box), resize it to the network's input size (any size: the networks are fully
convolutional), predict labels and roughness, summarise the ROI and step the stateful CoM policy.

`Pipeline.process(frame)` returns the frame's JSON record (schema in `FRAME_RECORD_KEYS`, documented
in docs/robot.md) and the pictures the CLI writes. Its latency: read (decoding the frame), wait (how
long the path waited for it: the read time, or less when the frame was read ahead while the network
worked on the last one, src.inference.read_ahead), network, policy, and total = wait + network + policy,
what the frame costs the path."""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Protocol

import cv2
import numpy as np

from src.core.errors import DataError
from src.inference.sources import Frame
from src.robot.policy import CoMPolicy, PolicySettings, observe, roi_box
from src.sizes import ROBOT_INPUT

FRAME_RECORD_KEYS = ("frame", "source", "roi", "class_fractions", "roughness_cm", "decision", "latency_ms")


class Backend(Protocol):
    name: str
    network: str
    threshold: float

    def predict(self, images: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


@dataclass(frozen=True)
class FrameResult:
    record: dict               # the frame's JSON line
    network_input: np.ndarray  # the ROI resized to the network's size, HxWx3 RGB uint8
    labels: np.ndarray         # (H, W) 0..6
    roughness_cm: np.ndarray   # (H, W)


def crop_roi(image: np.ndarray, settings: PolicySettings) -> tuple[np.ndarray, tuple[int, int, int, int]]:
    """The ROI of `image` (HxWx3) and its box (top, left, height, width) in the frame."""
    top, left, height, width = roi_box(image.shape[:2], settings)
    return image[top:top + height, left:left + width], (top, left, height, width)


def resize(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """`image` at (height, width) `size`: area averaging to shrink (as build_terrain resized the
    training images), bilinear to enlarge; unchanged when it has that size already."""
    height, width = size
    if image.shape[:2] == (height, width):
        return image
    shrink = height * width < image.shape[0] * image.shape[1]
    return cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)


def to_network_input(image: np.ndarray) -> np.ndarray:
    """HxWx3 RGB uint8 -> (1, 3, H, W) float32 in [0, 1], as the networks were trained (pixel / 255)."""
    return np.ascontiguousarray(image.transpose(2, 0, 1)[None], dtype=np.float32) / np.float32(255.0)


def roughness_summary(roughness_cm: np.ndarray, rough_fraction: float) -> dict:
    """Mean, median, 90th percentile and max of the ROI's roughness (cm), and the policy's share of
    pixels above its threshold."""
    values = roughness_cm[np.isfinite(roughness_cm)].astype(np.float64)
    if values.size == 0:
        return {"mean": None, "p50": None, "p90": None, "max": None, "rough_fraction": float(rough_fraction)}
    p50, p90 = np.percentile(values, [50, 90])
    return {"mean": round(float(values.mean()), 5), "p50": round(float(p50), 5), "p90": round(float(p90), 5),
            "max": round(float(values.max()), 5), "rough_fraction": round(float(rough_fraction), 5)}


class Pipeline:
    """The per-frame path with its state (the CoM policy's hysteresis) over one stream."""

    def __init__(self, backend: Backend, settings: PolicySettings, size: tuple[int, int] = ROBOT_INPUT):
        if min(size) < 1:
            raise ValueError(f"the network input size must be positive, got {size}")
        self.backend, self.settings, self.size = backend, settings, tuple(size)
        self.policy = CoMPolicy(settings)

    def process(self, frame: Frame) -> FrameResult:
        started = time.perf_counter()
        roi, box = crop_roi(frame.image, self.settings)
        network_input = resize(roi, self.size)
        labels, roughness = self.backend.predict(to_network_input(network_input))
        labels, roughness = labels[0], roughness[0]
        if not np.isfinite(roughness).all():      # garbage never reaches the policy
            raise DataError(str(frame.source), "the network's roughness is not finite on this frame")
        predicted = time.perf_counter()
        observation = observe(roughness, labels, self.settings)
        decision = self.policy.step(observation)
        decided = time.perf_counter()
        network_ms, policy_ms = (predicted - started) * 1e3, (decided - predicted) * 1e3
        wait_ms = frame.read_ms if frame.wait_ms is None else frame.wait_ms
        record = {
            "frame": frame.index, "source": frame.source, "roi": [int(value) for value in box],
            "class_fractions": {name: round(float(share), 5) for name, share in observation.class_fractions.items()},
            "roughness_cm": roughness_summary(roughness, observation.rough_fraction),
            "decision": dataclasses.asdict(decision),
            "latency_ms": {"read": round(frame.read_ms, 3), "wait": round(wait_ms, 3), "network": round(network_ms, 3),
                           "policy": round(policy_ms, 3), "total": round(wait_ms + network_ms + policy_ms, 3)},
        }
        return FrameResult(record, network_input, labels, roughness)
