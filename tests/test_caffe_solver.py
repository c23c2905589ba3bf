"""The study's Caffe settings, converted (src/core/config/caffe_solver.py), take Caffe's own steps: each test
runs Caffe's loss normalisation and Caffe's update written out by hand (BVLC caffe's sgd, adam and
rmsprop solvers; caffe-segnet's SoftmaxWithLoss) beside our loss and torch optimizer built from the
converted settings, on the same batch, and compares the weights after three steps. The thesis
profile holds exactly the converted values."""

from __future__ import annotations

import copy
import math

import pytest
import torch
import yaml
from torch import nn
from torch.nn import functional

from src.core.config.caffe_solver import (
    SEGMENTATION_LOSS_SCALE,
    STUDY_ROUGHNESS,
    STUDY_SEGMENTATION,
    CaffeSolver,
    converted,
    roughness_loss_scale,
    study_settings,
)
from src.params import compose_params
from src.train.losses import LOSS_FUNCTIONS, weighted_cross_entropy
from src.train.optimizers import build_optimizer

PATCH = 12          # small fully valid patches: the roughness scale is 2 / (12 x 12)
STEPS = 3           # momentum and the moments carry over between steps


def regressor() -> nn.Module:
    torch.manual_seed(0)
    return nn.Sequential(nn.Conv2d(3, 4, 3, padding=1), nn.ReLU(), nn.Conv2d(4, 1, 3, padding=1)).double()


def roughness_batch() -> tuple[torch.Tensor, torch.Tensor]:
    generator = torch.Generator().manual_seed(1)
    images = torch.rand(2, 3, PATCH, PATCH, generator=generator, dtype=torch.float64)
    return images, torch.rand(2, 1, PATCH, PATCH, generator=generator, dtype=torch.float64)


