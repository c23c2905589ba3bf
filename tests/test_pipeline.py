"""End to end: `dvc repro` on a copy of the repository (smoke profile) builds the data stages,
and a second `dvc repro` has nothing to do."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from tests.helpers import copy_repository, run

STAGES = ("synthesize", "build_terrain", "build_roughness", "train_segmentation@segnet", "train_segmentation@enet",
          *(f"train_roughness@{o}-{loss}" for o in ("sgd", "adam", "rmsprop") for loss in ("berhu", "euclidean")))


@pytest.fixture(scope="module")
def repository_copy(tmp_path_factory) -> Path:
    """The project, as if nothing had been built yet, composed for the smoke profile."""
    target = copy_repository(tmp_path_factory.mktemp("clone") / "tsre")
    run([sys.executable, "-m", "src.params", "profile=smoke"], target)
    return target


@pytest.mark.slow
def test_dvc_repro_builds_the_data_stages_then_does_nothing(repository_copy):
    first = run([sys.executable, "-m", "dvc", "repro"], repository_copy)
    for stage in STAGES:
        assert f"Running stage '{stage}'" in first
    assert "build_terrain: wrote data/terrain/train" in first
    terrain = json.loads((repository_copy / "data/terrain/stats.json").read_text())
    roughness = json.loads((repository_copy / "data/roughness/stats.json").read_text())
    assert terrain["images"]["train"] > 0 and terrain["images"]["val"] > 0
    assert set(terrain["class_weights"]) == {"sand", "wood", "stone", "metal", "road_sidewalk", "grass"}
    assert roughness["splits"]["train"]["patches"] == 19 * 2   # 19 classes x scales 400, 800
    assert not list((repository_copy / "data").glob(".*tmp-*")), "a staging directory was left behind"
    summary = json.loads((repository_copy / "models/rough/sgd-berhu/summary.json").read_text())
    assert summary["val_rmse"] > 0 and "mean_baseline" in summary

    second = run([sys.executable, "-m", "dvc", "repro"], repository_copy)
    assert "Running stage" not in second
    assert "up to date" in second
