"""The training losses. Roughness (Sec. III-B, App. B.2.3): berHu (reverse Huber, Laina et al. 2016)
and Euclidean, both averaged over the valid pixels (Caffe's EuclideanLoss divides by 2N instead: the
settings are converted for it, src/core/config/caffe_solver.py). Segmentation (Sec. III-A, App. C.3): the
class-weighted cross-entropy normalised as caffe-segnet's SoftmaxWithLoss."""

from __future__ import annotations

import torch
from torch.nn import functional

BERHU_FRACTION = 0.2   # the study's c = 0.2 * the largest absolute error of the step (Sec. III-B)


def _residuals(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    if pred.shape != target.shape:
        raise ValueError(f"prediction {tuple(pred.shape)} and target {tuple(target.shape)} differ in shape")
    error = (pred - target).abs()
    if mask is not None:
        if mask.shape != pred.shape:
            raise ValueError(f"mask {tuple(mask.shape)} must have the prediction's shape {tuple(pred.shape)}")
        error = error[mask.bool()]
    return error.flatten()


def berhu(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor | None = None,
          fraction: float = BERHU_FRACTION) -> torch.Tensor:
    """Mean berHu loss over the valid pixels: |e| where |e| <= c, (e^2 + c^2) / (2c) beyond, with
    c = `fraction` x max |e| of this step (a constant for the gradient). c = 0 means every error is 0,
    and the loss is 0 without a division by zero. No valid pixel gives 0."""
    error = _residuals(pred, target, mask)
    if error.numel() == 0:
        return pred.sum() * 0.0
    threshold = fraction * error.detach().max()
    safe = threshold.clamp_min(torch.finfo(error.dtype).tiny)
    quadratic = (error.square() + threshold.square()) / (2.0 * safe)
    return torch.where(error <= threshold, error, quadratic).mean()


def euclidean(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
    """Mean squared error over the valid pixels (the L2 / Euclidean loss). No valid pixel gives 0."""
    error = _residuals(pred, target, mask)
    if error.numel() == 0:
        return pred.sum() * 0.0
    return error.square().mean()


def weighted_cross_entropy(logits: torch.Tensor, labels: torch.Tensor, weights: torch.Tensor,
                           ignore_index: int) -> torch.Tensor:
    """caffe-segnet's SoftmaxWithLoss with class weighting: w[label] x -log softmax summed over the
    pixels whose label is not `ignore_index`, divided by their count (normalize: true), not by the sum
    of their weights as torch's weighted mean would. No valid pixel gives 0."""
    losses = functional.cross_entropy(logits, labels, weight=weights, ignore_index=ignore_index, reduction="sum")
    return losses / (labels != ignore_index).sum().clamp_min(1)


LOSS_FUNCTIONS = {"berhu": berhu, "euclidean": euclidean}      # by the names of the `loss` setting
