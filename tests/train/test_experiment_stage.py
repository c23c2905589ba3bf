"""The stage that runs a study experiment inside `dvc repro` (src/train/experiment.py): its points are
the ones Hydra's basic sweeper makes of the same conf/experiment file, each with the configuration a
hand sweep composes; the profile's sizes reach only the part an experiment trains; a bad setting stops
it before anything trains; and a run writes the table the report reads, reusing finished trainings."""

from __future__ import annotations

import json

import pandas as pd
import pytest
import yaml
from hydra import compose, initialize_config_dir
from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
from hydra.core.global_hydra import GlobalHydra
from omegaconf import OmegaConf

from src.core.errors import ConfigError
from src.params import compose_params
from src.train.experiment import applied, expand, experiment_config, experiment_names, parse_overrides, run_experiment
from src.train.sweep import CONFIG_DIR


def params_tree(*overrides: str):
    """params.yaml's tree as `python -m src.params` writes it."""
    return OmegaConf.create(compose_params(list(overrides)))


def point_strings(point) -> list[str]:
    return [f"{key}={text}" for key, text, _ in point]


def hydra_composed(overrides: list[str]) -> dict:
    """conf/sweep.yaml as a job of a hand sweep with `overrides` sees it, without the hydra node."""
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base=None):
        return OmegaConf.to_container(compose("sweep", overrides), resolve=True)


@pytest.mark.parametrize("name", experiment_names())
def test_the_points_are_hydras_basic_sweeper_jobs_with_the_configuration_a_hand_sweep_composes(name):
    config, swept = experiment_config(name, params_tree())
    points = expand(swept, name)
    lines = [f"{key}={value}" for key, value in swept.items()]
    assert [point_strings(point) for point in points] == BasicSweeper.split_arguments(parse_overrides(lines, name),
                                                                                      None)[0]
    for point in (points[0], points[-1]):
        ours = OmegaConf.to_container(applied(config, point), resolve=True)
        theirs = hydra_composed([f"+experiment={name}", *point_strings(point)])
        # params.yaml holds resolved values: conf's `network: ${model}` stays the base model there; a job
        # trains the branch on its own `model` either way (src.train.sweep.train_and_evaluate)
        for tree in (ours, theirs):
            del tree["roughness_training"]["network"]
        assert ours == theirs, f"{name} {point_strings(point)}"


def test_the_sizes_reach_only_the_part_an_experiment_trains():
    params = params_tree("experiments.seeds=2", "experiments.segmentation=['segmentation_training.epochs=1']",
                         "experiments.roughness=['roughness_training.epochs=1','roughness_training.batch_size=5']")
    from src.train.experiment import sizes

    for name, expected in (("freeze", ["segmentation_training.epochs=1"]),
                           ("skip", ["roughness_training.epochs=1", "roughness_training.batch_size=5"])):
        config, swept = experiment_config(name, params)
        assert sizes(config, list(config.sweep.stages)) == expected
        assert {point_strings(point)[-1] for point in expand(swept, name)} == {"seed=0", "seed=1"}


def test_an_experiment_that_is_not_there_names_the_known_ones():
    with pytest.raises(ConfigError, match="no conf/experiment/nothing.yaml .*known: .*freeze"):
        experiment_config("nothing", params_tree())


def test_a_bad_setting_stops_the_experiment_before_anything_trains(tmp_path):
    params = params_tree("experiments.roughness=['roughness_training.epochs=0']")
    with pytest.raises(ConfigError, match="epochs"):
        run_experiment("skip", params, tmp_path / "table", tmp_path / "jobs", tmp_path)
    assert not (tmp_path / "table").exists() and not (tmp_path / "jobs").exists()


@pytest.mark.slow
def test_a_run_writes_the_table_and_a_rerun_copies_every_finished_training(tmp_path, smoke_data,
                                                                          tiny_segmentation_workspace, capsys):
    (tmp_path / "data").mkdir()
    for name in ("terrain", "roughness"):
        (tmp_path / "data" / name).symlink_to(smoke_data / name)
    (tmp_path / "models" / "seg" / "segnet").mkdir(parents=True)
    (tmp_path / "models" / "seg" / "segnet" / "model.pt").write_bytes(
        (tiny_segmentation_workspace / "models" / "seg" / "segnet" / "model.pt").read_bytes())
    params = params_tree("profile=smoke", "experiments.seeds=2",
                         "experiments.roughness=['roughness_training.epochs=1']")
    table = run_experiment("skip", params, tmp_path / "table", tmp_path / "jobs", tmp_path)
    results, summary = pd.read_csv(table), pd.read_csv(tmp_path / "table" / "summary.csv")
    assert results["error"].isna().all() and len(results) == 4
    assert summary["seeds"].tolist() == [2, 2] and summary["reference"].tolist() == [True, False]
    info = json.loads((tmp_path / "table" / "sweep.json").read_text())
    assert info["stage"] == "experiment@skip" and info["sizes"] == ["roughness_training.epochs=1"]
    assert info["figure"] == "Fig. B.6" and info["seeds"] == 2
    assert all("roughness_training.epochs=1" in line for line in results["overrides"])
    curves = pd.read_csv(tmp_path / "table" / "curves.csv")      # one epoch of each job's roughness training
    assert curves[["job", "part", "epoch"]].values.tolist() == [[job, "roughness", 1] for job in range(4)]
    history = pd.read_csv(tmp_path / "jobs" / "3" / "rough" / "history.tsv", sep="\t")
    assert curves.loc[3, "val_rmse"] == history.loc[0, "val_rmse"]
    capsys.readouterr()
    again = run_experiment("skip", params, tmp_path / "again", tmp_path / "jobs-again", tmp_path)
    assert capsys.readouterr().out.count("reused the finished training") == 4
    metrics = ["val_rmse", "val_rmsle", "val_range_ratio"]
    assert pd.read_csv(again)[metrics].equals(results[metrics])
    assert yaml.safe_load((tmp_path / "again" / "sweep.json").read_text())["name"] == "skip"
