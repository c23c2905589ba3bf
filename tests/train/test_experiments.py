"""The study's experiments (conf/experiment/*.yaml, `python -m src.sweep +experiment=<name>`): each
composes into a valid sweep over its thesis figure's settings and the seeds; the summary over the
seeds (src/train/sweep_summary.py) against hand-computed means, standard deviations and paired
p-values; and a smoke run through the CLI of each experiment that no pipeline stage runs, and of one that
a stage runs (slow; tests/pipeline/test_pipeline.py checks the stages' tables)."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import OmegaConf

from src.core.config import SweepParams, as_settings
from src.core.config.training import PIPELINE_EXPERIMENTS
from src.statistics import same_value
from src.train.sweep import CONFIG_DIR
from src.train.sweep_summary import summarise
from tests.helpers import REPOSITORY

EXPERIMENTS = sorted(path.stem for path in (CONFIG_DIR / "experiment").glob("*.yaml"))
# Run here through `python -m src.sweep`: those no stage runs, and one that a stage runs too.
CLI_RUNS = sorted({name for name in EXPERIMENTS if name not in PIPELINE_EXPERIMENTS} | {"augmentation"})
FIGURES = {"networks": "Fig. 2", "roughness_grid": "Table B.4", "augmentation": "Fig. 4", "segmentation_lr": "Fig. B.4",
           "freeze": "Fig. C.3", "skip": "Fig. B.6", "kernel_lr": "Fig. B.7", "features": "Fig. 6",
           "tap": "Sec. III-B", "block": "App. B.2.2", "enet_branch": "real time (ENet + roughness)",
           "deployed_seeds": "seed spread of the deployed trainings"}
METRIC = "val_mean_iou"


def jobs(values: dict[str, list[float]], key: str = "setting", errors: dict[tuple[str, int], str] | None = None):
    """A results table of src.train.sweep: one row per (setting, seed) with METRIC and no other metric."""
    rows = []
    for setting, metrics in values.items():
        for seed, value in enumerate(metrics):
            error = (errors or {}).get((setting, seed))
            rows.append({"job": len(rows), key: setting, "seed": str(seed), METRIC: None if error else value,
                         "val_class_average_accuracy": None, "val_rmse": None, "val_rmsle": None,
                         "val_range_ratio": None, "baseline_val_rmse": None, "camera_mean_iou": None,
                         "camera_class_average_accuracy": None, "seconds": 1.0, "error": error,
                         "overrides": ""})
    return pd.DataFrame.from_records(rows)


def by_setting(summary: pd.DataFrame, key: str = "setting") -> dict[str, pd.Series]:
    return {row[key]: row for _, row in summary.iterrows()}


def test_the_summary_gives_mean_and_sample_std_per_setting_and_compares_with_the_first():
    summary = by_setting(summarise(jobs({"a": [0.1, 0.2, 0.3], "b": [0.5, 0.6, 0.7], "c": [0.15, 0.3, 0.45]}),
                                   ["setting", "seed"]))
    assert list(summary) == ["a", "b", "c"]
    a, b, c = summary["a"], summary["b"], summary["c"]
    assert a["seeds"] == 3 and a["failed"] == 0 and bool(a["reference"]) and not bool(b["reference"])
    assert math.isclose(a[f"{METRIC}_mean"], 0.2) and math.isclose(a[f"{METRIC}_std"], 0.1)
    assert math.isclose(c[f"{METRIC}_mean"], 0.3) and math.isclose(c[f"{METRIC}_std"], 0.15)
    # paired over the seeds: b - a = 0.4 at every seed, so p ~ 0; c - a = 0.05, 0.1, 0.15: mean 0.1, sd 0.05,
    # t = 0.1 / (0.05 / sqrt 3) = 3.4641 with 2 df, two-sided p = 0.07418
    assert math.isclose(b[f"{METRIC}_difference"], 0.4) and b[f"{METRIC}_p"] < 1e-6
    assert math.isclose(c[f"{METRIC}_difference"], 0.1) and math.isclose(c[f"{METRIC}_p"], 0.07418, rel_tol=1e-4)
    assert pd.isna(a[f"{METRIC}_difference"]) and pd.isna(a[f"{METRIC}_p"])
    assert pd.isna(a["val_rmse_mean"])                                   # a metric no job has


def test_the_reference_is_found_by_value_also_when_written_as_another_number():
    summary = by_setting(summarise(jobs({"1e-2": [0.3, 0.4], "0.001": [0.5, 0.6]}, key="lr"), ["lr", "seed"],
                                   {"lr": "1e-3"}), key="lr")
    assert bool(summary["0.001"]["reference"]) and not bool(summary["1e-2"]["reference"])
    assert math.isclose(summary["1e-2"][f"{METRIC}_difference"], -0.2)


def test_a_failed_job_is_counted_and_left_out_of_the_statistics():
    summary = by_setting(summarise(jobs({"a": [0.1, 0.2, 9.0]}, errors={("a", 2): "ValueError: boom"}),
                                   ["setting", "seed"]))
    assert summary["a"]["seeds"] == 2 and summary["a"]["failed"] == 1
    assert math.isclose(summary["a"][f"{METRIC}_mean"], 0.15)


def test_one_seed_has_no_spread_and_no_p():
    summary = by_setting(summarise(jobs({"a": [0.1], "b": [0.9]}), ["setting", "seed"]))
    assert pd.isna(summary["b"][f"{METRIC}_std"]) and pd.isna(summary["b"][f"{METRIC}_p"])
    assert math.isclose(summary["b"][f"{METRIC}_difference"], 0.8)


@pytest.fixture
def composed():
    """compose(name, overrides): conf/sweep.yaml with +experiment=<name>, the hydra node included."""
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base=None):
        yield lambda name, *overrides: compose("sweep", [f"+experiment={name}", *overrides], return_hydra_config=True)
    GlobalHydra.instance().clear()


def swept_values(text: str) -> list[str]:
    """The values of a sweeper parameter: `a,b` or `range(0,n)`."""
    if text.startswith("range("):
        start, stop = (int(part) for part in text[len("range("):-1].split(","))
        return [str(value) for value in range(start, stop)]
    return text.split(",")


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_each_experiment_composes_into_a_valid_sweep_over_its_settings_and_the_seeds(composed, name):
    assert set(EXPERIMENTS) == set(FIGURES)
    config = composed(name)
    params = OmegaConf.to_container(config.hydra.sweeper.params, resolve=True)
    assert swept_values(params["seed"]) == ["0", "1", "2", "3", "4"]             # experiments.seeds = 5
    for key in params:
        assert OmegaConf.select(config, key, default="absent") != "absent", f"{name}: {key} is no config key"
    plain = OmegaConf.masked_copy(config, [key for key in config if key != "hydra"])
    settings = as_settings(SweepParams, OmegaConf.to_container(plain, resolve=True))
    assert settings.sweep.name == name and settings.sweep.figure == FIGURES[name]
    for key, value in settings.sweep.reference.items():
        assert any(same_value(v, value) for v in swept_values(params[key])), f"{name}: {key}={value} is not swept"
    assert swept_values(OmegaConf.to_container(composed(name, "experiments.seeds=3").hydra.sweeper.params,
                                               resolve=True)["seed"]) == ["0", "1", "2"]


# ---------------------------------------------------------------------------------------- smoke runs

@pytest.fixture(scope="module")
def workspace(tmp_path_factory, tiny_segmentation_workspace) -> Path:
    """Where the experiments run: a SegNet's weights at models/seg/segnet/model.pt, where the roughness
    experiments read it, and an (untrained) ENet's at models/seg/enet/model.pt for enet_branch."""
    root = tmp_path_factory.mktemp("experiments")
    for network in ("segnet", "enet"):
        (root / "models" / "seg" / network).mkdir(parents=True)
        (root / "models" / "seg" / network / "model.pt").write_bytes(
            (tiny_segmentation_workspace / "models" / "seg" / network / "model.pt").read_bytes())
    return root


