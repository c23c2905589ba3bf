"""Frames for inference: one image file, a folder of images (sorted by name) or a video file
(OpenCV VideoCapture, FFmpeg backend). Each frame is an HxWx3 RGB uint8 array with its index, where
it came from (the file name, or the frame number in the video) and how long reading it took.

Problems are one-line DataErrors naming the file: a corrupt image, a folder without images, a video
OpenCV cannot open or that has no frame. Files in a folder that are not images (by extension) are
counted and listed in `FrameSource.skipped`, never silently dropped."""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from src.data.images import read_color_image
from src.errors import DataError

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")

# FFmpeg prints its own complaints (e.g. "moov atom not found") straight to stderr, where a bad input
# must be one line; OpenCV's FFmpeg backend reads this level once, when FFmpeg is first used.
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")


def quiet_native_logs() -> None:
    """Silence OpenCV's own log lines (a corrupt PNG logs "[ERROR:0@...] readHeader ..." on stderr
    before imdecode returns None): the DataErrors here say what went wrong, in one line."""
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)


@dataclass(frozen=True)
class Frame:
    index: int
    source: str | int          # the image's file name, or the frame number in the video
    image: np.ndarray          # HxWx3 RGB uint8
    read_ms: float             # reading and decoding the frame
    wait_ms: float | None = None   # read ahead (src.inference.read_ahead): how long the path waited for it


@dataclass
class FrameSource:
    """Frames of one input. `count` is the number of frames (a video's is the container's estimate),
    `skipped` the names in a folder that are not image files, `frame_rate_hz` a video's rate."""

    path: Path
    kind: str                                   # "image", "folder" or "video"
    count: int | None
    skipped: list[str] = field(default_factory=list)
    frame_rate_hz: float | None = None
    _frames: Iterator[Frame] | None = None

    def __iter__(self) -> Iterator[Frame]:
        if self._frames is None:
            raise RuntimeError("a FrameSource is iterated once")
        frames, self._frames = self._frames, None
        return frames


def is_image_file(path: Path) -> bool:
    return path.suffix.lower() in IMAGE_SUFFIXES


def _timed_image(index: int, path: Path) -> Frame:
    started = time.perf_counter()
    image = read_color_image(path)
    return Frame(index, path.name, image, (time.perf_counter() - started) * 1e3)


def _image_frames(paths: list[Path]) -> Iterator[Frame]:
    for index, path in enumerate(paths):
        yield _timed_image(index, path)


def open_image(path: Path) -> FrameSource:
    """One image file: decoded now, so a corrupt file fails before any output exists."""
    frame = _timed_image(0, path)
    return FrameSource(path, "image", 1, _frames=iter([frame]))


def open_folder(path: Path) -> FrameSource:
    """The image files directly inside `path`, sorted by name; anything else is counted as skipped."""
    try:
        entries = sorted(path.iterdir(), key=lambda entry: entry.name)
    except OSError as error:
        raise DataError(path, f"cannot list the folder ({error.strerror})") from error
    images = [entry for entry in entries if entry.is_file() and is_image_file(entry)]
    skipped = [entry.name for entry in entries if entry not in images]
    if not images:
        others = f" ({len(skipped)} other entr{'y' if len(skipped) == 1 else 'ies'}: {', '.join(skipped[:3])}"
        others += ", ...)" if len(skipped) > 3 else ")"
        raise DataError(path, f"no image files ({', '.join(IMAGE_SUFFIXES)}) in the folder"
                              f"{others if skipped else ''}")
    # decode the first one now: a folder of unreadable images fails before any output exists
    first = _timed_image(0, images[0])

    def frames() -> Iterator[Frame]:
        yield first
        for index, image_path in enumerate(images[1:], start=1):
            yield _timed_image(index, image_path)

    return FrameSource(path, "folder", len(images), skipped, _frames=frames())


def open_video(path: Path) -> FrameSource:
    """A video file through OpenCV's FFmpeg backend; the first frame is read now, so an empty or
    undecodable video fails before any output exists."""
    capture = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG)
    if not capture.isOpened():
        capture.release()
        raise DataError(path, "not an image or a video OpenCV can open (unknown format, corrupt or empty file)")
    count = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
    rate = float(capture.get(cv2.CAP_PROP_FPS)) or None
    started = time.perf_counter()
    ok, first = capture.read()
    first_ms = (time.perf_counter() - started) * 1e3
    if not ok or first is None:
        capture.release()
        raise DataError(path, "video without a readable frame (empty or corrupt)")

    def frames() -> Iterator[Frame]:
        try:
            image, read_ms, index = first, first_ms, 0
            while True:
                converted = time.perf_counter()
                rgb = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
                yield Frame(index, index, rgb, read_ms + (time.perf_counter() - converted) * 1e3)
                started = time.perf_counter()
                ok, image = capture.read()
                read_ms, index = (time.perf_counter() - started) * 1e3, index + 1
                if not ok or image is None:
                    return
        finally:
            capture.release()

    return FrameSource(path, "video", count if count > 0 else None, frame_rate_hz=rate, _frames=frames())


def open_source(path: str | Path) -> FrameSource:
    """An image file (by extension), a folder of images, or else a video file."""
    path = Path(path)
    if not path.exists():
        raise DataError(path, "no such file or folder")
    if path.is_dir():
        return open_folder(path)
    if is_image_file(path):
        return open_image(path)
    if path.stat().st_size == 0:
        raise DataError(path, "empty file")
    return open_video(path)
