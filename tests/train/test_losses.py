"""berHu and Euclidean losses on hand-made values."""

from __future__ import annotations

import pytest
import torch

from src.train.losses import berhu, euclidean


def test_berhu_equals_its_formula_by_hand():
    pred = torch.tensor([0.0, 1.0, 2.0, 10.0])
    target = torch.zeros(4)
    # |e| = 0, 1, 2, 10; c = 0.2 * 10 = 2 -> 0, 1, 2 (L1 part: |e| <= c), (100 + 4) / 4 = 26
    assert berhu(pred, target).item() == pytest.approx((0 + 1 + 2 + 26) / 4)


def test_berhu_fraction_sets_c_as_a_share_of_the_largest_error():
    pred = torch.tensor([0.0, 1.0, 2.0, 10.0])
    # c = 0.05 * 10 = 0.5: only the zero error is in the L1 part; (e^2 + 0.25) / 1 beyond
    expected = (0 + 1.25 + 4.25 + 100.25) / 4
    assert berhu(pred, torch.zeros(4), fraction=0.05).item() == pytest.approx(expected)


def test_berhu_is_l1_below_and_scaled_l2_above_the_threshold():
    target = torch.zeros(3)
    small = torch.tensor([0.1, -0.2, 1.0])        # c = 0.2: 0.1, 0.2 linear; 1.0 -> (1 + 0.04) / 0.4
    assert berhu(small, target).item() == pytest.approx((0.1 + 0.2 + 1.04 / 0.4) / 3)


def test_berhu_with_zero_error_is_zero_with_finite_gradient():
    pred = torch.ones(5, requires_grad=True)
    loss = berhu(pred, torch.ones(5))
    loss.backward()
    assert loss.item() == 0.0 and torch.isfinite(pred.grad).all()


def test_losses_only_count_valid_pixels():
    pred = torch.tensor([[1.0, 100.0], [3.0, 0.0]])
    target = torch.zeros(2, 2)
    mask = torch.tensor([[True, False], [True, False]])
    assert euclidean(pred, target, mask).item() == pytest.approx((1 + 9) / 2)
    # c = 0.2 * 3 = 0.6: both errors are above it
    assert berhu(pred, target, mask).item() == pytest.approx(((1 + 0.36) / 1.2 + (9 + 0.36) / 1.2) / 2)


def test_no_valid_pixel_gives_zero_and_keeps_the_graph():
    pred = torch.ones(2, 2, requires_grad=True)
    for loss in (berhu, euclidean):
        value = loss(pred, torch.zeros(2, 2), torch.zeros(2, 2, dtype=torch.bool))
        value.backward()
        assert value.item() == 0.0


def test_shape_mismatch_is_an_error():
    with pytest.raises(ValueError, match="differ in shape"):
        euclidean(torch.zeros(2, 3), torch.zeros(3, 2))
