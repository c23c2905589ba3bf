"""Reading and writing image files with OpenCV, with one-line errors that name the file.

Paths go through NumPy buffers (`cv2.imdecode`/`cv2.imencode`), so non-ASCII paths work too.
"""

from __future__ import annotations

import struct
from pathlib import Path

import cv2
import numpy as np

from src.atomic import write_bytes
from src.errors import DataError

_JPEG_START, _JPEG_SCAN, _JPEG_END = b"\xff\xd8", b"\xff\xda", b"\xff\xd9"


def _read_bytes(path: Path) -> bytes:
    try:
        data = path.read_bytes()
    except OSError as error:
        raise DataError(path, f"cannot read file ({error.strerror})") from error
    if not data:
        raise DataError(path, "empty file")
    return data


def read_color_image(path: str | Path) -> np.ndarray:
    """An 8-bit image file as an HxWx3 RGB uint8 array, on the pixel grid it is stored in; corrupt or
    truncated files raise DataError.

    An EXIF orientation tag is not applied (OpenCV applies it by default): annotations are drawn on
    the stored grid (OpenSurfaces' photos are Flickr originals with their EXIF kept), so a photo
    rotated on reading would lose its alignment with its label."""
    path = Path(path)
    data = _read_bytes(path)
    if data.startswith(_JPEG_START) and data.rfind(_JPEG_END) < data.rfind(_JPEG_SCAN):
        # libjpeg decodes a truncated JPEG with a grey bottom and only a warning: refuse it here.
        # The end-of-image marker must follow the last scan (bytes after it are allowed; 0xFF in
        # coded data is byte-stuffed, so the marker cannot occur inside a scan).
        raise DataError(path, "truncated JPEG (no end-of-image marker after the last scan)")
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION)
    if image is None:
        raise DataError(path, "not a readable image (corrupt or unknown format)")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def read_label_png(path: str | Path, channels: int) -> np.ndarray:
    """A label PNG exactly as stored: HxW uint8 for 1 channel, HxWx3 RGB uint8 for 3 channels."""
    path = Path(path)
    data = _read_bytes(path)
    labels = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if labels is None:
        raise DataError(path, "not a readable PNG (corrupt or truncated)")
    if labels.dtype != np.uint8:
        raise DataError(path, f"label PNG must be 8-bit, found {labels.dtype}")
    found = 1 if labels.ndim == 2 else labels.shape[2]
    if found != channels:
        raise DataError(path, f"label PNG must have {channels} channel(s), found {found}")
    if channels == 3:
        labels = cv2.cvtColor(labels, cv2.COLOR_BGR2RGB)
    return labels


def _encoded(path: Path, image: np.ndarray, extension: str, params: list[int]) -> bytes:
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    ok, buffer = cv2.imencode(extension, image, params)
    if not ok:
        raise DataError(path, f"OpenCV could not encode the image as {extension}")
    return buffer.tobytes()


def write_png(path: str | Path, image: np.ndarray) -> None:
    """Lossless PNG (RGB or single channel), written atomically."""
    write_bytes(path, _encoded(Path(path), image, ".png", [cv2.IMWRITE_PNG_COMPRESSION, 3]))


def exif_orientation_segment(orientation: int) -> bytes:
    """A JPEG APP1 'Exif' segment whose IFD0 holds one entry, Orientation (tag 0x0112, SHORT, 1..8).

    Exif 2.3 (CIPA DC-008) puts 'Exif' and two zero bytes before a TIFF structure (TIFF 6.0, Sec. 2):
    a big-endian header ('MM', 42, IFD0 at offset 8), the IFD's entry count, one 12-byte entry (tag,
    type, count, the value left-justified in 4 bytes) and a zero offset for the next IFD."""
    if orientation not in range(1, 9):
        raise ValueError(f"EXIF orientation must be 1..8, not {orientation}")
    tiff = struct.pack(">2sHI", b"MM", 42, 8)
    tiff += struct.pack(">HHHIHHI", 1, 0x0112, 3, 1, orientation, 0, 0)
    payload = b"Exif\x00\x00" + tiff
    return b"\xff\xe1" + struct.pack(">H", len(payload) + 2) + payload


def write_jpeg(path: str | Path, image: np.ndarray, quality: int = 92, orientation: int | None = None) -> None:
    """RGB JPEG, written atomically. With `orientation`, the file carries that EXIF Orientation tag
    (an APP1 segment right after the start-of-image marker) over unchanged pixels, as a camera writes
    a photo it took on its side."""
    data = _encoded(Path(path), image, ".jpg", [cv2.IMWRITE_JPEG_QUALITY, quality])
    if orientation is not None:
        data = _JPEG_START + exif_orientation_segment(orientation) + data[len(_JPEG_START):]
    write_bytes(path, data)
