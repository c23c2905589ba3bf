"""Frames for inference: one image file, a folder of images (sorted by name) or a video file (PyAV).

Each frame is an HxWx3 RGB uint8 array with its index, its origin and its read time; failed frames are
listed in `FrameSource.failed`, non-image entries in `FrameSource.skipped`.
docs/robot.md, "Running the model on images and video", has the rules.
"""

from __future__ import annotations

import stat
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from src.core.errors import DataError
from src.core.files import file_kind
from src.data.images import MAX_PIXELS, read_color_image
from src.sizes import MIN_NETWORK_SIDE

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")
MIN_FRAME_SIDE = MIN_NETWORK_SIDE   # pixels: a smaller frame is smaller than any network input


def quiet_native_logs() -> None:
    """Silence OpenCV's and FFmpeg's own log lines (a corrupt PNG logs "[ERROR:0@...] readHeader ..."
    on stderr before imdecode returns None): the DataErrors here say what went wrong, in one line."""
    import av.logging

    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    av.logging.set_level(None)


@dataclass(frozen=True)
class Frame:
    index: int
    source: str | int          # the image's file name, or the frame's position in the video
    image: np.ndarray          # HxWx3 RGB uint8
    read_ms: float             # reading and decoding the frame
    wait_ms: float | None = None   # read ahead (src.inference.read_ahead): how long the path waited for it


@dataclass
class FrameSource:
    """Frames of one input. `count` is the number of frames announced (a folder's images, a video
    container's frame count when it has one), `skipped` the names in a folder that are not image files,
    `failed` the (source, problem) of each frame that could not be used (filled while iterating),
    `missing` the frames a video announced that never came, `frame_rate_hz` a video's rate."""

    path: Path
    kind: str                                   # "image", "folder" or "video"
    count: int | None
    skipped: list[str] = field(default_factory=list)
    failed: list[tuple[str | int, str]] = field(default_factory=list)
    missing: int = 0
    frame_rate_hz: float | None = None
    _frames: Iterator[Frame] | None = None

    @property
    def dropped(self) -> int:
        """Frames that did not reach the network: failed ones and missing ones."""
        return len(self.failed) + self.missing

    def __iter__(self) -> Iterator[Frame]:
        if self._frames is None:
            raise RuntimeError("a FrameSource is iterated once")
        frames, self._frames = self._frames, None
        return frames


def is_image_file(path: Path) -> bool:
    return path.suffix.lower() in IMAGE_SUFFIXES


def checked_frame(path: Path | str, image: np.ndarray) -> np.ndarray:
    height, width = image.shape[:2]
    if min(height, width) < MIN_FRAME_SIDE:
        raise DataError(path, f"a {width}x{height} frame; frames need at least {MIN_FRAME_SIDE} pixels a side")
    return image


def _timed_image(index: int, path: Path, max_pixels: int) -> Frame:
    started = time.perf_counter()
    image = checked_frame(path, read_color_image(path, max_pixels))
    return Frame(index, path.name, image, (time.perf_counter() - started) * 1e3)


def open_image(path: Path, max_pixels: int = MAX_PIXELS) -> FrameSource:
    """One image file: decoded now, so a corrupt file fails before any output exists."""
    frame = _timed_image(0, path, max_pixels)
    return FrameSource(path, "image", 1, _frames=iter([frame]))


def _first_good(frames: Iterator[Frame], source: FrameSource) -> Iterator[Frame]:
    """`frames` with the first good one read now: a source with none fails before any output exists."""
    first = next(frames, None)
    if first is None:
        failures = f"{len(source.failed)} failed" + (f", the first {source.failed[0][0]}: {source.failed[0][1]}"
                                                     if source.failed else "")
        raise DataError(source.path, f"no usable frame ({failures})")

    def chained() -> Iterator[Frame]:
        yield first
        yield from frames

    return chained()


