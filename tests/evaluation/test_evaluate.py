"""The evaluate stage (App. D.3): scores against hand-computed confusion matrices (a class
absent from the ground truth included), the confidence threshold on hand-made logits, RMSE / RMSLE
on known arrays, the output schemas, byte-identical reruns and one-line errors for bad weights.
Everything runs on tiny datasets and models written to tmp_path (no data/ or models/ needed)."""

from __future__ import annotations

import copy
import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from src.core.config import as_params
from src.core.config.models import TRAINED_NETWORKS
from src.core.config.training import LOSSES, OPTIMIZERS
from src.core.errors import ConfigError, DataError
from src.core.stage import run_stage
from src.data.datasets import TerrainSegmentationDataset
from src.data.images import write_png
from src.evaluation.files import npz_bytes, rounded
from src.evaluation.metrics import (
    CONFUSION_ROWS,
    absent_classes,
    absent_note,
    roughness_scores,
    segmentation_scores,
    value_range,
)
from src.evaluation.predictions import segmentation_confusions
from src.evaluation.run import ROUGHNESS_GRID, Paths, evaluate, write_outputs
from src.models.terrain_model import TerrainModel
from src.models.trained import build_segmentation_network, load_segmentation
from src.train.checkpoint import save_weights
from stages.evaluate import stage

REPOSITORY = Path(__file__).resolve().parents[2]
CONSTANTS = {name: 0.2 + 0.1 * i for i, name in enumerate(f"{o}-{lo}" for o, lo in ROUGHNESS_GRID)}


# ---------------------------------------------------------------- tiny inputs

def _write_terrain(root: Path, rng: np.random.Generator) -> None:
    """data/terrain/val: three 32x64 images, names out of order; metal (3) never in the labels."""
    for name in ("b", "a", "c"):
        write_png(root / "val" / "images" / f"{name}.png", rng.integers(0, 256, (32, 64, 3), dtype=np.uint8))
        write_png(root / "val" / "labels" / f"{name}.png", rng.choice([0, 1, 2, 4, 5, 6], (32, 64)).astype(np.uint8))


def _write_roughness(root: Path, rng: np.random.Generator) -> None:
    """data/roughness/{train,val}: 32x32 patches in build_roughness's format."""
    for split, count in (("train", 2), ("val", 3)):
        (root / split).mkdir(parents=True)
        for i in range(count):
            valid = rng.random((32, 32)) < 0.8
            np.savez(root / split / f"p{i}.npz", image=rng.integers(0, 256, (32, 32, 3), dtype=np.uint8),
                     roughness=np.where(valid, rng.uniform(0, 2, (32, 32)), 0).astype(np.float32),
                     valid=valid, class_index=np.int64(i))


def _write_models(models: Path, params: dict) -> None:
    """Untrained SegNet / ENet, and one combined model per grid entry whose branch outputs a known
    constant (zero head weights, bias = CONSTANTS[name])."""
    torch.manual_seed(0)
    settings = as_params(params).models
    for network in TRAINED_NETWORKS:
        model = build_segmentation_network(network, settings)
        save_weights(models / "seg" / network / "model.pt", model, network=network, num_classes=6)
    base = build_segmentation_network("segnet", settings)
    for optimizer, loss in ROUGHNESS_GRID:
        model = TerrainModel(copy.deepcopy(base), **params["roughness_branch"])
        with torch.no_grad():
            model.roughness.start_from_constant(CONSTANTS[f"{optimizer}-{loss}"])
        save_weights(models / "rough" / f"{optimizer}-{loss}" / "model.pt", model, network="segnet",
                     optimizer=optimizer, loss=loss)


@pytest.fixture(scope="module")
def params(smoke_params) -> dict:
    params = copy.deepcopy(smoke_params)
    params.update(optimizer="sgd", loss="euclidean")
    params["roughness_training"]["network"] = "segnet"
    params["evaluate"]["samples"] = 2
    return params


@pytest.fixture(scope="module")
def inputs(tmp_path_factory, params) -> Path:
    """A repository-like folder with data/terrain, data/roughness and models/ (read-only for tests)."""
    root = tmp_path_factory.mktemp("evaluate")
    rng = np.random.default_rng(0)
    _write_terrain(root / "data" / "terrain", rng)
    _write_roughness(root / "data" / "roughness", rng)
    _write_models(root / "models", params)
    return root


