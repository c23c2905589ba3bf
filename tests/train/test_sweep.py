"""`python -m src.sweep`: Hydra multiruns of the trainings and their results table.

The end-to-end sweeps (marked slow) run in subprocesses on the smoke profile's data, built once here,
with one epoch per training; the data and table directories are `sweep.<key>=...` overrides of
conf/sweep.yaml. OMP_NUM_THREADS=1: the CI machine has two shared cores, and torch's default thread
pool slows down many times over when they are busy."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from itertools import product
from pathlib import Path

import pandas as pd
import pytest
from hydra import compose, initialize_config_dir
from hydra.conf import HydraConf
from hydra.core.hydra_config import HydraConfig
from omegaconf import OmegaConf

import src.train.sweep as sweep_module
from src.core.atomic import write_json
from src.core.config import SweepParams, as_settings
from src.core.errors import ConfigError
from src.train.sweep import (
    CONFIG_DIR,
    INCOMPLETE,
    NAME_LIMIT,
    SWEEP_FILE,
    collect,
    name_from_overrides,
    read_results,
    run_job,
    safe_name,
    write_table,
)
from tests.helpers import REPOSITORY

ONE_EPOCH = ("profile=smoke", "segmentation_training.epochs=1", "roughness_training.epochs=1")
METRICS = ("val_mean_iou", "val_class_average_accuracy", "val_rmse", "val_rmsle", "val_range_ratio",
           "baseline_val_rmse", "camera_mean_iou", "camera_class_average_accuracy")


def sweep_config(*overrides: str, hydra: bool = False):
    """conf/sweep.yaml composed as a sweep job sees it (with the `hydra` node when asked)."""
    with initialize_config_dir(str(CONFIG_DIR), version_base=None):
        return compose(config_name="sweep", overrides=list(overrides), return_hydra_config=hydra)


# ------------------------------------------------------------------------------------ fast unit tests

def test_the_name_comes_from_the_overrides_without_sweep_and_hydra_settings():
    overrides = ["optimizer=sgd,adam", "loss=berhu,euclidean", "++sweep.terrain_dir=/data/terrain", "+sweep.note=x"]
    assert name_from_overrides(overrides) == "optimizer=sgd,adam__loss=berhu,euclidean"
    assert name_from_overrides([]) == name_from_overrides(["++sweep.roughness_dir=/x"]) == "default"
    assert safe_name("../../etc") == "etc" and safe_name("a b/c$d") == "a_b_c_d" and safe_name("...") == "default"
    long = safe_name("x" * 200)
    assert len(long) == NAME_LIMIT and long != safe_name("x" * 201)   # cut, with a hash of the whole


def test_the_sweep_config_makes_every_command_a_multirun_with_the_results_table():
    config = sweep_config("optimizer=adam", hydra=True)
    assert config.hydra.mode.name == "MULTIRUN" and config.hydra.job.chdir is False
    assert config.hydra.callbacks.sweep_results._target_ == "src.train.sweep.ResultsTable"
    assert config.hydra.sweep.dir.startswith("outputs/sweeps/2")                       # <time>
    assert sweep_config("sweep.name=b4 lr", hydra=True).hydra.sweep.dir.startswith("outputs/sweeps/b4_lr/2")
    settings = as_settings(SweepParams, sweep_config("optimizer=adam", "sweep.name=table-b4"))
    assert settings.optimizer == "adam" and settings.sweep.name == "table-b4"
    assert settings.sweep.terrain_dir == "data/terrain" and settings.sweep.stages == ["segmentation", "roughness"]
    assert "hydra._internal" not in Path(sweep_module.__file__).read_text(encoding="utf-8")


@pytest.mark.parametrize(("overrides", "key"), [
    (["sweep.stages=[rough]"], "sweep.stages"),
    (["sweep.stages=[roughness]"], "sweep.segmentation_weights"),                  # roughness-only needs weights
    (["sweep.segmentation_weights=models/seg/segnet/model.pt"], "sweep.segmentation_weights"),
    (["sweep.threads=0"], "sweep.threads"),
    (["+sweep.note=x"], "sweep.note")])
def test_a_bad_sweep_setting_is_one_config_error_naming_it(overrides, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        as_settings(SweepParams, sweep_config(*overrides))


def fake_job(sweep_dir: Path, number: int, overrides: list[str], sweep_id: str, metrics: dict | None = None,
             error: str | None = None) -> None:
    write_json(sweep_dir / str(number) / "result.json", {
        "job": number, "overrides": overrides, "metrics": metrics, "seconds": 1.5, "error": error,
        "sweep_id": sweep_id})


def test_the_table_lists_this_sweeps_jobs_escapes_values_and_shows_failures(tmp_path):
    sweep_dir, table_dir = tmp_path / "jobs", tmp_path / "reports" / "demo"
    write_json(sweep_dir / SWEEP_FILE, {"id": "this", "name": "demo", "table_dir": str(table_dir)})
    metrics = dict.fromkeys(METRICS, 0.5)
    fake_job(sweep_dir, 0, ["+sweep.note='<script>x</script>'", "optimizer=sgd"], "this", metrics)
    fake_job(sweep_dir, 1, ["+sweep.note=plain", "optimizer=sgd"], "this",
             error="ConfigError: config key optimizers.sgd.learning_rate: -1.0 must be positive")
    fake_job(sweep_dir, 2, ["+sweep.note=killed", "optimizer=sgd"], "this", error=INCOMPLETE)
    fake_job(sweep_dir, 3, ["+sweep.note=old"], "an earlier sweep", metrics)
    (sweep_dir / "4").mkdir()
    (sweep_dir / "4" / "result.json").write_text("{truncated", encoding="utf-8")

    rows, others = read_results(sweep_dir, "this")
    assert [row["job"] for row in rows] == [0, 1, 2, None] and others == 1

    csv = collect(sweep_dir)
    assert csv == table_dir / "results.csv"
    table = pd.read_csv(csv)
    assert list(table.columns) == ["job", "sweep.note", *METRICS, "seconds", "error", "overrides"]
    assert table["sweep.note"].tolist()[:3] == ["<script>x</script>", "plain", "killed"]   # swept; optimizer is not
    assert table.loc[0, list(METRICS)].tolist() == [0.5] * len(METRICS) and pd.isna(table.loc[0, "error"])
    assert table.loc[1, "error"].startswith("ConfigError: ") and table.loc[1, list(METRICS)].isna().all()
    assert table.loc[2, "error"].startswith("JobIncomplete: ") and table.loc[3, "error"].startswith("UnreadableResult")

    html = (table_dir / "results.html").read_text(encoding="utf-8")
    assert html.count("<table") == 1 and html.strip().endswith("</table>")
    assert "<script>" not in html and "&lt;script&gt;x&lt;/script&gt;" in html
    assert "None" not in html and "nan" not in html.lower()


def test_write_table_replaces_the_previous_table_and_leaves_no_staging_behind(tmp_path):
    table_dir = tmp_path / "demo"
    row = {"job": 0, "overrides": ["loss=berhu"], "metrics": dict.fromkeys(METRICS, 1.0), "seconds": 2.0,
           "error": None}
    write_table([row, {**row, "job": 1}], table_dir)
    write_table([row], table_dir)
    assert len(pd.read_csv(table_dir / "results.csv")) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demo"]


def run_sweep(cwd: Path, *overrides: str) -> subprocess.CompletedProcess:
    """`python -m src.sweep OVERRIDES` in `cwd`, where its default folders (outputs/, reports/) go."""
    return subprocess.run([sys.executable, "-m", "src.sweep", *overrides], cwd=cwd, capture_output=True, text=True,
                          timeout=120, check=False, env={**os.environ, "PYTHONPATH": str(REPOSITORY)})


@pytest.mark.parametrize(("overrides", "line"), [
    (["seed=0,1", "optimizer=sgd,nope"],
     "config key optimizer: 'nope' must be one of sgd, adam, rmsprop (job 1 of 4: seed=0 optimizer=nope)"),
    (["seed=-1"], "config key seed: -1 must be a whole number within 0..2147483647 (job 0 of 1: seed=-1)"),
    (["segmentation_training.epochs=99999999999999999999"],
     "config key segmentation_training.epochs: 99999999999999999999 must be a whole number within 1..10000"),
    (["roughness.neighbours=1000000000"], "config key roughness.neighbours: 1000000000 must be a whole number"),
    (["+experiment=freeze", "segmentation_training.batch_size=0"], "config key segmentation_training.batch_size: 0"),
    (["foo=1"], "Could not override 'foo'. To append to your config use +foo=1"),
], ids=["a-value-of-one-job", "negative-seed", "epochs", "neighbours", "experiment", "unknown-key"])
def test_an_invalid_sweep_exits_1_with_one_line_before_any_job_and_writes_nothing(tmp_path, overrides, line):
    result = run_sweep(tmp_path, *overrides)
    assert result.returncode == 1
    assert result.stderr.strip().startswith(f"error: sweep: {line}") and len(result.stderr.strip().splitlines()) == 1
    assert "Launching" not in result.stdout + result.stderr
    assert list(tmp_path.iterdir()) == []        # no job folder, no table


def test_a_table_folder_with_a_users_files_is_refused_unless_overwrite_which_keeps_them(tmp_path):
    table = tmp_path / "reports" / "sweeps" / "mine"
    table.mkdir(parents=True)
    (table / "notes.txt").write_text("keep me")
    overrides = ["sweep.name=mine", f"sweep.terrain_dir={tmp_path / 'no-data'}"]
    refused = run_sweep(tmp_path, *overrides)
    assert refused.returncode == 1
    assert refused.stderr.strip() == (f"error: sweep: {table}: holds 1 entry src.sweep did not write (notes.txt); "
                                      "choose another output folder, or give sweep.overwrite=true to replace only "
                                      "src.sweep's own files there")
    assert sorted(path.name for path in tmp_path.iterdir()) == ["reports"]     # no job ran
    # overwrite: the job fails (no data), the table is written beside the user's file, and the exit is 1
    failed = run_sweep(tmp_path, *overrides, "sweep.overwrite=true")
    assert failed.returncode == 1
    assert failed.stderr.strip().splitlines()[-1] == (f"error: sweep: 1 of 1 jobs failed (their errors are in "
                                                      f"{table / 'results.csv'})")
    assert (table / "notes.txt").read_text() == "keep me" and (table / "results.csv").is_file()
    assert "DataError" in pd.read_csv(table / "results.csv")["error"][0]


def test_collect_refuses_a_directory_that_is_not_a_sweep(tmp_path):
    result = subprocess.run([sys.executable, "-m", "src.sweep", "--collect", str(tmp_path)], cwd=REPOSITORY,
                            capture_output=True, text=True, check=False)
    assert result.returncode == 1 and "not a sweep directory" in result.stderr


@pytest.fixture
def in_a_job(tmp_path):
    """HydraConfig as a sweep job sees it: job 3 of a sweep in tmp_path, its directory tmp_path/3."""
    write_json(tmp_path / SWEEP_FILE, {"id": "abc"})
    hydra = {"runtime": {"output_dir": str(tmp_path / "3"), "cwd": str(tmp_path)}, "job": {"num": 3},
             "overrides": {"task": ["optimizer=adam"]}, "sweep": {"dir": str(tmp_path)}}
    previous = HydraConfig.instance().cfg
    HydraConfig.instance().set_config(OmegaConf.merge({"hydra": OmegaConf.structured(HydraConf)}, {"hydra": hydra}))
    yield tmp_path / "3"
    HydraConfig.instance().cfg = previous


@pytest.mark.parametrize("outcome", ["raises", "diverges"])
def test_a_job_that_raises_or_diverges_returns_normally_with_its_error(in_a_job, monkeypatch, outcome):
    def train(params, job_dir, base):
        assert job_dir == in_a_job and json.loads((job_dir / "result.json").read_text())["error"] == INCOMPLETE
        if outcome == "raises":
            raise RuntimeError("CUDA out of memory\nmore detail")
        return {**dict.fromkeys(METRICS, 0.25), "val_rmse": float("nan")}

    monkeypatch.setattr(sweep_module, "train_and_evaluate", train)
    result = run_job(sweep_config("profile=smoke"))
    assert result == json.loads((in_a_job / "result.json").read_text())
    assert result["job"] == 3 and result["overrides"] == ["optimizer=adam"] and result["sweep_id"] == "abc"
    if outcome == "raises":
        assert result["error"] == "RuntimeError: CUDA out of memory" and result["metrics"] is None
    else:
        assert result["error"].startswith("NonFiniteMetric: val_rmse")
        assert result["metrics"]["val_rmse"] is None and result["metrics"]["val_rmsle"] == 0.25


# ------------------------------------------------------------------------------- end-to-end sweeps

@pytest.fixture(scope="module")
def datasets(smoke_data) -> dict[str, Path]:
    """data/terrain, data/roughness and data/camera of the smoke profile (tests/conftest.py)."""
    return {name: smoke_data / name for name in ("terrain", "roughness", "camera")}


def sweep(datasets: dict[str, Path], out: Path, *overrides: str, cwd: Path | None = None,
          own_directory: bool = True, exit_status: int = 0) -> tuple[str, Path]:
    """Run `python -m src.sweep` in `cwd` (default: `out`) with one epoch per training, the jobs in out/jobs
    (or in the default sweep directory) and the table under out/reports; returns its stdout and the
    results.csv. The kept trainings (<cwd>/checkpoints/runs/) stay in the test's own folder: none comes
    from the working tree or from another test."""
    cwd = out if cwd is None else cwd
    jobs = [f"hydra.sweep.dir={out / 'jobs'}"] if own_directory else []
    camera = [] if any(o.startswith("sweep.camera_dir=") for o in overrides) else [
        f"sweep.camera_dir={datasets['camera']}"]
    command = [sys.executable, "-m", "src.sweep", *ONE_EPOCH, *jobs, f"sweep.terrain_dir={datasets['terrain']}",
               f"sweep.roughness_dir={datasets['roughness']}", *camera, f"sweep.reports_dir={out / 'reports'}",
               *overrides]
    environment = {**os.environ, "OMP_NUM_THREADS": "1", "HYDRA_FULL_ERROR": "1",
                   "PYTHONPATH": os.pathsep.join(filter(None, [str(REPOSITORY), os.environ.get("PYTHONPATH")]))}
    result = subprocess.run(command, cwd=cwd, capture_output=True, text=True, check=False, timeout=240,
                            env=environment)
    assert result.returncode == exit_status, f"{' '.join(command)}:\n{result.stdout}\n{result.stderr}"
    tables = list((out / "reports").glob("*/results.csv"))
    assert len(tables) == 1, tables
    assert "sweep results" in result.stdout and str(tables[0]) in result.stdout
    return result.stdout, tables[0]


def assert_finite(row: pd.Series) -> None:
    for key in METRICS:
        assert math.isfinite(row[key]) and row[key] >= 0, (key, row[key])


@pytest.fixture(scope="module")
def grid(datasets, tmp_path_factory) -> tuple[Path, pd.DataFrame]:
    out = tmp_path_factory.mktemp("grid")
    _, table = sweep(datasets, out, "optimizer=sgd,adam", "loss=berhu,euclidean")
    return out, pd.read_csv(table)


@pytest.mark.slow
def test_a_two_by_two_sweep_gives_four_rows_with_their_overrides_and_metrics(grid):
    out, table = grid
    assert len(table) == 4 and table["job"].tolist() == [0, 1, 2, 3]
    assert set(zip(table["optimizer"], table["loss"], strict=True)) == set(product(("sgd", "adam"),
                                                                                  ("berhu", "euclidean")))
    for _, row in table.iterrows():
        assert f"optimizer={row['optimizer']}" in row["overrides"].split()
        assert f"loss={row['loss']}" in row["overrides"].split()
        assert pd.isna(row["error"]) and row["seconds"] > 0
        assert_finite(row)
        job = out / "jobs" / str(row["job"])
        result = json.loads((job / "result.json").read_text())
        assert result["error"] is None and set(result["metrics"]) == set(METRICS)
        assert f"optimizer={row['optimizer']}" in result["overrides"]
        for part in ("seg", "rough"):
            assert (job / part / "model.pt").is_file() and (job / part / "history.tsv").is_file()
    assert table.iloc[0]["baseline_val_rmse"] == table.iloc[3]["baseline_val_rmse"]   # the same data
    name = next((out / "reports").iterdir()).name   # from the overrides, cut to NAME_LIMIT with a hash
    assert name.startswith("profile=smoke__segmentation_training.epochs=1__") and len(name) == NAME_LIMIT
    html = next((out / "reports").glob("*/results.html")).read_text()
    assert html.count("<tr") == 5   # the header and four jobs


@pytest.mark.slow
def test_a_failing_job_is_a_row_with_its_error_and_the_other_job_finishes(datasets, tmp_path):
    missing = tmp_path / "no-data"
    _, csv = sweep(datasets, tmp_path, f"sweep.terrain_dir={missing},{datasets['terrain']}",
                   'data.ade20k_root="<script>x</script>"', exit_status=1)   # a failed job: exit 1, after the table
    table = pd.read_csv(csv)
    assert table["sweep.terrain_dir"].tolist() == [str(missing), str(datasets["terrain"])]
    failed, good = table.iloc[0], table.iloc[1]
    assert failed["error"].startswith("DataError: ") and "no stats.json" in failed["error"]
    assert "\n" not in failed["error"] and failed[list(METRICS)].isna().all()
    assert pd.isna(good["error"])
    assert_finite(good)
    story = (tmp_path / "jobs" / "0" / "error.txt").read_text()
    assert "Traceback" in story and "DataError" in story   # the whole story is in the job's folder
    assert "Traceback" not in (tmp_path / "jobs" / "0" / "sweep.log").read_text()
    html = csv.with_suffix(".html").read_text()
    assert "<script>" not in html and "&lt;script&gt;x&lt;/script&gt;" in html


@pytest.mark.slow
@pytest.mark.parametrize("launcher", [["hydra/launcher=submitit_local", "hydra.launcher.timeout_min=5"],
                                      ["hydra/launcher=joblib", "hydra.launcher.n_jobs=2"]],
                         ids=["submitit_local", "joblib"])
def test_the_parallel_launchers_give_the_same_table(datasets, tmp_path, launcher):
    stdout, csv = sweep(datasets, tmp_path, *launcher, "loss=berhu,euclidean", "sweep.name=launchers",
                        "sweep.threads=1")
    assert csv.parent.name == "launchers"
    table = pd.read_csv(csv)
    assert table["loss"].tolist() == ["berhu", "euclidean"] and table["error"].isna().all()
    for _, row in table.iterrows():
        assert_finite(row)
    if "submitit" in launcher[0]:
        assert (tmp_path / "jobs" / ".submitit").is_dir()


@pytest.mark.slow
def test_a_missing_camera_split_fails_the_job_before_it_trains(datasets, tmp_path):
    missing = tmp_path / "no-camera"
    _, csv = sweep(datasets, tmp_path, "sweep.stages=[segmentation]", f"sweep.camera_dir={missing}", exit_status=1)
    error = pd.read_csv(csv).iloc[0]["error"]
    assert error.startswith("DataError: ") and f"{missing}: no camera split here" in error and "\n" not in error
    assert not (tmp_path / "jobs" / "0" / "seg").exists()                 # refused before any training


@pytest.mark.slow
def test_a_roughness_only_sweep_reuses_segmentation_weights_in_the_default_sweep_directory(datasets, grid, tmp_path):
    weights = grid[0] / "jobs" / "0" / "seg" / "model.pt"
    _, csv = sweep(datasets, tmp_path, "sweep.stages=[roughness]", f"sweep.segmentation_weights={weights}",
                   "optimizer=rmsprop", "sweep.name=rough only", cwd=tmp_path, own_directory=False)
    assert csv.parent.name == "rough_only"
    row = pd.read_csv(csv).iloc[0]
    assert pd.isna(row["error"]) and pd.isna(row["val_mean_iou"]) and math.isfinite(row["val_rmse"])
    [job] = (tmp_path / "outputs" / "sweeps" / "rough_only").glob("*/0")   # <cwd>/outputs/sweeps/<name>/<time>/0
    assert not (job / "seg").exists() and (job / "rough" / "model.pt").is_file()


@pytest.mark.slow
def test_a_rerun_in_the_same_directory_lists_only_its_own_jobs(datasets, tmp_path):
    sweep(datasets, tmp_path, "sweep.stages=[segmentation]", "seed=0,1", "sweep.name=rerun")
    _, csv = sweep(datasets, tmp_path, "sweep.stages=[segmentation]", "seed=2", "sweep.name=rerun")
    table = pd.read_csv(csv)
    assert len(table) == 1 and "seed=2" in table.loc[0, "overrides"]
