"""The synthetic drives for the CoM policy (Sec. V-C, Fig. 9): on each course the robot rolls over a
ground strip of terrain segments (the default: flat -> rough -> flat, then grass and sand stretches)
and its camera sees one frame per 1/frame_rate_hz s; each frame's ground truth is the segment under
the ROI. `run_drive` puts every frame's ROI through the model and the policy.

NOT the study's experiment (that is a real CENTAURO run on an artificial rough patch). The ground is
rendered with the synthesizer's blocks as the GeoMat patches are (src/data/synthetic/geomat_writer.py):
a multi-octave height field of the segment's height std, the material's texture at reduced contrast,
Lambertian shading (src/data/textures.py) under the course's light, times its exposure. The view
is top-down (no perspective), at traverse.mm_per_pixel, so the texture and relief have the scale of
the roughness training patches (100 px over 400 or 800 mm: 4-8 mm per pixel); the frame is
traverse.frame_size, chosen so that the ROI crop (the reference ROI scaled, Sec. V-B) has the size
the segmentation trained at."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import cv2
import numpy as np

from src.core.config.robot import Course, DriveSettings, Segment
from src.core.errors import ConfigError
from src.data.textures import render_material, shade_height_field
from src.robot.policy import CoMPolicy, PolicySettings, observe, roi_box
from src.robot.scoring import frame_causes, reference_states, rounded, score_course

# Feature sizes (px) and weights of the height-field octaves: those of a 100 px GeoMat patch
# (geomat_writer.height_field: 4, 10, 25, 50 cells across 100 px).
OCTAVES = ((25.0, 0.6), (10.0, 0.8), (4.0, 1.0), (2.0, 1.0))


@dataclass(frozen=True)
class FrameTruth:
    """What is under one frame's ROI: the segment covering most of its rows."""

    segment: str
    terrain: str
    coverage: float          # share of the ROI's rows on that segment (< 1 at a boundary)


class Drive:
    """The rendered ground strip and the camera's positions on it, one per frame.

    Row d of `ground` (uint8, (L, W, 3)) lies d pixels ahead of the start; a frame at position p shows
    rows p .. p+H-1, the nearest at the bottom of the image."""

    def __init__(self, ground: np.ndarray, segment_of_row: np.ndarray, positions: np.ndarray,
                 settings: DriveSettings, course: Course, roi: tuple[int, int, int, int]):
        self.ground, self.segment_of_row, self.positions = ground, segment_of_row, positions
        self.settings, self.course, self.roi = settings, course, roi

    def __len__(self) -> int:
        return len(self.positions)

    def frame(self, index: int) -> np.ndarray:
        """Frame `index`: uint8 (H, W, 3) RGB, far ground at the top."""
        height = self.settings.frame_size[0]
        start = int(self.positions[index])
        return np.ascontiguousarray(self.ground[start:start + height][::-1])

    def truth(self, index: int) -> FrameTruth:
        height = self.settings.frame_size[0]
        top, _, roi_height, _ = self.roi
        start = int(self.positions[index])
        near = start + height - top - roi_height              # ground row at the ROI's bottom edge
        rows = self.segment_of_row[near:near + roi_height]
        counts = np.bincount(rows, minlength=len(self.course.segments))
        best = int(np.argmax(counts))                          # ties: the earlier segment
        segment = self.course.segments[best]
        return FrameTruth(segment.name, segment.terrain, float(counts[best] / roi_height))

    def frames(self) -> Iterator[tuple[int, np.ndarray, FrameTruth]]:
        for index in range(len(self)):
            yield index, self.frame(index), self.truth(index)


def height_field(rng: np.random.Generator, rows: int, cols: int, std_m: float) -> np.ndarray:
    """Multi-octave value noise, standard deviation `std_m`, with the GeoMat patches' feature sizes (px)."""
    field = np.zeros((rows, cols), np.float64)
    for feature_px, weight in OCTAVES:
        cells = (max(2, math.ceil(rows / feature_px)), max(2, math.ceil(cols / feature_px)))
        coarse = rng.standard_normal(cells)
        field += cv2.resize(coarse, (cols, rows), interpolation=cv2.INTER_CUBIC) * weight
    field -= field.mean()
    return field * (std_m / max(field.std(), 1e-12))