def _paths(inputs: Path, out: Path, models: Path | None = None) -> Paths:
    return Paths(terrain=inputs / "data/terrain", roughness=inputs / "data/roughness",
                 models=models or inputs / "models", metrics=out / "metrics", evaluation=out / "evaluation")


@pytest.fixture(scope="module")
def outputs(tmp_path_factory, inputs, params) -> Path:
    out = tmp_path_factory.mktemp("outputs")
    stage(as_params(params), _paths(inputs, out))
    return out


def _models_copy(inputs: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(inputs / "models", tmp_path / "models"))


# ---------------------------------------------------------------- scores by hand

def _cm(rows: dict[int, list[int]]) -> np.ndarray:
    cm = np.zeros((6, 7), np.int64)
    for row, values in rows.items():
        cm[row] = values
    return cm


def test_scores_by_hand_with_a_class_absent_from_the_ground_truth():
    # sand: 3 right, 1 -> wood, 1 made unlabelled; wood: 2 right, 2 -> sand; metal: never in the
    # ground truth but predicted once for a stone pixel; stone: 1 right; road, grass: 4 right each
    cm = _cm({0: [3, 1, 0, 0, 0, 0, 1], 1: [2, 2, 0, 0, 0, 0, 0], 2: [0, 0, 1, 1, 0, 0, 0],
              4: [0, 0, 0, 0, 4, 0, 0], 5: [0, 0, 0, 0, 0, 4, 0]})
    result = segmentation_scores(cm)
    expected_iou = {"sand": 3 / (5 + 5 - 3), "wood": 2 / (4 + 3 - 2), "stone": 1 / 2, "metal": None,
                    "road_sidewalk": 1.0, "grass": 1.0}
    defined = [v for v in expected_iou.values() if v is not None]
    payload = rounded(result)
    for name, value in expected_iou.items():
        assert payload["iou"][name] == (None if value is None else pytest.approx(value, abs=1e-6))
    assert payload["class_accuracy"]["metal"] is None                 # undefined, not 0
    assert result["mean_iou"] == pytest.approx(sum(defined) / 5)      # metal left out of the mean
    assert result["class_average_accuracy"] == pytest.approx((3 / 5 + 2 / 4 + 1 / 2 + 1 + 1) / 5)
    assert result["pixel_accuracy"] == pytest.approx(14 / 19)
    assert absent_classes(cm) == ["metal"]
    note = absent_note(["metal"])
    assert note["names"] == "metal" and note["count"] == 1 and "null" in note["note"]
    assert absent_note([])["names"] == ""


class _FixedLogits(torch.nn.Module):
    """A 'network' whose output is given: one 1x6x2x3 batch."""

    def __init__(self, logits: torch.Tensor):
        super().__init__()
        self.logits = logits

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.logits[: len(images)]


def test_the_threshold_turns_a_low_confidence_pixel_into_a_miss_of_its_true_class():
    labels = torch.tensor([[0, 0, 1], [1, 2, 6]])
    logits = torch.zeros(1, 6, 2, 3)
    confident = {(0, 0): 0, (0, 2): 0, (1, 0): 1, (1, 1): 2, (1, 2): 5}
    for (y, x), label in confident.items():
        logits[0, label, y, x] = 10.0
    logits[0, 0, 0, 1] = 0.1                     # arg-max sand, top probability ~0.18 < 0.4
    dataset = [(torch.zeros(3, 2, 3), labels)]
    matrices, predicted = segmentation_confusions(_FixedLogits(logits), dataset, threshold=0.4, samples=1)
    np.testing.assert_array_equal(matrices["without_threshold"], _cm({0: [2, 0, 0, 0, 0, 0, 0],
                                                                      1: [1, 1, 0, 0, 0, 0, 0],
                                                                      2: [0, 0, 1, 0, 0, 0, 0]}))
    np.testing.assert_array_equal(matrices["with_threshold"], _cm({0: [1, 0, 0, 0, 0, 0, 1],
                                                                   1: [1, 1, 0, 0, 0, 0, 0],
                                                                   2: [0, 0, 1, 0, 0, 0, 0]}))
    np.testing.assert_array_equal(predicted, [[[0, 6, 0], [1, 2, 5]]])
    without, with_ = (segmentation_scores(matrices[mode]) for mode in ("without_threshold", "with_threshold"))
    assert without["mean_iou"] == pytest.approx((2 / 3 + 1 / 2 + 1) / 3)
    assert with_["mean_iou"] == pytest.approx((1 / 3 + 1 / 2 + 1) / 3)
    assert (without["pixel_accuracy"], with_["pixel_accuracy"]) == (pytest.approx(4 / 5), pytest.approx(3 / 5))
    assert with_["class_accuracy"]["sand"] == 0.5 and without["class_accuracy"]["sand"] == 1.0


