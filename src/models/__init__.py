"""The study's networks (App. B.1.2, Sec. III-B): build them by name."""

from __future__ import annotations

from torch import nn

from src.core.config.models import MODEL_NAMES, NAMED_BRANCHES, SEGMENTATION_NETWORKS, WITH_ROUGHNESS, base_network
from src.models.enet import ENet
from src.models.fcn8s import FCN8s
from src.models.fold import fold_batchnorm
from src.models.freeze import freeze_first_n_convs
from src.models.segnet import SegNet
from src.models.terrain_model import TerrainModel


def build_model(name: str, num_classes: int, **kw) -> nn.Module:
    """`segnet`, `enet`, `fcn8s`, or `segnet_roughness` / `enet_roughness` (the network with the
    roughness branch: a TerrainModel) / `enet_roughness_realtime` (ENet with the lighter branch,
    src.core.config.models.REALTIME_BRANCH). Keywords: `width` (segnet, fcn8s), `layout` (enet: whose
    published structure, src/models/enet.py), `preprocessing`, and the branch's `main_kernel`, `skip`,
    `block`, `resolution` and `tap` (its ablations, its up-projections' form, how far it upsamples,
    where it attaches)."""
    branch = {key: kw.pop(key) for key in ("main_kernel", "skip", "block", "resolution", "tap") if key in kw}
    if name not in MODEL_NAMES:
        raise ValueError(f"unknown model '{name}': choose one of {', '.join(MODEL_NAMES)}")
    if branch and name not in WITH_ROUGHNESS:
        raise ValueError(f"{', '.join(branch)} only apply to a model with the roughness branch")
    network = {"segnet": SegNet, "enet": ENet, "fcn8s": FCN8s}[base_network(name)](num_classes, **kw)
    if name not in WITH_ROUGHNESS:
        return network
    return TerrainModel(network, **{**NAMED_BRANCHES.get(name, {}), **branch})


__all__ = ["MODEL_NAMES", "SEGMENTATION_NETWORKS", "WITH_ROUGHNESS", "build_model", "fold_batchnorm",
           "freeze_first_n_convs"]