@pytest.mark.slow
@pytest.mark.parametrize("name", CLI_RUNS)
def test_each_experiment_runs_and_summarises_its_settings_over_the_seeds(workspace, smoke_data, name):
    command = [sys.executable, "-m", "src.sweep", f"+experiment={name}", "profile=smoke", "experiments.seeds=2",
               "segmentation_training.epochs=1", "roughness_training.epochs=1", "optimizer=sgd", "loss=berhu",
               f"hydra.sweep.dir={workspace / 'jobs' / name}", f"sweep.terrain_dir={smoke_data / 'terrain'}",
               f"sweep.roughness_dir={smoke_data / 'roughness'}", f"sweep.camera_dir={smoke_data / 'camera'}",
               f"sweep.reports_dir={workspace / 'reports'}"]
    environment = {**os.environ, "OMP_NUM_THREADS": "1", "HYDRA_FULL_ERROR": "1", "TSRE_REUSE": "0",
                   "PYTHONPATH": os.pathsep.join(filter(None, [str(REPOSITORY), os.environ.get("PYTHONPATH")]))}
    result = subprocess.run(command, cwd=workspace, capture_output=True, text=True, timeout=600, env=environment)
    assert result.returncode == 0, result.stdout + result.stderr
    results = pd.read_csv(workspace / "reports" / name / "results.csv")
    summary = pd.read_csv(workspace / "reports" / name / "summary.csv")
    assert results["error"].isna().all(), results["error"].tolist()
    assert len(results) == 2 * len(summary) and (summary["seeds"] == 2).all()
    assert summary["reference"].sum() == 1
    metric = "val_mean_iou" if summary["val_mean_iou_mean"].notna().all() else "val_rmse"
    for _, row in summary.iterrows():
        assert math.isfinite(row[f"{metric}_mean"]) and math.isfinite(row[f"{metric}_std"])