def test_the_counts_do_not_depend_on_the_batch_size(inputs, params):
    dataset = TerrainSegmentationDataset(inputs / "data/terrain", "val")
    model = load_segmentation("segnet", as_params(params).models, inputs / "models/seg/segnet/model.pt")
    (one, first_one), (two, first_two) = (segmentation_confusions(model, dataset, 0.2, 1, batch_size=size)
                                          for size in (1, 2))
    for mode in one:
        np.testing.assert_array_equal(one[mode], two[mode])
    np.testing.assert_array_equal(first_one, first_two)


def test_roughness_summary_on_known_arrays():
    truth = np.array([[0.0, 1.0], [3.0, 99.0]])
    predicted = np.array([[1.0, 1.0], [1.0, 50.0]])
    valid = np.array([[True, True], [True, False]])
    result = roughness_scores(predicted, truth, valid)
    assert result["rmse"] == pytest.approx(math.sqrt((1 + 0 + 4) / 3))
    assert result["rmsle"] == pytest.approx(math.sqrt((math.log(2) ** 2 + (math.log(2) - math.log(4)) ** 2) / 3))
    assert result["predicted_range_cm"] == {"min": 1.0, "max": 1.0}              # the invalid 50 is left out
    assert value_range(truth, valid) == {"min": 0.0, "max": 3.0}


def test_rounded_and_npz_bytes_are_stable():
    assert rounded({"a": float("nan"), "b": np.float32(0.1234567891), "c": -1e-9, "d": np.int64(3)}) == \
        {"a": None, "b": 0.123457, "c": 0.0, "d": 3}
    arrays = {"z": np.arange(6, dtype=np.float32).reshape(2, 3), "names": np.array(["a", "b"])}
    assert npz_bytes(arrays) == npz_bytes(dict(reversed(arrays.items())))
    import io

    with np.load(io.BytesIO(npz_bytes(arrays)), allow_pickle=False) as data:
        np.testing.assert_array_equal(data["z"], arrays["z"])
        assert list(data["names"]) == ["a", "b"]


# ---------------------------------------------------------------- the stage's outputs

def _scalars_only(node, where="") -> None:
    if isinstance(node, dict):
        for key, value in node.items():
            _scalars_only(value, f"{where}.{key}")
    else:
        assert node is None or isinstance(node, int | float | str), f"{where} is {type(node).__name__}"


def test_segmentation_metrics_file(outputs, capsys):
    metrics = json.loads((outputs / "metrics/segmentation.json").read_text())
    _scalars_only(metrics)
    assert metrics["threshold"] == 0.4 and metrics["val_images"] == 3 and metrics["labelled_pixels"] > 0
    assert set(metrics["models"]) == set(TRAINED_NETWORKS)
    assert metrics["absent_classes"]["names"] == "metal"
    for modes in metrics["models"].values():
        assert set(modes) == {"with_threshold", "without_threshold"}
        for result in modes.values():
            assert set(result) == {"mean_iou", "class_average_accuracy", "pixel_accuracy", "iou", "class_accuracy"}
            assert list(result["iou"]) == sorted(CONFUSION_ROWS) and result["iou"]["metal"] is None
            defined = [v for v in result["iou"].values() if v is not None]
            assert result["mean_iou"] == pytest.approx(sum(defined) / len(defined), abs=1e-5)


