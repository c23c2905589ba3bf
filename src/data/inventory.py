"""What a dataset root holds: annotated photos found on disk, the check that a root exists, and the
checks a dataset file that is not an image passes before it is opened (src/data/images.py checks
the images)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from src.core.errors import DataError
from src.core.files import check_regular_file

TEXT_MAX_BYTES = 1 << 20     # a class list: objectInfo150.txt is ~5 KB, label-substance-colors.csv under 1 KB


@dataclass(frozen=True)
class AnnotatedImage:
    """One photo and its annotation file, as found on disk."""

    source: str
    sample_id: str
    image_path: Path
    annotation_path: Path


def require_directory(root: str | Path, what: str) -> Path:
    """The root as a Path, or a DataError if it is missing, not a directory, or empty."""
    root = Path(root)
    if not root.is_dir():
        raise DataError(root, f"{what} root does not exist or is not a directory")
    if not any(root.iterdir()):
        raise DataError(root, f"{what} root is empty")
    return root


def read_text(path: str | Path, what: str, max_bytes: int = TEXT_MAX_BYTES) -> str:
    """A small UTF-8 text file (`what`: "the class list"); a DataError names the file when it is not
    a regular file, is larger than `max_bytes`, cannot be read or is not UTF-8."""
    size = check_regular_file(path)
    if size > max_bytes:
        raise DataError(path, f"{what} is {size} bytes, over the {max_bytes}-byte limit for it")
    try:
        data = Path(path).read_bytes()
    except OSError as error:
        raise DataError(path, f"cannot read {what} ({error.strerror})") from error
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        line = data.count(b"\n", 0, error.start) + 1
        raise DataError(path, f"{what} is not UTF-8 text (byte 0x{data[error.start]:02x} at offset "
                              f"{error.start}, line {line})") from None
