"""Small helpers the tests share."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import types
import typing
from pathlib import Path

from typing_extensions import NotRequired, is_typeddict

REPOSITORY = Path(__file__).resolve().parents[1]


def tree_digest(root: Path) -> str:
    """One hash over the relative paths and bytes of every file under `root`."""
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*")):
        if path.is_file():
            digest.update(path.relative_to(root).as_posix().encode() + path.read_bytes())
    return digest.hexdigest()


def run(arguments: list[str] | tuple[str, ...], cwd: Path, env: dict[str, str] | None = None) -> str:
    """Run a command in `cwd`, fail the test with its output unless it exits 0; return its stdout.

    The stages' commands say `python`: the interpreter's bin folder goes first on PATH, as `make repro`
    does with .venv/bin, so that they run in this virtualenv."""
    path = f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"
    result = subprocess.run(list(arguments), cwd=cwd, capture_output=True, text=True, check=False,
                            env={**os.environ, **(env or {}), "PATH": path})
    assert result.returncode == 0, f"{' '.join(arguments)} failed:\n{result.stdout}\n{result.stderr}"
    return result.stdout


def copy_repository(target: Path, source: Path = REPOSITORY) -> Path:
    """The project's files (tracked and untracked, not ignored) in a new, uncommitted git repository at
    `target`, without data/ and dvc.lock: as if nothing had been built yet."""
    files = run(["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"], source)
    for name in filter(None, files.split("\0")):
        if (source / name).is_file():
            (target / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source / name, target / name)
    shutil.rmtree(target / "data", ignore_errors=True)
    (target / "dvc.lock").unlink(missing_ok=True)
    run(["git", "init", "-q"], target)
    return target


def copy_workspace(source: Path, target: Path) -> Path:
    """A copy of a built workspace (a copy_repository after `dvc repro`): its files, git repository,
    DVC cache, dvc.lock and checkpoints/, with their modes and times, at `target`. A test that changes a
    build works on such a copy: nothing has to be built or trained again in it."""
    shutil.copytree(source, target, symlinks=True)
    return target


def example(schema: object, values: object = None) -> object:
    """A value of `schema` (a TypedDict of src/core/outputs.py, or a type inside one): the given `values`
    where they are given, the type's plainest value (0, "", False, [], {}, the first Literal, None)
    where not; optional keys only when given. Fixtures write their files from it, so a file a fixture
    writes has every key its schema asks for."""
    if is_typeddict(schema):
        given = values or {}
        hints = typing.get_type_hints(schema, include_extras=True)   # NotRequired[...] kept: optional keys
        required = [key for key, hint in hints.items() if key in schema.__required_keys__
                    and typing.get_origin(hint) is not NotRequired]
        return {key: example(hints[key], given.get(key)) for key in hints if key in required or key in given}
    origin, arguments = typing.get_origin(schema), typing.get_args(schema)
    if origin in (typing.Annotated, NotRequired):
        return example(arguments[0], values)
    if values is not None:
        if origin is list and isinstance(values, list):
            return [example(arguments[0], value) for value in values]
        if origin is dict and isinstance(values, dict):
            return {key: example(arguments[1], value) for key, value in values.items()}
        return values
    if origin is typing.Literal:
        return arguments[0]
    if origin in (typing.Union, types.UnionType):
        return None if type(None) in arguments else example(arguments[0])
    return {list: [], dict: {}}.get(origin, {float: 0.0, int: 0, str: "", bool: False}.get(schema))


def train_segmentation(network: str, params: dict, terrain_dir: Path, checkpoint: Path) -> tuple:
    """(model, history): `network` trained on terrain_dir as segmentation_job trains it, from the
    plain mapping `params`, without progress lines."""
    from src.core.config import as_params
    from src.train.loop import train_epochs
    from src.train.segmentation import SegmentationTask

    task = SegmentationTask(network, as_params(params), terrain_dir, checkpoint)
    return task.model, train_epochs(task, progress=False)


def train_roughness(optimizer: str, loss: str, params: dict, roughness_dir: Path, segmentation_weights: Path,
                    checkpoint: Path) -> tuple:
    """(model, history, mean baseline): the branch trained as roughness_job trains it, from the plain
    mapping `params`, without progress lines."""
    from src.core.config import as_params
    from src.train.loop import train_epochs
    from src.train.roughness import RoughnessTask

    task = RoughnessTask(optimizer, loss, as_params(params), roughness_dir, segmentation_weights, checkpoint)
    return task.model, train_epochs(task, progress=False), task.baseline
