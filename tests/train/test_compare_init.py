"""Stage compare_init (Fig. C.2, App. C.1): SegNet fine-tuned from each weights file, each run naming
its file by sha256; with fewer than two files nothing trains and the output says what is missing; a
changed file at the same path is a new run (never resumed from the old file's checkpoint)."""

from __future__ import annotations

import copy
import hashlib
import json
from dataclasses import replace
from pathlib import Path

import pandas as pd
import pytest
import torch

from src.core.atomic import write_json
from src.core.config import as_params
from src.models.trained import build_segmentation_network
from src.models.weights import read_checkpoint, save_weights
from src.train.compare_init import compare_init
from src.train.segmentation import segmentation_fingerprint


@pytest.fixture(scope="module")
def workspace(tmp_path_factory, raw_root, smoke_params, smoke_settings) -> Path:
    """data/terrain of the smoke profile and two SegNet weights files of different seeds."""
    from src.data.build_terrain import build_terrain_dataset

    root = tmp_path_factory.mktemp("init-comparison")
    terrain = root / "data" / "terrain"
    terrain.mkdir(parents=True)
    data = replace(smoke_settings.data, ade20k_root=str(raw_root / "ade20k" / "ADEChallengeData2016"),
                   opensurfaces_root=str(raw_root / "opensurfaces"))
    stats = build_terrain_dataset(data, smoke_settings.terrain, 0, terrain)
    write_json(terrain / "stats.json", stats)
    for seed, name in enumerate(("first.pt", "second.pt")):
        torch.manual_seed(seed + 10)
        model = build_segmentation_network("segnet", as_params(smoke_params).models)
        save_weights(root / name, model, network="segnet", num_classes=6, model_settings={"preprocessing": "unit"})
    return root


def params_with(smoke_params: dict, weights: dict) -> object:
    params = copy.deepcopy(smoke_params)
    params["segmentation_training"]["epochs"] = 1
    params["init_comparison"]["weights"] = weights
    params["experiments"]["seeds"] = 2
    return as_params(params)


def test_each_file_trains_its_own_network_named_by_its_sha256(workspace, smoke_params, monkeypatch):
    monkeypatch.chdir(workspace)
    weights = {"cityscapes": str(workspace / "first.pt"), "sun_rgbd": str(workspace / "second.pt")}
    comparison = compare_init(params_with(smoke_params, weights))
    results = comparison.pop("results")
    assert comparison == {"network": "segnet", "given": ["cityscapes", "sun_rgbd"], "not_given": [],
                          "trained": ["cityscapes", "sun_rgbd"]}
    assert json.loads(Path("models/init/comparison.json").read_text()) == {**comparison, "results": results}
    assert [[result["seed"] for result in results[name]] for name in weights] == [[0, 1], [0, 1]]
    first = results["cityscapes"]
    assert first[0]["val_mean_iou"] == json.loads(Path("models/init/cityscapes/summary.json").read_text())[
        "val_mean_iou"]                                        # the folder holds seed 0's training
    assert Path("checkpoints/init/cityscapes/seed-1/model.pt").is_file()
    curves = pd.read_csv("models/init/curves.csv")          # every seed's curve, seed 1's from its checkpoint folder
    assert curves[["name", "seed", "epoch"]].values.tolist() == [[name, seed, 1] for name in weights for seed in (0, 1)]
    seed_1 = pd.read_csv("checkpoints/init/sun_rgbd/seed-1/history.tsv", sep="\t")
    assert curves.loc[3, "val_mean_iou"] == seed_1.loc[0, "val_mean_iou"]
    trained = {}
    for name, path in weights.items():
        summary = json.loads(Path(f"models/init/{name}/summary.json").read_text())
        assert summary["pretrained"] == {"file": Path(path).name, "converted_from": [],
                                         "sha256": hashlib.sha256(Path(path).read_bytes()).hexdigest()}
        assert summary["epoch"] == 1 and Path(f"models/init/{name}/history.tsv").is_file()
        trained[name] = read_checkpoint(f"models/init/{name}/model.pt")["model"]
    # started from different weights, one epoch of the same data: different networks
    assert any(not torch.equal(trained["cityscapes"][key], trained["sun_rgbd"][key]) for key in trained["cityscapes"])


def test_with_fewer_than_two_files_nothing_trains_and_the_missing_one_is_named(workspace, smoke_params, monkeypatch,
                                                                              tmp_path):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "data").symlink_to(workspace / "data")
    comparison = compare_init(params_with(smoke_params, {"cityscapes": str(workspace / "first.pt"),
                                                         "sun_rgbd": None}))
    assert comparison == {"network": "segnet", "given": ["cityscapes"], "not_given": ["sun_rgbd"], "trained": [],
                          "results": {}}
    assert sorted(p.name for p in (tmp_path / "models" / "init").iterdir()) == ["comparison.json"]


def test_a_changed_weights_file_at_the_same_path_is_a_new_run(workspace, smoke_params, tmp_path):
    path = tmp_path / "weights.pt"
    path.write_bytes((workspace / "first.pt").read_bytes())
    params = copy.deepcopy(smoke_params)
    params["segmentation_training"]["pretrained"] = {"segnet": str(path)}
    terrain = workspace / "data" / "terrain"
    before = segmentation_fingerprint("segnet", as_params(params), terrain)
    path.write_bytes((workspace / "second.pt").read_bytes())
    after = segmentation_fingerprint("segnet", as_params(params), terrain)
    assert before != after