def caffe_euclidean(prediction: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Caffe's EuclideanLoss: the squared errors summed, over 2N (euclidean_loss_layer.cpp)."""
    return (prediction - target).square().sum() / (2 * prediction.shape[0])


def caffe_steps(model: nn.Module, loss_of, optimizer: str, solver: CaffeSolver, steps: int = STEPS) -> None:
    """Caffe's update by hand: g += lambda w (Regularize), then the solver's ComputeUpdateValue."""
    history = {name: [torch.zeros_like(p), torch.zeros_like(p)] for name, p in model.named_parameters()}
    for step in range(1, steps + 1):
        model.zero_grad()
        loss_of(model).backward()
        with torch.no_grad():
            for name, weight in model.named_parameters():
                gradient = weight.grad + solver.weight_decay * weight
                first, second = history[name]
                if optimizer == "sgd":
                    first.mul_(solver.momentum).add_(solver.base_lr * gradient)
                    weight.sub_(first)
                elif optimizer == "adam":
                    first.mul_(solver.momentum).add_((1 - solver.momentum) * gradient)
                    second.mul_(solver.momentum2).add_((1 - solver.momentum2) * gradient.square())
                    correction = math.sqrt(1 - solver.momentum2 ** step) / (1 - solver.momentum ** step)
                    weight.sub_(solver.base_lr * correction * first / (second.sqrt() + solver.delta))
                else:
                    first.mul_(solver.rms_decay).add_((1 - solver.rms_decay) * gradient.square())
                    weight.sub_(solver.base_lr * gradient / (first.sqrt() + solver.delta))


def our_steps(model: nn.Module, loss_of, settings, steps: int = STEPS) -> None:
    step = build_optimizer(model.parameters(), settings)
    for _ in range(steps):
        step.zero_grad()
        loss_of(model).backward()
        step.step()


def moved(before: nn.Module, after: nn.Module) -> torch.Tensor:
    return torch.cat([(a - b).flatten() for a, b in zip(after.parameters(), before.parameters(), strict=True)])


def assert_same_steps(start: nn.Module, caffe: nn.Module, ours: nn.Module, rtol: float) -> None:
    expected, got = moved(start, caffe), moved(start, ours)
    assert expected.abs().max() > 0
    torch.testing.assert_close(got, expected, rtol=rtol, atol=rtol * expected.abs().max().item())


# a solver with steps large enough to move the weights visibly, and the study's own
SOLVERS = {"visible": CaffeSolver(base_lr=1e-2, momentum=0.9, weight_decay=5e-2),
           "study": STUDY_ROUGHNESS}


@pytest.mark.parametrize("solver", SOLVERS.values(), ids=SOLVERS)
@pytest.mark.parametrize("optimizer", ["sgd", "adam", "rmsprop"])
def test_the_converted_roughness_settings_take_caffes_steps(optimizer, solver):
    images, target = roughness_batch()
    valid = torch.ones_like(target, dtype=torch.bool)
    if optimizer == "rmsprop":                        # Caffe refuses momentum with RMSProp
        solver = CaffeSolver(solver.base_lr, 0.0, solver.weight_decay)
    start = regressor()
    caffe, ours = copy.deepcopy(start), copy.deepcopy(start)
    caffe_steps(caffe, lambda model: caffe_euclidean(model(images), target), optimizer, solver)
    settings = converted(optimizer, solver, roughness_loss_scale(PATCH))
    our_steps(ours, lambda model: LOSS_FUNCTIONS["euclidean"](model(images), target, valid), settings)
    # torch's Adam adds eps after its bias correction, Caffe's before: a difference of delta / sqrt(v)
    assert_same_steps(start, caffe, ours, rtol=1e-5 if optimizer == "adam" else 1e-9)


def test_the_unconverted_settings_do_not_take_caffes_steps():
    """The check can fail: the study's numbers used as they are move the weights differently."""
    images, target = roughness_batch()
    valid = torch.ones_like(target, dtype=torch.bool)
    start = regressor()
    caffe, ours = copy.deepcopy(start), copy.deepcopy(start)
    solver = SOLVERS["visible"]
    caffe_steps(caffe, lambda model: caffe_euclidean(model(images), target), "sgd", solver)
    unconverted = converted("sgd", solver, 1.0)
    our_steps(ours, lambda model: LOSS_FUNCTIONS["euclidean"](model(images), target, valid), unconverted)
    with pytest.raises(AssertionError):
        assert_same_steps(start, caffe, ours, rtol=1e-3)


CLASSES, IGNORED = 4, 3


def segmentation_batch() -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    generator = torch.Generator().manual_seed(2)
    images = torch.rand(2, 3, 8, 10, generator=generator, dtype=torch.float64)
    labels = torch.randint(0, CLASSES, (2, 8, 10), generator=generator)     # label 3 is ignored
    return images, labels, torch.tensor([0.5, 2.0, 1.25, 1.0], dtype=torch.float64)


def caffe_segnet_softmax_loss(logits: torch.Tensor, labels: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """caffe-segnet's SoftmaxWithLoss with weight_by_label_freqs and normalize: true, pixel by pixel:
    loss -= log(prob[label]) x class_weighting[label] for each pixel not ignored, then / their count."""
    probabilities = torch.softmax(logits, dim=1)
    loss, count = logits.new_zeros(()), 0
    for n in range(labels.shape[0]):
        for y in range(labels.shape[1]):
            for x in range(labels.shape[2]):
                label = int(labels[n, y, x])
                if label == IGNORED:
                    continue
                loss = loss - torch.log(probabilities[n, label, y, x]) * weights[label]
                count += 1
    return loss / count


def segmenter() -> nn.Module:
    torch.manual_seed(3)
    return nn.Conv2d(3, CLASSES, 3, padding=1).double()


def test_the_segmentation_loss_is_normalised_as_caffe_segnets():
    images, labels, weights = segmentation_batch()
    logits = segmenter()(images)
    torch.testing.assert_close(weighted_cross_entropy(logits, labels, weights, IGNORED),
                               caffe_segnet_softmax_loss(logits, labels, weights), rtol=1e-12, atol=0)


def test_the_study_segmentation_settings_take_caffe_segnets_steps():
    images, labels, weights = segmentation_batch()
    start = segmenter()
    caffe, ours, torch_mean = copy.deepcopy(start), copy.deepcopy(start), copy.deepcopy(start)
    caffe_steps(caffe, lambda model: caffe_segnet_softmax_loss(model(images), labels, weights), "sgd",
                STUDY_SEGMENTATION, steps=2)
    settings = converted("sgd", STUDY_SEGMENTATION, SEGMENTATION_LOSS_SCALE)
    our_steps(ours, lambda model: weighted_cross_entropy(model(images), labels, weights, IGNORED), settings,
              steps=2)
    assert_same_steps(start, caffe, ours, rtol=1e-9)
    # torch's own weighted mean divides by the weights' sum: not Caffe's step
    our_steps(torch_mean, lambda model: functional.cross_entropy(model(images), labels, weight=weights,
                                                                 ignore_index=IGNORED), settings, steps=2)
    with pytest.raises(AssertionError):
        assert_same_steps(start, caffe, torch_mean, rtol=1e-3)


def test_the_thesis_profile_holds_the_converted_study_settings():
    params = yaml.safe_load(compose_params(["profile=thesis"]))
    expected = study_settings(params["roughness"]["patch_size"])
    for key, (_, value) in expected.items():
        section = params
        for part in key.split("."):
            section = section[part]
        assert section == pytest.approx(value, rel=1e-12), key
    sgd = params["optimizers"]["sgd"]
    assert sgd["learning_rate"] * sgd["weight_decay"] == pytest.approx(1e-7 * 5e-4, rel=1e-12)
    assert sgd["learning_rate"] == pytest.approx(5e-4)             # the study's 1e-7 for 100 x 100 patches
