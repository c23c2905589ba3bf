"""The learning-rate schedule and the checkpoint rule (src/train/schedule.py, src/train/checkpoint_rule.py):
known values, and a training that ends with the weights of the epoch the rule selects."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import torch

from src.data.datasets import RoughnessDataset
from src.evaluation.metrics import rmse
from src.evaluation.predictions import roughness_predictions
from src.models import build_model
from src.train.checkpoint import read_checkpoint, save_weights
from src.train.checkpoint_rule import CheckpointRule, checkpoint_rule
from src.train.schedule import learning_rate_factor, set_epoch_learning_rate
from tests.helpers import train_roughness


def test_the_cosine_schedule_falls_from_the_set_rate_along_half_a_cosine():
    assert [learning_rate_factor("constant", epoch, 4) for epoch in range(4)] == [1.0] * 4
    factors = [learning_rate_factor("cosine", epoch, 4) for epoch in range(4)]
    np.testing.assert_allclose(factors, [1.0, (1 + math.sqrt(0.5)) / 2, 0.5, (1 - math.sqrt(0.5)) / 2])
    with pytest.raises(ValueError, match="lr_schedule"):
        learning_rate_factor("step", 0, 4)


def test_the_epoch_rate_is_taken_from_the_rate_the_optimizer_was_built_with():
    optimizer = torch.optim.SGD([torch.nn.Parameter(torch.zeros(1))], lr=0.4)
    set_epoch_learning_rate(optimizer, "cosine", 2, 4)
    set_epoch_learning_rate(optimizer, "cosine", 2, 4)      # not compounded
    assert optimizer.param_groups[0]["lr"] == pytest.approx(0.2)
    resumed = torch.optim.SGD([torch.nn.Parameter(torch.zeros(1))], lr=0.4)
    resumed.load_state_dict(optimizer.state_dict())            # as a resume loads it: lr 0.2, initial_lr 0.4
    set_epoch_learning_rate(resumed, "cosine", 0, 4)
    assert resumed.param_groups[0]["lr"] == pytest.approx(0.4)


def test_best_val_picks_the_best_score_the_earliest_of_a_tie_and_never_nan():
    history = [{"val_rmse": 0.3}, {"val_rmse": 0.1}, {"val_rmse": float("nan")}, {"val_rmse": 0.1}, {"val_rmse": 0.2}]
    assert checkpoint_rule("roughness", "best_val").selected(history) == 1
    assert checkpoint_rule("roughness", "last").selected(history) == 4
    iou = [{"val_mean_iou": 0.2}, {"val_mean_iou": 0.5}, {"val_mean_iou": 0.4}]
    assert checkpoint_rule("segmentation", "best_val").selected(iou) == 1
    with pytest.raises(ValueError, match="checkpoint_rule"):
        CheckpointRule("mean", "val_rmse", False)
    with pytest.raises(ValueError, match="empty history"):
        checkpoint_rule("roughness", "last").selected([])


@pytest.mark.parametrize("rule", ["best_val", "last"])
def test_a_training_ends_with_the_weights_of_the_selected_epoch(smoke_data, smoke_params, tmp_path, rule):
    params = copy.deepcopy(smoke_params)
    params["roughness_training"].update(epochs=3, checkpoint_rule=rule)
    params["optimizers"]["sgd"]["learning_rate"] = 0.05          # big steps: the epochs differ
    weights = tmp_path / "segnet.pt"
    save_weights(weights, build_model("segnet", 6, **params["models"]["segnet"]))
    model, history, _ = train_roughness("sgd", "berhu", params, smoke_data / "roughness", weights,
                                        tmp_path / "last.pt")
    chosen = checkpoint_rule("roughness", rule).selected(history)
    predicted, truth, valid = roughness_predictions(model, RoughnessDataset(smoke_data / "roughness", "val"))
    assert rmse(predicted, truth, valid) == pytest.approx(history[chosen]["val_rmse"], rel=1e-6)
    checkpoint = read_checkpoint(tmp_path / "last.pt")
    assert all(torch.equal(checkpoint["selected"][name], value) for name, value in model.state_dict().items())
    if rule == "last":
        assert chosen == 2