def test_confusion_matrices_agree_with_the_metrics_and_the_labels(outputs, inputs):
    matrices = json.loads((outputs / "evaluation/confusion_matrices.json").read_text())
    metrics = json.loads((outputs / "metrics/segmentation.json").read_text())
    assert matrices["columns"] == [*matrices["classes"], "unlabelled"] and len(matrices["classes"]) == 6
    dataset = TerrainSegmentationDataset(inputs / "data/terrain", "val")
    labels = np.stack([dataset[i][1].numpy() for i in range(len(dataset))])
    truth_counts = [int((labels == c).sum()) for c in range(6)]
    for network, modes in matrices["models"].items():
        for mode, rows in modes.items():
            cm = np.array(rows)
            assert cm.shape == (6, 7) and list(cm.sum(axis=1)) == truth_counts
            assert rounded(segmentation_scores(cm)) == metrics["models"][network][mode]
        assert np.array(modes["without_threshold"])[:, 6].sum() == 0          # no threshold: no unlabelled


def test_roughness_metrics_file_against_the_known_constant_predictions(outputs, inputs):
    metrics = json.loads((outputs / "metrics/roughness.json").read_text())
    _scalars_only(metrics)
    patches = [np.load(inputs / "data/roughness/val" / f"p{i}.npz") for i in range(3)]
    truth, valid = np.stack([p["roughness"] for p in patches]), np.stack([p["valid"] for p in patches])
    train = [np.load(inputs / "data/roughness/train" / f"p{i}.npz") for i in range(2)]
    mean = float(np.concatenate([p["roughness"][p["valid"]] for p in train]).mean())
    values = truth[valid].astype(np.float64)
    assert metrics["val_patches"] == 3 and metrics["valid_pixels"] == int(valid.sum())
    assert metrics["ground_truth_range_cm"] == pytest.approx({"min": values.min(), "max": values.max()}, abs=1e-6)
    assert metrics["baseline"]["mean_cm"] == pytest.approx(mean, abs=1e-6)
    assert metrics["baseline"]["rmse"] == pytest.approx(math.sqrt(np.mean((mean - values) ** 2)), abs=1e-5)
    assert metrics["selected"] == "sgd-euclidean"
    assert list(metrics["models"]) == sorted(CONSTANTS)
    for name, result in metrics["models"].items():
        constant = CONSTANTS[name]
        assert (result["optimizer"], result["loss"]) == tuple(name.split("-"))
        assert result["rmse"] == pytest.approx(math.sqrt(np.mean((constant - values) ** 2)), abs=1e-5)
        assert result["rmsle"] == pytest.approx(
            math.sqrt(np.mean((np.log1p(constant) - np.log1p(values)) ** 2)), abs=1e-5)
        assert result["predicted_range_cm"] == pytest.approx({"min": constant, "max": constant}, abs=1e-6)


def test_sample_files(outputs, inputs):
    from src.data.images import read_color_image, read_label_png

    with np.load(outputs / "evaluation/segmentation_samples.npz", allow_pickle=False) as data:
        assert sorted(data.files) == ["images", "names", "predicted_enet", "predicted_segnet", "truth"]
        assert list(data["names"]) == ["a", "b"]                           # the first 2 in sorted order
        val = inputs / "data/terrain/val"
        for i, name in enumerate(("a", "b")):
            np.testing.assert_array_equal(data["images"][i], read_color_image(val / f"images/{name}.png"))
            np.testing.assert_array_equal(data["truth"][i], read_label_png(val / f"labels/{name}.png", 1))
        for key in ("truth", "predicted_segnet", "predicted_enet"):
            assert data[key].dtype == np.uint8 and data[key].shape == (2, 32, 64) and data[key].max() <= 6
        assert data["images"].dtype == np.uint8 and data["images"].shape == (2, 32, 64, 3)
    with np.load(outputs / "evaluation/roughness_samples.npz", allow_pickle=False) as data:
        assert list(data["names"]) == ["p0", "p1"]
        first = np.load(inputs / "data/roughness/val/p0.npz")
        np.testing.assert_array_equal(data["images"][0], first["image"])
        np.testing.assert_array_equal(data["truth"][0], first["roughness"])
        np.testing.assert_array_equal(data["valid"][0], first["valid"])
        assert data["valid"].dtype == np.bool_ and data["truth"].dtype == np.float32
        for name, constant in CONSTANTS.items():
            predicted = data[f"predicted_{name}"]
            assert predicted.dtype == np.float32 and predicted.shape == (2, 32, 32)
            np.testing.assert_allclose(predicted, constant, rtol=1e-6)


