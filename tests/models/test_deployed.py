"""Stage export_model: the selected model (model + optimizer-loss branch) in one self-describing
weights file and a BN-folded ONNX graph that agrees with PyTorch at any size."""

from __future__ import annotations

import copy
import json

import pytest
import torch

from src.core.config import as_params
from src.core.errors import ConfigError, DataError
from src.deploy.deployed import assemble, load_deployed
from src.models import build_model
from src.train.checkpoint import save_weights
from stages.export_model import export_model


def _branch_output(params: dict, root, name: str) -> torch.nn.Module:
    """A roughness training's model.pt, as train_roughness writes it (untrained weights suffice)."""
    torch.manual_seed(1)
    model = build_model(f"{params['model']}_roughness", 6, **params["models"][params["model"]],
                        **params["roughness_branch"]).eval()
    save_weights(root / "models/rough" / name / "model.pt", model, network=params["model"])
    return model


@pytest.fixture
def params(smoke_params):
    chosen = copy.deepcopy(smoke_params)
    chosen["export"]["check_size"] = [24, 40]
    return chosen


def with_roughness_val(root, smoke_data):
    """data/roughness under `root`: the split export_model calibrates the robot's threshold on."""
    (root / "data").mkdir(exist_ok=True)
    (root / "data/roughness").symlink_to(smoke_data / "roughness", target_is_directory=True)


def test_export_writes_a_model_that_rebuilds_itself_and_an_onnx_graph(params, tmp_path, monkeypatch, smoke_data):
    monkeypatch.chdir(tmp_path)
    with_roughness_val(tmp_path, smoke_data)
    params.update(optimizer="adam", loss="euclidean")
    trained = _branch_output(params, tmp_path, "adam-euclidean")
    export_model(as_params(params))
    summary = json.loads((tmp_path / "models/deployed/summary.json").read_text())
    assert summary["source"] == "models/rough/adam-euclidean/model.pt"
    assert summary["optimizer"] == "adam" and summary["network"] == params["model"]
    assert max(summary["max_abs_diff_onnx_vs_pytorch"].values()) < 1e-4
    model, metadata = load_deployed(tmp_path / "models/deployed/model.pt")
    assert metadata["confidence_threshold"] == params["inference"]["confidence_threshold"]
    calibration = metadata["roughness_threshold"]
    assert summary["roughness_threshold"] == calibration
    assert calibration["cut_cm"] == params["robot"]["roughness_cut_cm"]
    assert 0 < calibration["pixels_above_cut"] < calibration["pixels"] and calibration["threshold_cm"] > 0
    image = torch.rand(1, 3, 33, 47)                     # another size than the export's
    with torch.inference_mode():
        for ours, theirs in zip(model(image), trained(image), strict=True):
            assert torch.equal(ours, theirs)
    assert (tmp_path / "models/deployed/model.onnx").stat().st_size > 0


def test_export_needs_the_selected_branch_and_its_network(params, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(DataError, match="models/rough/sgd-berhu/model.pt: missing"):
        export_model(as_params({**params, "optimizer": "sgd", "loss": "berhu"}))
    other = copy.deepcopy(params)
    other["roughness_training"]["network"] = "enet" if params["model"] == "segnet" else "segnet"
    with pytest.raises(ConfigError, match="roughness_training.network"):
        assemble(as_params(other), tmp_path / "unused.pt")


def test_load_deployed_refuses_weights_that_do_not_describe_a_model(tmp_path):
    save_weights(tmp_path / "segnet.pt", build_model("segnet", 6, width=0.125))
    with pytest.raises(DataError, match="not a deployed terrain model"):
        load_deployed(tmp_path / "segnet.pt")
    (tmp_path / "noise.pt").write_bytes(b"\x00not a checkpoint")
    with pytest.raises(DataError, match="noise.pt: not a PyTorch checkpoint"):
        load_deployed(tmp_path / "noise.pt")
