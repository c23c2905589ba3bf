"""The pipeline's trained networks on disk: built from the `models` settings and loaded with
one-line DataErrors naming the file. models/seg/<network>/model.pt holds a segmentation network
(Fig. 2, Table B.3); models/rough/<optimizer>-<loss>/model.pt the network with its roughness
branch (Table B.4). Training, evaluation and the benchmarks read them through here."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import torch
from torch import nn

from src.core.config.models import BranchSettings, ModelsSettings
from src.core.errors import ConfigError, DataError
from src.core.paths import roughness_model, segmentation_model
from src.core.terrain_classes import NUM_TERRAIN_CLASSES
from src.models import build_model
from src.models.enet import ENet
from src.models.enet_weights import load_enet_pretrained
from src.models.segnet import SegNet, load_pretrained
from src.models.terrain_model import TerrainModel
from src.models.weights import load_weights


def build_segmentation_network(network: str, models: ModelsSettings, pretrained: str | None = None) -> nn.Module:
    """The network of `models.<network>` for the six terrain classes, initialised from the weights
    file `pretrained` (segmentation_training.pretrained.<network>) if given: SegNet by
    segnet.load_pretrained, ENet by enet_weights.load_enet_pretrained (PyTorch-ENet's checkpoints,
    ours, and the Caffe import's); FCN-8s takes none. A file that does not fit the network (one made
    for the other network, another width or layout) is a DataError naming the file and the key."""
    model = build_model(network, NUM_TERRAIN_CLASSES, **models.of(network))
    if not pretrained:
        return model
    key = f"segmentation_training.pretrained.{network}"
    if not isinstance(model, ENet | SegNet):
        raise ConfigError(key, f"weights load into segnet and enet only, not {network}")
    try:
        if isinstance(model, ENet):
            load_enet_pretrained(model, pretrained)
        else:
            load_pretrained(model, pretrained)
    except DataError as error:
        raise DataError(pretrained, f"{key}: {error.problem}") from error
    except ValueError as error:     # segnet's messages start with the file
        raise DataError(pretrained, f"{key}: {str(error).removeprefix(f'{pretrained}: ')}") from error
    return model


def segmentation_weights(models_dir: Path, network: str) -> Path:
    """<models_dir>/seg/<network>/model.pt (models_dir: the repository's models/, or a copy of it)."""
    return segmentation_model(network, models_dir) / "model.pt"


def roughness_weights(models_dir: Path, optimizer: str, loss: str) -> Path:
    return roughness_model(optimizer, loss, models_dir) / "model.pt"


def require_file(path: Path, stage: str) -> None:
    """DataError naming `path` unless it is a file (the stage that writes it has not run)."""
    if not Path(path).is_file():
        raise DataError(path, f"missing (run the {stage} stage first: dvc repro {stage})")


def check_metadata(path: Path, metadata: dict, expected: dict) -> None:
    for key, value in expected.items():
        if key in metadata and metadata[key] != value:
            raise DataError(path, f"holds weights with {key} '{metadata[key]}', expected '{value}'")


def load_segmentation(network: str, models: ModelsSettings, path: Path, seed: int = 0) -> nn.Module:
    """The `network` of `models.<network>` with the weights at `path`, in eval mode."""
    torch.manual_seed(seed)                                   # any weight the file does not set is reproducible
    model = build_segmentation_network(network, models)
    check_metadata(path, load_weights(path, model, f"{network} network"), {"network": network})
    return model.eval()


def load_terrain_model(network: str, optimizer: str, loss: str, models: ModelsSettings, branch: BranchSettings,
                       path: Path, seed: int = 0) -> TerrainModel:
    """The combined model (`network` + the roughness branch of `branch`) at `path`, in eval mode."""
    torch.manual_seed(seed)
    model = TerrainModel(build_segmentation_network(network, models), **asdict(branch))
    metadata = load_weights(path, model, f"{network} + roughness branch model")
    check_metadata(path, metadata, {"network": network, "optimizer": optimizer, "loss": loss})
    return model.eval()
