"""What a dataset root holds: annotated photos found on disk, and the check that a root exists."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from src.errors import DataError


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
