"""Finished trainings reused by the DVC stages and the sweep jobs alike.

A training's folder (model.pt, history.tsv, summary.json: src/train/jobs.py) is kept under
checkpoints/runs/<fingerprint>/, where the fingerprint covers everything that decides its bytes: the
settings, the data, the initial weights, the seed, the device and the code (src/train/checkpoint.py).
A later training of the same fingerprint copies that folder instead of training again. Training is
deterministic (the same seed and settings give the same bytes, tested), so the copy is exactly what
the training would write, and a sweep over the roughness optimizer trains its SegNet once, not once
per job. Delete checkpoints/ to train everything again; TSRE_REUSE=0 neither reuses nor keeps."""

from __future__ import annotations

import errno
import json
import os
import shutil
import tempfile
from pathlib import Path

from src.core import paths
from src.core.atomic import atomic_directory

TRAINING_FILES = ("model.pt", "history.tsv", "summary.json")
SWITCH = "TSRE_REUSE"            # "0": neither reuse a kept training nor keep one


def reuse_enabled() -> bool:
    return os.environ.get(SWITCH, "1") != "0"


def copy_training(source: Path, target: Path) -> None:
    """The three files of a training folder copied into `target`, atomically."""
    with atomic_directory(target) as staging:
        for name in TRAINING_FILES:
            shutil.copyfile(source / name, staging / name)


def kept_training(key: str, cache: Path = paths.RUN_CACHE) -> Path | None:
    """The folder of the finished training of fingerprint `key`, or None when none is kept (or
    reuse is switched off)."""
    kept = Path(cache) / key
    if not reuse_enabled() or not all((kept / name).is_file() for name in TRAINING_FILES):
        return None
    return kept


def kept_summary(kept: Path) -> dict:
    return json.loads((kept / "summary.json").read_text(encoding="utf-8"))


def keep_training(key: str, output: Path, cache: Path = paths.RUN_CACHE) -> None:
    """Keep the finished training in `output` under fingerprint `key`, for reuse (unless switched off).

    The first training kept under a fingerprint stays: parallel sweep jobs that trained the same
    network each try to keep it, and one may be copying the kept folder while another would replace
    it. So the copy is staged beside it and renamed into place only where no folder is there yet."""
    if not reuse_enabled() or kept_training(key, cache) is not None:
        return
    target = Path(cache) / key
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{key}.keep-", dir=target.parent))
    try:
        for name in TRAINING_FILES:
            shutil.copyfile(output / name, staging / name)
        try:
            os.rename(staging, target)
        except OSError as error:            # another job kept it first: that folder stays
            if error.errno not in (errno.EEXIST, errno.ENOTEMPTY):
                raise
    finally:
        shutil.rmtree(staging, ignore_errors=True)