def open_folder(path: Path, max_pixels: int = MAX_PIXELS) -> FrameSource:
    """The image files directly inside `path`, sorted by name; anything else is counted as skipped,
    and an image that cannot be used is listed as failed while the others go on."""
    try:
        entries = sorted(path.iterdir(), key=lambda entry: entry.name)
    except OSError as error:
        raise DataError(path, f"cannot list the folder ({error.strerror})") from error
    images = [entry for entry in entries if is_image_file(entry) and not entry.is_dir()]
    skipped = [entry.name for entry in entries if entry not in images]
    if not images:
        others = f" ({len(skipped)} other entr{'y' if len(skipped) == 1 else 'ies'}: {', '.join(skipped[:3])}"
        others += ", ...)" if len(skipped) > 3 else ")"
        raise DataError(path, f"no image files ({', '.join(IMAGE_SUFFIXES)}) in the folder"
                              f"{others if skipped else ''}")
    source = FrameSource(path, "folder", len(images), skipped)

    def frames() -> Iterator[Frame]:
        for index, image_path in enumerate(images):
            try:
                yield _timed_image(index, image_path, max_pixels)
            except DataError as error:
                source.failed.append((image_path.name, error.problem))

    source._frames = _first_good(frames(), source)
    return source


def open_video(path: Path, max_pixels: int = MAX_PIXELS) -> FrameSource:
    """A video file through PyAV (FFmpeg); the first good frame is read now, so an empty or undecodable
    video fails before any output exists."""
    import av

    try:
        container = av.open(str(path))
        stream = container.streams.video[0]
    except (av.error.FFmpegError, IndexError, UnicodeDecodeError) as error:
        raise DataError(path, "not an image or a video FFmpeg can open (unknown format, corrupt or empty "
                              f"file: {type(error).__name__})") from error
    width, height = stream.codec_context.width, stream.codec_context.height
    if width * height > max_pixels:
        container.close()
        raise DataError(path, f"declares {width}x{height} pixels a frame, more than the limit of {max_pixels} "
                              "(max_pixels)")
    stream.codec_context.options = {"err_detect": "explode"}   # damage is an error, not concealed garbage
    rate = stream.average_rate or stream.guessed_rate
    source = FrameSource(path, "video", stream.frames or None, frame_rate_hz=float(rate) if rate else None)

    def frames() -> Iterator[Frame]:
        position, started = 0, time.perf_counter()
        try:
            for packet in container.demux(stream):
                try:
                    decoded = packet.decode()
                except av.error.FFmpegError as error:
                    source.failed.append((position, f"does not decode ({error.strerror or type(error).__name__})"))
                    position += 1
                    continue
                for frame in decoded:
                    if frame.is_corrupt:
                        source.failed.append((position, "decoded with errors (corrupt)"))
                    else:
                        image = frame.to_ndarray(format="rgb24")
                        try:
                            yield Frame(position, position, checked_frame(path, image),
                                        (time.perf_counter() - started) * 1e3)
                        except DataError as error:
                            source.failed.append((position, error.problem))
                    position += 1
                    started = time.perf_counter()
        except av.error.FFmpegError as error:
            source.failed.append((position, f"the container cannot be read on ({error.strerror})"))
        finally:
            container.close()
        if source.count is not None:
            source.missing = max(0, source.count - position)

    source._frames = _first_good(frames(), source)
    return source


def open_source(path: str | Path, max_pixels: int = MAX_PIXELS) -> FrameSource:
    """An image file (by extension), a folder of images, or else a video file; images and frames that
    declare more than `max_pixels` pixels are refused before they are decoded."""
    path = Path(path)
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        raise DataError(path, "no such file or folder") from None
    except OSError as error:
        raise DataError(path, f"cannot read it ({error.strerror})") from error
    if stat.S_ISDIR(mode):
        return open_folder(path, max_pixels)
    if not stat.S_ISREG(mode):
        raise DataError(path, f"not a regular file ({file_kind(mode)})")
    if is_image_file(path):
        return open_image(path, max_pixels)
    if path.stat().st_size == 0:
        raise DataError(path, "empty file")
    return open_video(path, max_pixels)
