"""The pretrain stage's weights feed fine-tuning (App. C.1): a network trained on a source task loads
through segmentation_training.pretrained with every tensor but its classifier, the fine-tuning's
summary names the file by sha256, and the same seed pretrains the same bytes."""

from __future__ import annotations

import copy
import csv
import json
import subprocess
import sys

import pytest
import torch

from src.core.config import as_params
from src.models.pretrained import file_sha256, pretrained_source
from src.models.trained import build_segmentation_network
from src.train.checkpoint import read_checkpoint
from src.train.jobs import segmentation_job
from src.train.pretraining import pretrain
from tests.helpers import REPOSITORY


@pytest.fixture(scope="module")
def source_params(smoke_params, raw_root) -> dict:
    params = copy.deepcopy(smoke_params)
    params["data"].update(ade20k_root=str(raw_root / "ade20k" / "ADEChallengeData2016"),
                          opensurfaces_root=str(raw_root / "opensurfaces"))
    params["pretraining"]["epochs"] = 1
    return params


def _pretrained(network, params, smoke_data, folder):
    return pretrain(network, "scenes", as_params(params), smoke_data / "terrain" / "val" / "index.csv", folder,
                    folder.parent / f"{folder.name}.ckpt", progress=False)


@pytest.mark.parametrize("network", ["segnet", "enet"])
def test_every_tensor_but_the_classifier_comes_from_the_pretrained_file(source_params, smoke_data, tmp_path, network):
    summary = _pretrained(network, source_params, smoke_data, tmp_path / "pretrained")
    weights = tmp_path / "pretrained" / "model.pt"
    source = read_checkpoint(weights)["model"]
    model = build_segmentation_network(network, as_params(source_params).models, str(weights))
    own = model.state_dict()
    carried = [key for key in own if not key.startswith("classifier.")]
    assert carried and all(torch.equal(own[key], source[key]) for key in carried)
    classifier = [key for key in own if key.startswith("classifier.") and own[key].ndim > 1]
    assert classifier and all(own[key].shape != source[key].shape for key in classifier)   # 6 terrain classes
    assert summary["num_classes"] == len(summary["classes"]) and summary["num_classes"] != 6


def test_the_terrain_val_photos_are_not_pretrained_on(source_params, smoke_data, tmp_path):
    summary = _pretrained("segnet", source_params, smoke_data, tmp_path / "pretrained")
    with (smoke_data / "terrain" / "val" / "index.csv").open() as handle:
        val_ade = [row for row in csv.DictReader(handle) if "/ade20k/" in row["source_file"]]
    assert summary["images"]["terrain_val_left_out"] == len(val_ade) > 0


def test_fine_tuning_names_the_pretrained_file_and_the_same_seed_pretrains_the_same_bytes(source_params, smoke_data,
                                                                                          tmp_path):
    _pretrained("segnet", source_params, smoke_data, tmp_path / "first")
    _pretrained("segnet", source_params, smoke_data, tmp_path / "second")
    weights = tmp_path / "first" / "model.pt"
    assert file_sha256(weights) == file_sha256(tmp_path / "second" / "model.pt")
    params = copy.deepcopy(source_params)
    params["segmentation_training"].update(epochs=1, pretrained={"segnet": str(weights)})
    segmentation_job("segnet", as_params(params), smoke_data / "terrain", tmp_path / "seg", tmp_path / "seg.ckpt",
                     progress=False, cache=tmp_path / "runs")
    summary = json.loads((tmp_path / "seg" / "summary.json").read_text())
    assert summary["pretrained"]["sha256"] == file_sha256(weights)


def test_the_fingerprint_is_the_same_in_another_process_so_a_killed_pretraining_resumes(source_params, smoke_data):
    script = """
import json, sys
from src.core.config import as_params
from src.data.source_tasks import read_source_task
from src.train.pretraining import pretraining_fingerprint
params = as_params(json.loads(sys.argv[1]))
task = read_source_task("scenes", params.data, sys.argv[2], (params.terrain.width, params.terrain.height))
print(pretraining_fingerprint("segnet", task, params))
"""
    index = smoke_data / "terrain" / "val" / "index.csv"
    keys = {subprocess.run([sys.executable, "-c", script, json.dumps(source_params), str(index)], cwd=REPOSITORY,
                           capture_output=True, text=True, check=True).stdout.strip() for _ in range(2)}
    assert len(keys) == 1 and len(keys.pop()) == 16


def test_a_weights_file_is_named_by_its_path_inside_the_repository_and_by_its_name_outside(tmp_path, monkeypatch):
    weights = tmp_path / "inside" / "w.pt"
    weights.parent.mkdir()
    torch.save({"state_dict": {}}, weights)
    monkeypatch.chdir(tmp_path)
    assert pretrained_source("inside/w.pt")["file"] == "inside/w.pt"
    assert pretrained_source(str(weights))["file"] == "w.pt"
    monkeypatch.chdir(tmp_path / "inside")
    assert pretrained_source("../inside/w.pt")["file"] == "w.pt"
