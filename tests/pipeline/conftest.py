"""The smoke pipeline, built once per session: a copy of the repository (tests/helpers.py:
copy_repository), composed for the smoke profile and built with one `dvc repro`.

The tests that only read the build (it ran every stage; a second repro is a no-op) use `smoke_build`
itself; a test that changes the workspace (reruns, kills, commits, remotes, experiments) works on
copy_workspace(smoke_build.repository, ...): a copy of the built workspace, its DVC cache and
checkpoints/ included, in which nothing has to be trained again."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.helpers import copy_repository, run


@dataclass(frozen=True)
class SmokeBuild:
    repository: Path     # the built workspace: read it, never change it (copy_workspace first)
    output: str          # what the first `dvc repro` printed


@pytest.fixture(scope="session")
def smoke_build(tmp_path_factory) -> SmokeBuild:
    """The project, as if nothing had been built yet, composed for the smoke profile, then `dvc repro`."""
    repository = copy_repository(tmp_path_factory.mktemp("smoke-build") / "tsre")
    run([sys.executable, "-m", "src.params", "profile=smoke"], repository)
    return SmokeBuild(repository, run([sys.executable, "-m", "dvc", "repro"], repository))
