"""The values of our BatchNorm2d after a convolution, from the normalisation layers Caffe has there.

caffe-segnet's BN (INFERENCE): weight = scale', bias = shift', mean 0, var 1 - eps; BVLC BatchNorm + Scale:
mean, var + eps_caffe - eps_torch (clamped at 0, the weight absorbing the rest); VGG16: the identity.
docs/networks.md, "What the importer reads, and where each fact was checked", has the sources and formulas.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from src.caffe_import.caffemodel import CaffeModel, layer_blobs, shaped
from src.caffe_import.chain import ConvStep
from src.caffe_import.prototxt import as_bool
from src.core.errors import DataError


def batch_norm_values(conv: ConvStep, weights: CaffeModel, channels: int, torch_eps: float, learn_bn: bool,
                      prototxt: Path, caffemodel: Path, notes: list[str]) -> tuple[list[np.ndarray], str]:
    """(weight, bias, running_mean, running_var) in float64 for our BatchNorm2d after `conv`, and the
    name of the form read (see the module docstring for the formulas)."""
    types = [layer.type for layer in conv.norms]
    ones, zeros = np.ones(channels), np.zeros(channels)
    identity = [ones, zeros, zeros, np.full(channels, 1.0 - torch_eps)]
    if not types:
        return identity, "none (identity)"
    if types == ["BN"]:
        layer = conv.norms[0]
        mode = str(layer.params.message("bn_param").get("bn_mode", "LEARN"))
        scale, shift = (shaped(b, (channels,), f"layer {layer.name}: blob {i}", caffemodel)
                        for i, b in enumerate(layer_blobs(weights, layer, (2,), caffemodel)))
        if mode in ("INFERENCE", "1"):
            return [scale, shift, zeros, identity[3]], "BN (INFERENCE)"
        if mode not in ("LEARN", "0"):
            raise DataError(prototxt, f"layer {layer.name}: bn_mode {mode} (known: LEARN, INFERENCE)")
        if not learn_bn:
            raise DataError(prototxt, f"layer {layer.name}: bn_mode LEARN (a training prototxt): the batch statistics "
                                      "are not stored; use the inference prototxt (bn_mode: INFERENCE) of weights from "
                                      "compute_bn_statistics.py, or --learn-bn to import gamma/beta alone")
        if "BN LEARN: running statistics set to 0/1, re-estimate them before evaluating" not in notes:
            notes.append("BN LEARN: running statistics set to 0/1, re-estimate them before evaluating")
        return [scale, shift, zeros, identity[3]], "BN (LEARN, gamma/beta only)"
    gamma, beta, mean, variance, eps = ones, zeros, zeros, np.full(channels, 1.0 - torch_eps), torch_eps
    if types[0] == "BatchNorm":
        layer = conv.norms[0]
        params = layer.params.message("batch_norm_param")
        eps = params.get("eps", 1e-5)
        if not isinstance(eps, int | float) or not 0 <= eps <= 1:
            raise DataError(prototxt, f"layer {layer.name}: batch_norm_param eps {eps!r}, expected a number in [0, 1]")
        if params.has("use_global_stats") and not as_bool(params.get("use_global_stats")):
            notes.append(f"{layer.name}: use_global_stats false (Caffe normalises by the batch there): imported with "
                         "the stored moving averages")
        sums = layer_blobs(weights, layer, (3,), caffemodel)
        mean_sum, variance_sum = (shaped(b, (channels,), f"layer {layer.name}: blob {i}", caffemodel)
                                  for i, b in enumerate(sums[:2]))
        factor = float(shaped(sums[2], (1,), f"layer {layer.name}: blob 2", caffemodel)[0])
        scale_factor = 0.0 if factor == 0 else 1.0 / factor               # batch_norm_layer.cpp: 0 -> 0
        mean, variance = mean_sum.astype(np.float64) * scale_factor, variance_sum.astype(np.float64) * scale_factor
    if types[-1] == "Scale":
        layer = conv.norms[-1]
        params = layer.params.message("scale_param")
        if len(layer.bottom) != 1 or params.get("axis", 1) != 1 or params.get("num_axes", 1) != 1:
            raise DataError(prototxt, f"layer {layer.name}: only a per-channel Scale (one bottom, axis 1, num_axes 1) "
                                      "maps onto BatchNorm2d")
        bias_term = as_bool(params.get("bias_term"), default=False)
        blobs = layer_blobs(weights, layer, (2,) if bias_term else (1,), caffemodel)
        gamma = shaped(blobs[0], (channels,), f"layer {layer.name}: blob 0", caffemodel)
        beta = shaped(blobs[1], (channels,), f"layer {layer.name}: blob 1", caffemodel) if bias_term else zeros
    if types[0] != "BatchNorm":                                            # a Scale alone: affine only
        return [gamma, beta, zeros, identity[3]], "Scale"
    # eval: (x - mean) / sqrt(var + eps) * gamma + beta, with our eps: running_var = var + eps - torch_eps
    gamma = gamma.astype(np.float64)
    running = variance + eps - torch_eps
    low = running < 0
    if low.any():
        gamma = np.where(low, gamma * np.sqrt(torch_eps / np.maximum(variance + eps, 1e-300)), gamma)
        running = np.where(low, 0.0, running)
    return [gamma, beta, mean, running], "BatchNorm+Scale" if types[-1] == "Scale" else "BatchNorm"
