"""`python -m benchmarks.training`: each training step split into data loading, host->device copy,
forward + loss, backward and optimizer step, on the smoke profile, against the rule that data loading
stays under 10 % of a training step. Schema and sums only, never times."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from benchmarks import training
from src.core.atomic import write_json
from src.data.build_roughness import build_roughness_dataset
from src.data.build_terrain import build_terrain_dataset
from src.data.datasets import RoughnessDataset, TerrainSegmentationDataset
from src.models import build_model
from src.train.checkpoint import save_weights

PARTS = {"data", "to_device", "forward_loss", "backward", "optimizer"}


@pytest.fixture(scope="module")
def built(tmp_path_factory, raw_root, smoke_params, smoke_settings) -> Path:
    """data/{terrain,roughness} of the smoke profile and untrained models/seg/segnet/model.pt."""
    root = tmp_path_factory.mktemp("built")
    data = replace(smoke_settings.data, ade20k_root=str(raw_root / "ade20k" / "ADEChallengeData2016"),
                   ade20k_layout="sceneparsing", opensurfaces_root=str(raw_root / "opensurfaces"))
    (root / "data" / "terrain").mkdir(parents=True)
    write_json(root / "data/terrain/stats.json",
               build_terrain_dataset(data, smoke_settings.terrain, 0, root / "data/terrain"))
    stats = build_roughness_dataset(str(raw_root / "geomat"), smoke_settings.roughness, root / "data/roughness")
    write_json(root / "data/roughness/stats.json", stats)
    save_weights(root / "models/seg/segnet/model.pt", build_model("segnet", 6, **smoke_params["models"]["segnet"]))
    return root


def test_every_training_step_is_split_into_parts_whose_shares_sum_to_one(built, tmp_path, capsys):
    out = tmp_path / "training.json"
    report = training.main(["--profile", "smoke", "--steps", "5", "--warmup", "1", "--threads", "1",
                             "--data", str(built / "data"), "--models", str(built / "models"), "--out", str(out)])
    assert json.loads(out.read_text()) == report
    assert {"profile", "device", "threads", "torch", "steps", "warmup", "load_average", "target",
            "meets_target"} <= set(report)
    assert report["profile"] == "smoke" and report["threads"] == 1 and report["steps"] == 5
    assert report["target"] == 0.10
    records = report["records"]
    assert [(r["training"], r["stage"]) for r in records] == [
        ("segnet", "train_segmentation@segnet"), ("enet", "train_segmentation@enet"),
        ("roughness", "train_roughness@sgd-berhu")]
    for record in records:
        assert set(record["parts"]) == PARTS
        assert all(part["ms"] >= 0 and 0 <= part["share"] <= 1 for part in record["parts"].values())
        assert sum(part["share"] for part in record["parts"].values()) == pytest.approx(1.0, abs=1e-3)
        assert sum(part["ms"] for part in record["parts"].values()) == pytest.approx(record["ms_per_step"], abs=0.01)
        assert record["data_loading_share"] == record["parts"]["data"]["share"]
        assert record["meets_target"] == (record["data_loading_share"] < 0.10)
        assert record["num_workers"] == 0 and record["samples_per_s"] > 0
    # the smoke sizes; 1 + 5 steps of batch 4 (segmentation) or 8 (roughness) run into a second epoch
    assert [(r["batch_size"], r["input_size"]) for r in records] == [(4, "32x64"), (4, "32x64"), (8, "100x100")]
    assert len(TerrainSegmentationDataset(built / "data/terrain", "train")) < 6 * 4
    assert len(RoughnessDataset(built / "data/roughness", "train")) < 6 * 8
    assert records[0]["samples"] <= 5 * 4 and records[2]["network"] == "segnet"
    assert report["meets_target"] == all(r["meets_target"] for r in records)
    assert "data share" in capsys.readouterr().out


@pytest.mark.parametrize(("which", "empty", "missing", "stage"), [
    ("segnet", "data", "terrain/stats.json", "build_terrain"),
    ("roughness", "data", "roughness/stats.json", "build_roughness"),
    ("roughness", "models", "seg/segnet/model.pt", "train_segmentation@segnet")])
def test_a_missing_input_is_one_line_naming_the_path_and_the_stage(built, tmp_path, capsys, which, empty, missing,
                                                                   stage):
    folders = {"data": built / "data", "models": built / "models", empty: tmp_path / empty}
    out = tmp_path / "training.json"
    with pytest.raises(SystemExit) as error:
        training.main(["--profile", "smoke", "--trainings", which, "--steps", "1", "--data", str(folders["data"]),
                       "--models", str(folders["models"]), "--out", str(out)])
    path = tmp_path / empty / missing
    assert error.value.code == 1
    assert capsys.readouterr().err == (f"error: benchmarks.training: {path}: missing (run the {stage} stage first: "
                                       f"dvc repro {stage})\n")
    assert not out.exists()
