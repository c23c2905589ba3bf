"""The values of our BatchNorm2d after a convolution, from the normalisation layers Caffe has there.

Facts verified in the sources, and the mapping chosen:
- caffe-segnet's `BN` layer (alexgkendall/caffe-segnet `src/caffe/layers/bn_layer.cpp`, the same in
  TimoSaemann/caffe-segnet-cudnn5): 2 blobs, scale and shift, each 1xCx1x1; `bn_param { bn_mode }`
  (caffe.proto: LEARN = 0, the default, INFERENCE = 1). INFERENCE computes y = scale * x + shift;
  LEARN normalises by the statistics of the current batch (var_eps 1e-9) and then applies
  scale/shift. SegNet-Tutorial's `Scripts/compute_bn_statistics.py` averages the batch statistics
  over the training set and folds them in: scale' = scale / sqrt(var + 1e-9),
  shift' = shift - scale * mean / sqrt(var + 1e-9), and switches bn_mode to INFERENCE. So an
  INFERENCE file holds only scale' and shift', and a LEARN snapshot only gamma and beta: its
  statistics are stored nowhere.
  INFERENCE -> BatchNorm2d weight = scale', bias = shift', running_mean = 0, running_var = 1 - eps:
  in eval, (x - 0) / sqrt(1 - eps + eps) * scale' + shift' = scale' * x + shift' (exact up to float32
  rounding of 1 - eps + eps, ~6e-8). In train mode PyTorch renormalises by batch statistics and
  applies scale'/shift' as gamma/beta, as caffe-segnet does when such weights are fine-tuned with a
  training prototxt (bn_mode LEARN, the default, as in SegNet-Tutorial's `Models/segnet_train.prototxt`).
  LEARN (a training prototxt) is refused, there being no statistics to take, unless `learn_bn`: then
  gamma/beta with running statistics 0/1, to be re-estimated before evaluating (the report says so).
- BVLC `BatchNorm` (BVLC caffe `src/caffe/layers/batch_norm_layer.cpp`): 3 blobs, mean and variance
  sums (C) and the moving-average factor (1); with global statistics (the TEST-phase default, or
  `use_global_stats: true`) it uses mean = blob0 / f, var = blob1 / f with f = blob2[0], f == 0
  giving 0, then y = (x - mean) / sqrt(var + eps), eps = batch_norm_param.eps (default 1e-5). A
  following `Scale` applies gamma (blob 0) and, with `bias_term` (default false), beta (blob 1).
  -> weight = gamma, bias = beta, running_mean = mean, running_var = var + eps_caffe - eps_torch; where
  that would be negative (a channel with var < 1e-5 - eps_caffe) running_var = 0 and the weight
  absorbs the difference, weight = gamma * sqrt(eps_torch / (var + eps_caffe)): eval-exact either way.
- VGG16 has no BN: the encoder's BatchNorm2d are set to the identity (weight 1, bias 0, mean 0,
  var 1 - eps) and only the encoder is written (the decoder keeps its own initialisation)."""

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
