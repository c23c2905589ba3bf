"""A course as a camera looking ahead and down would see it (Sec. V-B: the robot's camera), instead
of the top-down view of src/robot/drive.py.

Each frame samples a window of the ground strip ahead through the projective map of the held-out
camera split (src/data/synthetic/camera_writer.py, `ground_view`): the frame's top row sees the
window's far end across its whole width, the bottom row the middle `near_width` of its near end,
magnified. A frame's ground truth is the segment under most of the ROI's pixels, each pixel at the
ground row it sees, so the ROI's far rows count for more ground, as in a real camera."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from src.data import portable_math as pm
from src.data.synthetic.camera_writer import ground_view
from src.robot.drive import Drive, FrameTruth


@dataclass(frozen=True)
class GroundCamera:
    near_width: float = 0.625    # share of the window's width the bottom row sees (the camera split's middle)
    far_row: float = 0.15        # the window's row, as a share of its length, that the top row sees
    depth: float = 2.0           # the window's length in frame heights: how far ahead the camera sees

    def __post_init__(self) -> None:
        if not (0.0 < self.near_width <= 1.0 and 0.0 <= self.far_row < 1.0 and self.depth >= 1.0):
            raise ValueError(f"near_width in (0, 1], far_row in [0, 1) and depth >= 1, got {self}")


class PerspectiveDrive(Drive):
    """`drive`'s frames through `camera`: the same ground, positions (those whose window fits the
    strip), ROI and model input size."""

    def __init__(self, drive: Drive, camera: GroundCamera):
        height, width = drive.settings.frame_size
        self.window = round(camera.depth * height)
        positions = drive.positions[drive.positions + self.window <= len(drive.ground)]
        super().__init__(drive.ground, drive.segment_of_row, positions, drive.settings, drive.course, drive.roi)
        self.sx, sy = ground_view(height, width, camera.near_width, camera.far_row)
        self.sy = (sy + 0.5) * (self.window / height) - 0.5          # rows of the window, far end first
        top, left, roi_height, roi_width = drive.roi
        window_row = np.clip(np.floor(self.sy[top:top + roi_height, left:left + roi_width] + 0.5), 0,
                             self.window - 1).astype(np.intp)
        self.roi_ground_offset = (self.window - 1 - window_row).ravel()   # ground rows ahead of the frame's start

    def frame(self, index: int) -> np.ndarray:
        start = int(self.positions[index])
        window = self.ground[start:start + self.window][::-1].astype(np.float32) / np.float32(255.0)
        channels = [pm.sample(window[..., channel], self.sx, self.sy, cubic=False) for channel in range(3)]
        return np.rint(np.clip(np.stack(channels, axis=-1), 0.0, 1.0) * 255.0).astype(np.uint8)

    def truth(self, index: int) -> FrameTruth:
        segments = self.segment_of_row[int(self.positions[index]) + self.roi_ground_offset]
        counts = np.bincount(segments, minlength=len(self.course.segments))
        best = int(np.argmax(counts))                                 # ties: the earlier segment
        segment = self.course.segments[best]
        return FrameTruth(segment.name, segment.terrain, float(counts[best] / segments.size))
