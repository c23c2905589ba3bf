"""Where a report comes from: the data source, the profile, the git commit and whether the tree was
dirty, and the hash of params.yaml; how to rebuild it."""

from __future__ import annotations

import shutil
import subprocess
from dataclasses import asdict, dataclass
from pathlib import Path

from src.core.config import Params

RERUN = ("make repro", "dvc repro report")
UNKNOWN = "unknown"


@dataclass(frozen=True)
class Provenance:
    data_source: str
    data_roots: tuple[tuple[str, str], ...]
    profile: str
    seed: str
    commit: str
    dirty: bool | None           # None: not in a git work tree
    params_sha256: str


def git_output(root: Path, *arguments: str) -> str | None:
    """The stripped stdout of `git <arguments>` in `root`; None outside a work tree or without git."""
    git = shutil.which("git")
    if git is None:
        return None
    try:
        done = subprocess.run([git, *arguments], cwd=root, capture_output=True, text=True,  # noqa: S603 (fixed arguments, no shell)
                              timeout=30, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def git_state(root: Path) -> tuple[str, bool | None]:
    """(commit, dirty): ("unknown", None) outside git. Dirty = tracked files differ from the commit."""
    commit = git_output(root, "rev-parse", "HEAD")
    if not commit:
        return UNKNOWN, None
    status = git_output(root, "status", "--porcelain", "--untracked-files=no")
    return commit, None if status is None else bool(status)


def data_roots(params: Params) -> tuple[tuple[str, str], ...]:
    data = asdict(params.data)
    return tuple((key, str(value)) for key, value in sorted(data.items()) if key.endswith("_root"))


def describe_data_source(params: Params) -> str:
    source = params.data.source
    if source == "synthetic":
        return "synthetic (the embedded default: data synthesized in the public formats, not the real datasets)"
    if source == "real":
        return "real datasets (ADE20K, OpenSurfaces, GeoMat from the roots below)"
    return str(source)


def provenance(root: Path, params: Params, params_sha256: str) -> Provenance:
    commit, dirty = git_state(root)
    return Provenance(data_source=describe_data_source(params), data_roots=data_roots(params),
                      profile=params.profile, seed=str(params.seed),
                      commit=commit, dirty=dirty,
                      params_sha256=params_sha256)
