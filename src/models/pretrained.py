"""Which weights file a network started from (App. C.1, Fig. C.2): its name and sha256 and, for a
checkpoint `python -m src.models.caffe` wrote, the Caffe files it was converted from. The training
summaries and the report show it, and a run's fingerprint includes it, so a changed file at the
same path is never resumed from a stale checkpoint."""

from __future__ import annotations

import hashlib
from pathlib import Path

from src.models.weights import read_checkpoint


def file_sha256(path: str | Path) -> str:
    """The file's sha256, hex, read in 1 MiB pieces."""
    digest = hashlib.sha256()
    with Path(path).open("rb") as handle:
        for chunk in iter(lambda: handle.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def converted_from(checkpoint: dict) -> list[dict[str, str]]:
    """The files a converted checkpoint names in its `source` metadata (the Caffe prototxt and
    caffemodel), each with its sha256; [] for any other file."""
    source = checkpoint.get("source")
    if not isinstance(source, dict):
        return []
    names = [key for key in source if f"{key}_sha256" in source]
    return [{"file": str(source[key]), "sha256": str(source[f"{key}_sha256"])} for key in names]


def pretrained_source(path: str | Path | None) -> dict | None:
    """{"file", "sha256", "converted_from": [{"file", "sha256"}, ...]} of a weights file, None without
    one (trained from scratch). "file" is a path inside the repository as given
    (models/pretrained/scenes/segnet/model.pt says which stand-in), any other path by its name only
    (outputs never hold a user's folders). DataError if it is not a readable checkpoint."""
    if not path:
        return None
    checkpoint = read_checkpoint(path)
    inside = not Path(path).is_absolute() and ".." not in Path(path).parts
    file = Path(path).as_posix() if inside else Path(path).name
    return {"file": file, "sha256": file_sha256(path), "converted_from": converted_from(checkpoint)}
