"""Metrics against hand-computed confusion matrices and known arrays (App. D.3)."""

from __future__ import annotations

import numpy as np
import pytest

from src.evaluation.metrics import (
    class_accuracy,
    class_average_accuracy,
    confusion_matrix,
    iou_per_class,
    mean_iou,
    rmse,
    rmsle,
)


def test_src_metrics_still_names_the_same_functions():
    import src.evaluation.metrics
    import src.metrics

    for name in src.metrics.__all__:
        assert getattr(src.metrics, name) is getattr(src.evaluation.metrics, name)
    assert set(src.metrics.__all__) == {"class_accuracy", "class_average_accuracy", "confusion_matrix",
                                        "iou_per_class", "mean_iou", "rmse", "rmsle"}


def test_confusion_matrix_by_hand():
    target = np.array([0, 0, 1, 1, 2, 6])
    pred = np.array([0, 1, 1, 6, 0, 2])       # the 6 in pred: made unlabelled by the threshold
    cm = confusion_matrix(pred, target, num_classes=3, ignore_index=6)
    np.testing.assert_array_equal(cm, [[1, 1, 0, 0],
                                       [0, 1, 0, 1],
                                       [1, 0, 0, 0]])


def test_scores_by_hand():
    cm = np.array([[1, 1, 0, 0],
                   [0, 1, 0, 1],
                   [1, 0, 0, 0]])
    # class 0: TP 1, FN 1, FP 1 -> 1/3; class 1: TP 1, FN 1 (unlabelled), FP 1 -> 1/3; class 2: 0/(1+0) = 0
    np.testing.assert_allclose(iou_per_class(cm), [1 / 3, 1 / 3, 0.0])
    np.testing.assert_allclose(class_accuracy(cm), [0.5, 0.5, 0.0])
    assert mean_iou(cm) == pytest.approx(2 / 9)
    assert class_average_accuracy(cm) == pytest.approx(1 / 3)


def test_class_absent_from_ground_truth_is_undefined_and_left_out():
    target = np.array([0, 0, 1, 1])
    pred = np.array([0, 2, 1, 1])             # class 2 never in the ground truth, predicted once
    cm = confusion_matrix(pred, target, num_classes=3, ignore_index=6)
    iou = iou_per_class(cm)
    assert np.isnan(iou[2])                   # undefined, not 0
    assert mean_iou(cm) == pytest.approx((0.5 + 1.0) / 2)
    assert np.isnan(class_accuracy(cm)[2])


def test_perfect_prediction():
    labels = np.random.default_rng(0).integers(0, 6, size=(4, 8, 8))
    cm = confusion_matrix(labels, labels, 6, 6)
    assert mean_iou(cm) == 1.0 and class_average_accuracy(cm) == 1.0


def test_rmse_and_rmsle_on_known_arrays():
    gt = np.array([[0.0, 1.0], [3.0, 99.0]])
    pred = np.array([[1.0, 1.0], [1.0, -5.0]])
    mask = np.array([[True, True], [True, False]])
    assert rmse(pred, gt, mask) == pytest.approx(np.sqrt((1 + 0 + 4) / 3))
    expected = np.sqrt(((np.log(2) - 0) ** 2 + 0 + (np.log(2) - np.log(4)) ** 2) / 3)
    assert rmsle(pred, gt, mask) == pytest.approx(expected)


def test_rmse_without_valid_pixels_is_an_error():
    with pytest.raises(ValueError, match="no valid pixel"):
        rmse(np.zeros(3), np.zeros(3), np.zeros(3, dtype=bool))
