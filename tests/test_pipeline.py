"""End to end: `dvc repro` on a copy of the repository (smoke profile) builds the data stages,
and a second `dvc repro` has nothing to do."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPOSITORY = Path(__file__).resolve().parents[1]
STAGES = ("synthesize", "build_terrain", "build_roughness")


def _run(arguments: list[str], cwd: Path) -> str:
    # stage commands say `python`: make it this interpreter, as `make repro` does with .venv/bin
    path = f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"
    result = subprocess.run(arguments, cwd=cwd, capture_output=True, text=True, check=False,
                            env={**os.environ, "PATH": path})
    assert result.returncode == 0, f"{' '.join(arguments)} failed:\n{result.stdout}\n{result.stderr}"
    return result.stdout


@pytest.fixture(scope="module")
def repository_copy(tmp_path_factory) -> Path:
    """The project's files (tracked and untracked, not ignored) in a new git repository."""
    target = tmp_path_factory.mktemp("clone") / "tsre"
    files = _run(["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"], REPOSITORY)
    for name in filter(None, files.split("\0")):
        source = REPOSITORY / name
        if source.is_file():
            (target / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target / name)
    shutil.rmtree(target / "data", ignore_errors=True)
    (target / "dvc.lock").unlink(missing_ok=True)
    _run(["git", "init", "-q"], target)
    _run([sys.executable, "-m", "src.params", "profile=smoke"], target)
    return target


@pytest.mark.slow
def test_dvc_repro_builds_the_data_stages_then_does_nothing(repository_copy):
    first = _run([sys.executable, "-m", "dvc", "repro"], repository_copy)
    for stage in STAGES:
        assert f"Running stage '{stage}'" in first
    assert "build_terrain: wrote data/terrain/train" in first
    terrain = json.loads((repository_copy / "data/terrain/stats.json").read_text())
    roughness = json.loads((repository_copy / "data/roughness/stats.json").read_text())
    assert terrain["images"]["train"] > 0 and terrain["images"]["val"] > 0
    assert set(terrain["class_weights"]) == {"sand", "wood", "stone", "metal", "road_sidewalk", "grass"}
    assert roughness["splits"]["train"]["patches"] == 19 * 2   # 19 classes x scales 400, 800
    assert not list((repository_copy / "data").glob(".*tmp-*")), "a staging directory was left behind"

    second = _run([sys.executable, "-m", "dvc", "repro"], repository_copy)
    assert "Running stage" not in second
    assert "up to date" in second