def render_segment(rng: np.random.Generator, segment: Segment, rows: int, cols: int,
                   settings: DriveSettings, light: list[float]) -> np.ndarray:
    """One segment's ground, float32 (rows, cols, 3) in [0, 1], as geomat_writer.render_patch shades it."""
    albedo = render_material(segment.material, rows, cols, rng)
    mean_colour = albedo.reshape(-1, 3).mean(axis=0)
    albedo = mean_colour + settings.albedo_contrast * (albedo - mean_colour)
    relief = height_field(rng, rows, cols, segment.height_std_cm / 100.0)
    return shade_height_field(relief, albedo, np.asarray(light), pixel_size=settings.mm_per_pixel / 1000.0)


def build_drive(settings: DriveSettings, course: Course, robot: PolicySettings) -> Drive:
    """Render `course`'s strip and place one frame per 1/frame_rate_hz s at speed_m_s (robot settings)."""
    height, width = settings.frame_size
    lengths = [max(1, round(s.length_m * 1000.0 / settings.mm_per_pixel)) for s in course.segments]
    parts = []
    for index, (segment, rows) in enumerate(zip(course.segments, lengths, strict=True)):
        rng = np.random.default_rng([course.seed, 70, index])
        parts.append(render_segment(rng, segment, rows, width, settings, course.light))
    ground = np.rint(np.clip(np.concatenate(parts) * course.exposure, 0.0, 1.0) * 255.0).astype(np.uint8)
    segment_of_row = np.repeat(np.arange(len(lengths)), lengths)
    step_px = robot.speed_m_s / robot.frame_rate_hz * 1000.0 / settings.mm_per_pixel
    count = math.floor((len(ground) - height) / step_px + 1e-9) + 1 if len(ground) >= height else 0
    if count < 1:
        raise ConfigError(f"traverse.courses.{course.name}.segments",
                          f"the drive ({sum(lengths)} px) is shorter than one frame ({height} px)")
    positions = np.floor(np.arange(count) * step_px + 1e-9).astype(np.int64)
    return Drive(ground, segment_of_row, positions, settings, course, roi_box(settings.frame_size, robot))


def run_drive(drive: Drive, model, policy: CoMPolicy, confidence_threshold: float,
              batch_size: int) -> list[dict]:
    """Every frame's ROI through the model (src.evaluation.confidence.predict) and the policy: one
    record per frame (frame, segment, truth, observation, decision, expected state)."""
    import torch

    from src.evaluation.confidence import predict

    top, left, height, width = drive.roi
    truths = [drive.truth(index) for index in range(len(drive))]
    expected = reference_states([truth.terrain for truth in truths], policy.settings)
    policy.reset()
    records = []
    for start in range(0, len(drive), batch_size):
        indices = range(start, min(start + batch_size, len(drive)))
        crops = np.stack([drive.frame(i)[top:top + height, left:left + width] for i in indices])
        images = torch.from_numpy(crops).permute(0, 3, 1, 2).float().div(255.0)
        with torch.inference_mode():
            labels, roughness = predict(model, images, confidence_threshold)
        for offset, index in enumerate(indices):
            rough_map, label_map = roughness[offset].numpy(), labels[offset].numpy()
            observation = observe(rough_map, label_map, policy.settings)
            decision = policy.step(observation)
            low, median, high = np.percentile(rough_map, (5, 50, 95))
            truth = truths[index]
            records.append({
                "frame": index, "segment": truth.segment, "truth": truth.terrain,
                "truth_coverage": rounded(truth.coverage),
                "observation": {"rough_fraction": rounded(observation.rough_fraction),
                                "deformable_fraction": rounded(observation.deformable_fraction),
                                "mean_roughness_cm": rounded(observation.mean_roughness_cm),
                                "roughness_cm_p05": rounded(float(low)), "roughness_cm_median": rounded(float(median)),
                                "roughness_cm_p95": rounded(float(high)),
                                "class_fractions": {k: rounded(v) for k, v in observation.class_fractions.items()}},
                "decision": {"state": decision.state, "com_height_m": decision.com_height_m,
                             "support_polygon_m2": decision.support_polygon_m2, "terrain": decision.terrain,
                             "reason": decision.reason},
                "expected_state": expected[index]})
    return records


def run_and_score(drive: Drive, model, policy: CoMPolicy, confidence_threshold: float,
                  batch_size: int) -> tuple[list[dict], dict]:
    """`run_drive`, each record with its cause of a wrong state, and the course's metrics (score_course)."""
    records = run_drive(drive, model, policy, confidence_threshold, batch_size)
    for record, cause in zip(records, frame_causes(records), strict=True):
        record["cause"] = cause
    return records, score_course(records, drive.course.seed)
