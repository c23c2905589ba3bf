"""Which stage wrote what, with which params (every number traceable to its stage and
params): dvc.lock's record of each stage that ran, its params.yaml keys with their values and its
outputs with their md5, and whether each output file is still the one dvc.lock recorded."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import yaml

from src.core import paths
from src.core.errors import DataError

LOCK = "dvc.lock"
PARAMS_FILE = paths.PARAMS.as_posix()


@dataclass(frozen=True)
class StageRun:
    stage: str
    params: tuple[tuple[str, str], ...]         # (dotted key, JSON value)
    outputs: tuple[tuple[str, str, str], ...]   # (path, md5 in dvc.lock, what the file is now)


def flatten(value: object, prefix: str = "") -> list[tuple[str, str]]:
    """Nested mappings as (dotted key, JSON leaf) pairs, in the mapping's order."""
    if isinstance(value, dict) and value:
        return [pair for key, item in value.items() for pair in flatten(item, f"{prefix}{key}.")]
    return [(prefix.rstrip("."), json.dumps(value, sort_keys=True))]


def md5_of(path: Path) -> str:
    digest = hashlib.md5(usedforsecurity=False)
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def output_state(root: Path, relative: str, md5: str) -> str:
    path = root / relative
    if md5.endswith(".dir"):
        return "folder (`dvc status` checks it)" if path.is_dir() else "missing"
    if not path.is_file():
        return "missing"
    return "as recorded" if md5_of(path) == md5 else "changed since (rerun `dvc repro`)"


def load_lineage(root: Path, skip: tuple[str, ...] = ("report",)) -> list[StageRun]:
    """One StageRun per stage in dvc.lock (but `skip`: the report is being written); [] without dvc.lock."""
    path = Path(root) / LOCK
    if not path.is_file():
        return []
    try:
        lock = yaml.safe_load(path.read_text(encoding="utf-8"))
        stages = lock["stages"]
    except (OSError, UnicodeDecodeError, yaml.YAMLError, KeyError, TypeError) as error:
        raise DataError(LOCK, f"not a readable dvc.lock ({type(error).__name__})") from error
    runs = []
    for stage, entry in stages.items():
        if stage in skip or not isinstance(entry, dict):
            continue
        params = (entry.get("params") or {}).get(PARAMS_FILE) or {}
        outputs = []
        for out in entry.get("outs") or []:
            md5 = str(out.get("md5", ""))
            outputs.append((out["path"], md5, output_state(Path(root), out["path"], md5)))
        runs.append(StageRun(stage, tuple(flatten(params)) if params else (), tuple(outputs)))
    return runs
