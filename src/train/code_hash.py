"""The code a training runs, found by reading its imports: the fingerprint of a run (checkpoint.py)
hashes these files, and dvc.yaml lists them as the training stages' deps (a test checks both). What
no training imports (the Caffe importer, export, the report, the robot, the benchmarks) can change
without making a checkpoint or a kept run stale."""

from __future__ import annotations

import ast
import hashlib
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]          # the repository: src/ is a package in it
# Where every training starts: the segmentation and roughness runs (jobs) and the pretraining.
ENTRY_MODULES = ("src.train.jobs", "src.train.pretraining")
# Imported but never read by a training: the robot sections' settings are checked with the rest of
# params.yaml (src/core/config/schema.py), and no training looks at them (a test checks the attribute use).
CHECKED_NOT_READ = ("src/core/config/robot.py",)


def module_file(name: str) -> Path | None:
    """The file of a project module `src.a.b` (a.b.py or a/b/__init__.py), None if it is not one."""
    base = ROOT.joinpath(*name.split("."))
    return next((path for path in (base.with_suffix(".py"), base / "__init__.py") if path.is_file()), None)


def imported_files(path: Path) -> set[Path]:
    """The project files one file imports anywhere in it (inside functions too), with their packages."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)   # `from src.a import b`: a module?
    parts = [name.split(".") for name in names if name.split(".")[0] == "src"]
    found = (module_file(".".join(name[:end])) for name in parts for end in range(1, len(name) + 1))
    return {path for path in found if path is not None}


@cache
def training_sources() -> tuple[Path, ...]:
    """Every project file that ENTRY_MODULES import, directly or not, but CHECKED_NOT_READ; sorted."""
    pending = [module_file(name) for name in ENTRY_MODULES]
    seen: set[Path] = set()
    while pending:
        path = pending.pop()
        if path not in seen:
            seen.add(path)
            pending.extend(imported_files(path) - seen)
    left_out = {ROOT / name for name in CHECKED_NOT_READ}
    return tuple(sorted(path for path in seen if path not in left_out))


def source_hash() -> str:
    """A hash of the code training runs: a checkpoint written by other code is not resumed."""
    digest = hashlib.sha256()
    for path in training_sources():
        digest.update(path.relative_to(ROOT).as_posix().encode() + path.read_bytes())
    return digest.hexdigest()
