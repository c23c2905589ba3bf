"""src/data/images.py: strict, bounded reading of image files. A JPEG decodes to OpenCV's pixels; a
truncated one is refused even with an end marker appended; the pixel count is checked from the
header before decoding; only regular files are opened."""

from __future__ import annotations

import os
import struct
import sys
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from src.core.errors import DataError
from src.data.images import declared_size, read_color_image, read_label_png


def smooth_image(seed: int, shape: tuple[int, int]) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return cv2.GaussianBlur(rng.integers(0, 256, (*shape, 3), dtype=np.uint8), (7, 7), 2)


def png_declaring(width: int, height: int) -> bytes:
    """A PNG whose header (IHDR, PNG spec 11.2.2) declares width x height RGB pixels, with one small
    IDAT: a few kilobytes that would make a decoder allocate width * height * 3 bytes."""
    def chunk(kind: bytes, payload: bytes) -> bytes:
        return struct.pack(">I", len(payload)) + kind + payload + struct.pack(">I", zlib.crc32(kind + payload))

    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(b"\x00" * 4096))
            + chunk(b"IEND", b""))


@pytest.mark.parametrize("sampling", ["420", "422", "444", "gray", "progressive"])
@pytest.mark.parametrize("shape", [(96, 128), (37, 53)])
def test_a_jpeg_decodes_to_the_pixels_opencv_gives(tmp_path, sampling, shape):
    image = smooth_image(1, shape)
    params = [cv2.IMWRITE_JPEG_QUALITY, 90]
    if sampling == "progressive":
        params += [cv2.IMWRITE_JPEG_PROGRESSIVE, 1]
    elif sampling != "gray":
        params += [cv2.IMWRITE_JPEG_SAMPLING_FACTOR, getattr(cv2, f"IMWRITE_JPEG_SAMPLING_FACTOR_{sampling}")]
    ok, encoded = cv2.imencode(".jpg", image[..., 0] if sampling == "gray" else image, params)
    assert ok
    path = tmp_path / "photo.jpg"
    path.write_bytes(encoded.tobytes())
    expected = cv2.cvtColor(cv2.imdecode(encoded, cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION),
                            cv2.COLOR_BGR2RGB)
    np.testing.assert_array_equal(read_color_image(path), expected)


def test_a_truncated_jpeg_is_refused_even_with_an_end_marker_appended(tmp_path):
    ok, encoded = cv2.imencode(".jpg", smooth_image(2, (128, 128)), [cv2.IMWRITE_JPEG_QUALITY, 92])
    data = encoded.tobytes()
    path = tmp_path / "cut.jpg"
    path.write_bytes(data[:len(data) // 2] + b"\xff\xd9")     # libjpeg alone decodes this grey, with a warning
    with pytest.raises(DataError, match="corrupt or truncated JPEG") as refused:
        read_color_image(path)
    assert refused.value.path == str(path)


def test_the_pixel_count_is_checked_from_the_header_before_decoding(tmp_path):
    path = tmp_path / "bomb.png"
    path.write_bytes(png_declaring(30000, 30000))       # 2.7 GB decoded, a few kB on disk
    assert declared_size(path, path.read_bytes()) == (30000, 30000)
    with pytest.raises(DataError, match=r"declares 30000x30000 pixels, more than the limit"):
        read_color_image(path)
    with pytest.raises(DataError, match=r"declares 30000x30000 pixels"):
        read_label_png(path, channels=3)
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), smooth_image(3, (40, 60)))
    with pytest.raises(DataError, match=r"declares 60x40 pixels, more than the limit of 2000"):
        read_color_image(small, max_pixels=2000)
    assert read_color_image(small, max_pixels=2400).shape == (40, 60, 3)


def test_a_named_pipe_is_refused_without_opening_it(tmp_path):
    pipe = tmp_path / "x.png"
    os.mkfifo(pipe)                      # opening it for reading would block until a writer comes
    with pytest.raises(DataError, match=r"not a regular file \(a named pipe\)"):
        read_color_image(pipe)
    with pytest.raises(DataError, match="not a regular file"):
        read_label_png(Path("/dev/zero"), channels=1)


def test_what_libpng_prints_becomes_the_error_instead_of_a_line_before_it(tmp_path, capfd):
    ok, encoded = cv2.imencode(".png", smooth_image(4, (64, 64)))
    data = bytearray(encoded.tobytes())
    start = data.find(b"IDAT") + 4
    data[start + 10] ^= 0xFF                       # one byte of the compressed image data
    path = tmp_path / "crc.png"
    path.write_bytes(bytes(data))
    print("progress", file=sys.stderr, flush=True)
    with pytest.raises(DataError, match=r"crc\.png: not a readable image \(corrupt or unknown format\): libpng error: "
                                        r"IDAT: "):
        read_color_image(path)
    assert capfd.readouterr().err == "progress\n"       # libpng's own line is not on stderr