def test_two_runs_give_byte_identical_outputs(outputs, inputs, params, tmp_path):
    write_outputs(evaluate(as_params(params), _paths(inputs, tmp_path)), _paths(inputs, tmp_path))
    files = sorted(p.relative_to(outputs) for p in outputs.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file())
    assert len(files) == 5
    for name in files:
        assert (outputs / name).read_bytes() == (tmp_path / name).read_bytes(), name


def test_the_grid_is_dvc_yaml_s(tmp_path):
    stages = yaml.safe_load((REPOSITORY / "dvc.yaml").read_text())["stages"]
    matrix = stages["train_roughness"]["matrix"]
    assert ROUGHNESS_GRID == tuple((o, lo) for o in matrix["optimizer"] for lo in matrix["loss"])
    assert (tuple(matrix["optimizer"]), tuple(matrix["loss"])) == (OPTIMIZERS, LOSSES)
    assert tuple(stages["train_segmentation"]["foreach"]) == TRAINED_NETWORKS


# ---------------------------------------------------------------- bad input: one line naming the file

def _one_line_error(root: Path, params: dict, monkeypatch, capsys) -> str:
    (root / "params.yaml").write_text(yaml.safe_dump(params))
    monkeypatch.chdir(root)
    with pytest.raises(SystemExit) as exit_info:       # src.core.config.PARAMS_FILE is the repository's: name this one
        run_stage("evaluate", stage, root / "params.yaml")
    assert exit_info.value.code == 1
    error = capsys.readouterr().err
    assert error.count("\n") == 1, error
    assert not (root / "metrics").exists() and not (root / "evaluation").exists()      # nothing half-written
    return error


def _repository(inputs: Path, tmp_path: Path) -> Path:
    shutil.copytree(inputs / "data", tmp_path / "data")
    _models_copy(inputs, tmp_path)
    return tmp_path


def test_missing_weights_is_a_one_line_data_error(inputs, params, tmp_path, monkeypatch, capsys):
    root = _repository(inputs, tmp_path)
    (root / "models/rough/rmsprop-berhu/model.pt").unlink()
    error = _one_line_error(root, params, monkeypatch, capsys)
    assert error.startswith("error: evaluate: models/rough/rmsprop-berhu/model.pt: missing")


def test_weights_of_another_network_are_a_one_line_data_error(inputs, params, tmp_path, monkeypatch, capsys):
    root = _repository(inputs, tmp_path)
    shutil.copy(root / "models/seg/enet/model.pt", root / "models/seg/segnet/model.pt")
    error = _one_line_error(root, params, monkeypatch, capsys)
    assert error.startswith("error: evaluate: models/seg/segnet/model.pt: not weights of this segnet network")


def test_weights_of_another_grid_entry_are_a_data_error(inputs, params, tmp_path):
    models = _models_copy(inputs, tmp_path)
    shutil.copy(models / "rough/sgd-berhu/model.pt", models / "rough/adam-berhu/model.pt")
    with pytest.raises(DataError, match="adam-berhu/model.pt: holds weights with optimizer 'sgd', expected 'adam'"):
        evaluate(as_params(params), _paths(inputs, tmp_path, models))


def test_weights_of_another_width_are_a_data_error(inputs, params, tmp_path):
    wider = copy.deepcopy(params)
    wider["models"]["segnet"]["width"] = 0.25
    with pytest.raises(DataError, match="seg/segnet/model.pt: not weights of this segnet network: .* is "):
        evaluate(as_params(wider), _paths(inputs, tmp_path))


@pytest.mark.parametrize(("key", "value", "named"), [("samples", -1, "evaluate.samples"),
                                                     ("threshold", 1.5, "inference.confidence_threshold"),
                                                     ("optimizer", "adadelta", "optimizer")])
def test_bad_settings_are_config_errors(inputs, params, tmp_path, key, value, named):
    bad = copy.deepcopy(params)
    if key == "samples":
        bad["evaluate"]["samples"] = value
    elif key == "threshold":
        bad["inference"]["confidence_threshold"] = value
    else:
        bad["optimizer"] = value
    with pytest.raises(ConfigError, match=rf"^config key {re.escape(named)}: "):
        evaluate(as_params(bad), _paths(inputs, tmp_path))
    assert not (tmp_path / "metrics").exists()
