"""End to end: `dvc repro` on a copy of the repository (smoke profile) runs every stage, a second
`dvc repro` has nothing to do, `dvc metrics show` prints the headline file, an edit to code no training runs
leaves every training up to date, and `dvc exp run -S optimizer=adam` only re-deploys, re-drives and re-reports.
The build is the session's one (tests/pipeline/conftest.py: smoke_build); the experiment runs in a copy of it."""

from __future__ import annotations

import json
import math
import sys

import pytest

from src.core.config.training import PIPELINE_EXPERIMENTS
from tests.helpers import copy_workspace, run
from tests.pipeline.test_dvc_yaml import TRAINING_STAGES

STAGES = ("synthesize", "synthesize_camera", "build_terrain", "build_roughness", "train_segmentation@segnet",
          "train_segmentation@enet",
          *(f"train_roughness@{o}-{loss}" for o in ("sgd", "adam", "rmsprop") for loss in ("berhu", "euclidean")),
          *(f"experiment@{name}" for name in PIPELINE_EXPERIMENTS),
          "export_model", "evaluate", "evaluate_camera", "benchmark", "traverse", "headline", "report")
# code no training runs (src/train/code_hash.py): editing it leaves every training up to date
NOT_TRAINING_CODE = ("src/caffe_import/load.py", "src/deploy/export.py", "benchmarks/inference.py",
                     "src/report/tables.py", "src/report/hand_run_files.py")


def flat(numbers: dict) -> list:
    return [leaf for value in numbers.values() for leaf in (flat(value) if isinstance(value, dict) else [value])]


@pytest.mark.slow
def test_dvc_repro_builds_the_data_stages_then_does_nothing(smoke_build):
    repository_copy, first = smoke_build.repository, smoke_build.output     # the first `dvc repro` of the copy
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
    deployed = json.loads((repository_copy / "models/deployed/summary.json").read_text())
    assert deployed["source"] == "models/rough/sgd-berhu/model.pt"
    metrics = run([sys.executable, "-m", "dvc", "metrics", "show", "--json"], repository_copy)
    [(_, shown)] = json.loads(metrics).items()           # the workspace: the headline file only
    assert list(shown["data"]) == ["metrics/headline.json"]
    assert len(flat(shown["data"]["metrics/headline.json"]["data"])) <= 20
    headline = json.loads((repository_copy / "metrics/headline.json").read_text())
    assert set(headline) == {"segnet", "enet", "roughness", "robot", "fps"}
    assert headline["fps"] == {"segnet_roughness": None}     # the smoke profile times no network at the robot's crop
    assert "<html" in (repository_copy / "reports/index.html").read_text(encoding="utf-8")
    camera = json.loads((repository_copy / "metrics/camera.json").read_text())
    assert camera["photos"] == 3 and set(camera["models"]) == {"segnet", "enet"}
    networks = (repository_copy / "experiments/networks/results.csv").read_text(encoding="utf-8").splitlines()
    column = networks[0].split(",").index("camera_mean_iou")
    assert all(0 <= float(row.split(",")[column]) <= 1 for row in networks[1:])   # every point scored on it

    second = run([sys.executable, "-m", "dvc", "repro"], repository_copy)
    assert "Running stage" not in second
    assert "up to date" in second


@pytest.mark.slow
@pytest.mark.parametrize("name", PIPELINE_EXPERIMENTS)
def test_each_experiment_stage_summarises_its_settings_over_the_seeds(smoke_build, name):
    """The experiment stages of the build (tests/train/test_experiments.py runs the others through the CLI)."""
    import pandas as pd

    table = smoke_build.repository / "experiments" / name
    results, summary = pd.read_csv(table / "results.csv"), pd.read_csv(table / "summary.csv")
    seeds = json.loads((table / "sweep.json").read_text())["seeds"]
    assert results["error"].isna().all(), results["error"].tolist()
    assert seeds >= 2 and len(results) == seeds * len(summary) >= 4 and (summary["seeds"] == seeds).all()
    assert summary["reference"].sum() == 1
    metric = "val_mean_iou" if summary["val_mean_iou_mean"].notna().all() else "val_rmse"
    assert summary[f"{metric}_mean"].map(math.isfinite).all() and summary[f"{metric}_std"].map(math.isfinite).all()


@pytest.mark.slow
def test_dvc_exp_run_selects_another_branch_without_retraining(smoke_build, tmp_path):
    """`-S optimizer=adam -S loss=euclidean` changes the deployed model and what uses it (DVC recomposes params.yaml
    from conf/ with the -S overrides, so the profile is named again)."""
    repository_copy = copy_workspace(smoke_build.repository, tmp_path / "tsre")     # built: nothing to retrain
    before = json.loads((repository_copy / "models/deployed/summary.json").read_text())
    assert before["source"] == "models/rough/sgd-berhu/model.pt"
    run(["git", "add", "-A"], repository_copy)
    run(["git", "-c", "user.name=test", "-c", "user.email=test@example.invalid", "commit", "-qm", "smoke"],
        repository_copy)
    for file in NOT_TRAINING_CODE:
        with (repository_copy / file).open("a", encoding="utf-8") as code:
            code.write("# an edit no training runs\n")
    changed = json.loads(run([sys.executable, "-m", "dvc", "status", "--json"], repository_copy))
    assert changed and not [stage for stage in changed if stage.split("@")[0] in TRAINING_STAGES], changed
    run(["git", "checkout", "--", *NOT_TRAINING_CODE], repository_copy)
    output = run([sys.executable, "-m", "dvc", "exp", "run", "-S", "profile=smoke", "-S", "optimizer=adam",
                  "-S", "loss=euclidean"], repository_copy)
    ran = {line.split("'")[1] for line in output.splitlines() if line.startswith("Running stage")}
    assert ran == {"export_model", "evaluate", "traverse", "headline", "report"}, output
    deployed = json.loads((repository_copy / "models/deployed/summary.json").read_text())
    assert deployed["source"] == "models/rough/adam-euclidean/model.pt"
