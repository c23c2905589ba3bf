"""The study's solver settings as Caffe ran them, and the settings that make the same steps here
(Sec. III-A, Sec. III-B, App. B.1.3, App. B.2.3, Table B.4). Derived once, here; conf/config.yaml
holds the results and a test checks them against this module.

Caffe's update (BVLC caffe, src/caffe/solvers/): the weight decay joins the gradient first,
g <- g + lambda w (sgd_solver.cpp, Regularize), then
- SGD: v <- mu v + lr g, w <- w - v (sgd_solver.cpp), which is torch's SGD at a constant lr;
- Adam: m <- b1 m + (1 - b1) g, v <- b2 v + (1 - b2) g^2, w <- w - lr sqrt(1 - b2^t) / (1 - b1^t)
  m / (sqrt(v) + delta), with b1 = `momentum`, b2 = `momentum2` (adam_solver.cpp);
- RMSProp: h <- rho h + (1 - rho) g^2, w <- w - lr g / (sqrt(h) + delta), rho = `rms_decay`;
  Caffe refuses momentum with it (sgd_solvers.hpp), so "the same setting" has none.

Where our loss is `scale` times Caffe's (the same minimum, every gradient `scale` times Caffe's),
the same weights follow from: SGD at lr / scale with lambda x scale (lr x lambda unchanged); Adam and
RMSProp, whose step does not depend on the gradient's size, at the same lr with lambda x scale and
delta x scale. The scales:
- roughness: Caffe's EuclideanLoss is sum(e^2) / 2N over a batch of N (euclidean_loss_layer.cpp);
  ours is the mean over the P valid pixels, so scale = 2N / P = 2 / (H W) for fully valid patches
  (the study's berHu layer is not published: we take its normalisation as EuclideanLoss's);
- segmentation: caffe-segnet's SoftmaxWithLoss with class weighting sums w_y (-log p_y) over the
  pixels not ignored and divides by their count (normalize: true, its default); so does ours
  (src/train/losses.py, weighted_cross_entropy), so scale = 1."""

from __future__ import annotations

from dataclasses import dataclass, replace

from src.core.config.training import AdamSettings, RMSpropSettings, SGDSettings


@dataclass(frozen=True)
class CaffeSolver:
    """A Caffe solver.prototxt's settings, under Caffe's names and defaults (caffe.proto)."""

    base_lr: float
    momentum: float = 0.0            # SGD's momentum; Adam's beta1
    weight_decay: float = 0.0
    momentum2: float = 0.999         # Adam's beta2
    rms_decay: float = 0.99          # RMSProp's rho
    delta: float = 1.0e-8            # Adam's and RMSProp's epsilon


# Sec. III-A: "a constant learning rate of 1e-3, momentum of 0.9, and a weight decay of 0.0005".
STUDY_SEGMENTATION = CaffeSolver(base_lr=1.0e-3, momentum=0.9, weight_decay=5.0e-4)
# Sec. III-B: the branch "is trained with the same setting as before, but at a lower learning rate
# of 1e-7"; App. B.2.3 trains Adam and RMSProp with that setting too (Table B.4), RMSProp without the
# momentum Caffe refuses it.
STUDY_ROUGHNESS = CaffeSolver(base_lr=1.0e-7, momentum=0.9, weight_decay=5.0e-4)
STUDY_ROUGHNESS_SOLVERS = {"sgd": STUDY_ROUGHNESS, "adam": STUDY_ROUGHNESS,
                           "rmsprop": replace(STUDY_ROUGHNESS, momentum=0.0)}
SEGMENTATION_LOSS_SCALE = 1.0


def roughness_loss_scale(patch_size: int) -> float:
    """Our roughness loss over Caffe's EuclideanLoss for fully valid patch_size^2 patches: 2 / (H W)."""
    return 2.0 / (patch_size * patch_size)


def converted(optimizer: str, solver: CaffeSolver, loss_scale: float) -> SGDSettings | AdamSettings | RMSpropSettings:
    """The settings of `optimizer` (sgd, adam, rmsprop) that take Caffe's steps of `solver` on a loss
    `loss_scale` times Caffe's."""
    decay = solver.weight_decay * loss_scale
    if optimizer == "sgd":
        return SGDSettings(solver.base_lr / loss_scale, solver.momentum, decay)
    if optimizer == "adam":
        return AdamSettings(solver.base_lr, [solver.momentum, solver.momentum2], solver.delta * loss_scale, decay)
    if optimizer == "rmsprop":
        return RMSpropSettings(solver.base_lr, solver.rms_decay, solver.delta * loss_scale, solver.momentum, decay)
    raise ValueError(f"unknown optimizer {optimizer!r}: sgd, adam or rmsprop")


# our keyword -> the Caffe solver field(s) it comes from
CAFFE_FIELDS = {"learning_rate": ("base_lr",), "momentum": ("momentum",), "weight_decay": ("weight_decay",),
                "betas": ("momentum", "momentum2"), "eps": ("delta",), "alpha": ("rms_decay",)}


def study_settings(patch_size: int) -> dict[str, tuple[object, object]]:
    """params.yaml key -> (the study's Caffe value, converted): the converted values are what the thesis
    profile holds."""
    found: dict[str, tuple[object, object]] = {}
    solvers = [("segmentation_training", "sgd", STUDY_SEGMENTATION, SEGMENTATION_LOSS_SCALE)]
    solvers += [(f"optimizers.{name}", name, solver, roughness_loss_scale(patch_size))
                for name, solver in STUDY_ROUGHNESS_SOLVERS.items()]
    for prefix, optimizer, solver, scale in solvers:
        for name, value in vars(converted(optimizer, solver, scale)).items():
            caffe = [getattr(solver, field) for field in CAFFE_FIELDS[name]]
            found[f"{prefix}.{name}"] = (caffe if len(caffe) > 1 else caffe[0], value)
    return found
