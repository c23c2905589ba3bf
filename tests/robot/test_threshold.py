"""The roughness threshold's calibration (src/robot/threshold.py): Youden's J on the val pixels,
against separable cases worked out by hand and a brute-force search over every threshold."""

from __future__ import annotations

import numpy as np
import pytest

from src.core.errors import DataError
from src.robot.threshold import calibrate


def brute_force(predicted, truth, cut):
    """The best J and the largest threshold reaching it, trying every value between two predictions."""
    above = truth > cut
    values = np.unique(predicted)
    candidates = np.concatenate([[values[0] - 1.0], (values[1:] + values[:-1]) / 2])
    scores = [(np.mean(predicted[above] > t) - np.mean(predicted[~above] > t), t) for t in candidates]
    best = max(score for score, _ in scores)
    return best, max(t for score, t in scores if score == best)


def test_a_model_that_orders_the_pixels_right_is_cut_between_the_two_sides():
    truth = np.array([0.05, 0.1, 0.2, 0.29, 0.31, 0.5, 1.0, 3.0])
    predicted = truth / 4                                    # a shrunken but faithful range
    found = calibrate(predicted, truth, np.ones_like(truth, bool), 0.3)
    assert found["threshold_cm"] == pytest.approx((0.29 + 0.31) / 8, rel=1e-3)
    assert found["true_positive_rate"] == 1.0 and found["false_positive_rate"] == 0.0
    assert found["pixels"] == 8 and found["pixels_above_cut"] == 4 and found["cut_cm"] == 0.3
    assert found["predicted_median_cm"] == {"above_cut": pytest.approx(0.75 / 4), "below_cut": pytest.approx(0.15 / 4)}


@pytest.mark.parametrize("seed", range(5))
def test_the_threshold_is_the_brute_force_best(seed):
    rng = np.random.default_rng(seed)
    truth = rng.gamma(0.8, 0.15, 400)
    predicted = np.round(0.3 * truth + rng.normal(0, 0.03, 400), 3)   # rounded: ties between pixels
    found = calibrate(predicted, truth, np.ones(400, bool), 0.3)
    best, threshold = brute_force(predicted, truth, 0.3)
    assert found["true_positive_rate"] - found["false_positive_rate"] == pytest.approx(best, abs=1e-5)
    assert found["threshold_cm"] == pytest.approx(threshold, rel=1e-3)
    above = truth > 0.3
    assert np.mean(predicted[above] > found["threshold_cm"]) == pytest.approx(found["true_positive_rate"], abs=1e-5)


def test_invalid_pixels_do_not_count():
    truth = np.array([0.1, 0.2, 0.5, 0.6, 9.0])
    predicted = np.array([0.01, 0.02, 0.05, 0.06, 0.0])      # the last would spoil the cut, but is invalid
    found = calibrate(predicted, truth, np.array([True, True, True, True, False]), 0.3)
    assert found["pixels"] == 4 and found["false_positive_rate"] == 0.0 and found["true_positive_rate"] == 1.0


@pytest.mark.parametrize(("truth", "side"), [([0.1, 0.2], "above"), ([0.4, 0.5], "at or below")])
def test_a_cut_with_one_side_empty_is_one_line_naming_the_split(truth, side):
    with pytest.raises(DataError, match=rf"^data/roughness/val: no valid pixel has ground-truth roughness {side} "
                                        r"0.3 cm: .* \(set robot.roughness_threshold_cm\)$"):
        calibrate(np.array([0.1, 0.2]), np.array(truth), np.ones(2, bool), 0.3, "data/roughness/val")


def test_of_equal_j_the_highest_threshold_wins_though_the_float_rates_differ_in_the_last_bit():
    """J = 1/3 after the 4 (1 of 3 negatives above) and after the 2 (2 of 3): 2/3 - 1/3 and 1 - 2/3
    differ in floating point; the rule picks the higher cut, 3.5."""
    predicted, truth = np.array([4.0, 3, 2, 1, 5, 5]), np.array([1.0, 0, 1, 0, 0, 1])
    found = calibrate(predicted, truth, np.ones(6, bool), 0.5)
    assert found["threshold_cm"] == 3.5
    assert (found["true_positive_rate"], found["false_positive_rate"]) == (pytest.approx(2 / 3), pytest.approx(1 / 3))


def test_the_rates_are_those_of_the_rounded_threshold():
    predicted = np.array([0.100004, 0.100006, 0.3, 0.4])
    truth = np.array([0.0, 1.0, 1.0, 1.0])
    found = calibrate(predicted, truth, np.ones(4, bool), 0.5)   # the exact cut 0.100005 rounds to 0.1
    assert found["threshold_cm"] == 0.1
    assert found["false_positive_rate"] == 1.0 and found["true_positive_rate"] == 1.0
