"""Reading and writing image files, with one-line errors that name the file.

Reading is bounded and strict, whatever the file holds:
- only regular files are opened (a named pipe would block forever, a device never end);
- the pixel count is read from the header, before anything is decoded, and checked against
  `max_pixels` (MAX_PIXELS unless the caller says otherwise): a 2 MB PNG can declare gigabytes;
- a JPEG is decoded by libjpeg-turbo in strict mode (simplejpeg): corrupt or truncated entropy data is
  an error, not a grey bottom with a warning (OpenCV's libjpeg only warns, even when an end marker was
  appended to a truncated file). The pixels are those OpenCV's decoder gives (both are
  libjpeg-turbo's accurate IDCT with fancy upsampling; tests/data/test_images.py checks it).
- other formats (PNG, BMP, TIFF, WebP) are decoded by OpenCV, with the process's stderr caught
  meanwhile: libpng and libtiff print their complaints there ("libpng error: IDAT: CRC error"), where
  they would stand before the one-line error; they become part of that error instead.

Paths go through NumPy buffers (`cv2.imdecode`/`cv2.imencode`), so non-ASCII paths work too.
"""

from __future__ import annotations

import contextlib
import io
import os
import struct
import sys
import tempfile
import threading
import warnings
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import simplejpeg
from PIL import Image

from src.core.atomic import write_bytes
from src.core.errors import DataError
from src.core.files import read_regular_file

MAX_PIXELS = 100_000_000             # 100 megapixels: a 300 MB RGB array; the study's images are < 1 MP
MAX_FILE_BYTES = 1 << 30             # an image file larger than 1 GiB is not read
_JPEG_START, _PNG_SIGNATURE = b"\xff\xd8", b"\x89PNG\r\n\x1a\n"


_NATIVE_STDERR = threading.Lock()        # one capture of file descriptor 2 at a time
_NATIVE_PREFIXES = ("libpng", "TIFF")


@contextlib.contextmanager
def _native_complaints() -> Iterator[list[str]]:
    """Catch what native decoders print on file descriptor 2 while inside, into the yielded list (their
    lines, e.g. "libpng error: IDAT: CRC error"); anything else written there meanwhile (another thread's
    progress bar) is written back to stderr afterwards."""
    complaints: list[str] = []
    with _NATIVE_STDERR, tempfile.TemporaryFile() as sink:
        sys.stderr.flush()
        saved = os.dup(2)
        os.dup2(sink.fileno(), 2)
        try:
            yield complaints
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            others = []
            for line in sink.read().decode("utf-8", "replace").splitlines():
                (complaints if line.startswith(_NATIVE_PREFIXES) else others).append(line)
            if others:
                os.write(2, ("\n".join(others) + "\n").encode())


def _decode(path: Path, data: bytes, flags: int, what: str) -> np.ndarray:
    """cv2.imdecode of `data`; None from it is a DataError that says what the decoder complained of."""
    with _native_complaints() as complaints:
        image = cv2.imdecode(np.frombuffer(data, np.uint8), flags)
    if image is None:
        said = f": {complaints[-1]}" if complaints else ""
        raise DataError(path, f"{what}{said}")
    return image


def _image_bytes(path: Path) -> bytes:
    data = read_regular_file(path, MAX_FILE_BYTES)
    if not data:
        raise DataError(path, "empty file")
    return data


def declared_size(path: Path, data: bytes) -> tuple[int, int]:
    """(height, width) as the file's header declares them, without decoding the pixels: a PNG's IHDR
    (PNG spec 11.2.2: the first chunk, width then height as 4-byte big-endian), a JPEG's frame header
    (libjpeg-turbo through simplejpeg), any other format's header through Pillow."""
    try:
        if data.startswith(_PNG_SIGNATURE) and data[12:16] == b"IHDR":
            width, height = struct.unpack(">II", data[16:24])
            return height, width
        if data.startswith(_JPEG_START):
            height, width, _, _ = simplejpeg.decode_jpeg_header(data)
            return int(height), int(width)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(io.BytesIO(data)) as image:
                width, height = image.size
        return int(height), int(width)
    except Image.DecompressionBombError as error:
        raise DataError(path, f"declares too many pixels ({error})") from error
    except Exception as error:  # noqa: BLE001 - Pillow and simplejpeg raise many types for a bad header
        raise DataError(path, "not a readable image (corrupt or unknown format)") from error


def _check_pixels(path: Path, data: bytes, max_pixels: int) -> None:
    height, width = declared_size(path, data)
    if height * width > max_pixels:
        raise DataError(path, f"declares {width}x{height} pixels, more than the limit of {max_pixels} "
                              "(max_pixels)")


def _decode_jpeg(path: Path, data: bytes) -> np.ndarray:
    """HxWx3 RGB from a JPEG in strict mode; CMYK / YCCK (which libjpeg-turbo cannot turn into RGB) is
    checked in strict mode, then converted by OpenCV."""
    try:
        colourspace = simplejpeg.decode_jpeg_header(data)[2]
        if colourspace in ("CMYK", "YCCK"):
            simplejpeg.decode_jpeg(data, colorspace="CMYK", strict=True)
            image = _decode(path, data, cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION, "not a readable JPEG")
            return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
        return simplejpeg.decode_jpeg(data, colorspace="RGB", strict=True)
    except ValueError as error:
        raise DataError(path, f"corrupt or truncated JPEG ({error})") from error


def read_color_image(path: str | Path, max_pixels: int = MAX_PIXELS) -> np.ndarray:
    """An 8-bit image file as an HxWx3 RGB uint8 array, on the pixel grid it is stored in; corrupt,
    truncated or oversized files (the module's docstring) raise DataError.

    An EXIF orientation tag is not applied (OpenCV applies it by default): annotations are drawn on
    the stored grid (OpenSurfaces' photos are Flickr originals with their EXIF kept), so a photo
    rotated on reading would lose its alignment with its label."""
    path = Path(path)
    data = _image_bytes(path)
    _check_pixels(path, data, max_pixels)
    if data.startswith(_JPEG_START):
        return _decode_jpeg(path, data)
    image = _decode(path, data, cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION,
                    "not a readable image (corrupt or unknown format)")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def read_label_png(path: str | Path, channels: int, max_pixels: int = MAX_PIXELS) -> np.ndarray:
    """A label PNG exactly as stored: HxW uint8 for 1 channel, HxWx3 RGB uint8 for 3 channels."""
    path = Path(path)
    data = _image_bytes(path)
    _check_pixels(path, data, max_pixels)
    labels = _decode(path, data, cv2.IMREAD_UNCHANGED, "not a readable PNG (corrupt or truncated)")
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
