"""The trained models the evaluate stage reads: models/seg/<network>/model.pt for SegNet and ENet
(Fig. 2, Table B.3) and models/rough/<optimizer>-<loss>/model.pt for the roughness ablation grid
(Table B.4), each rebuilt from params and loaded with one-line DataErrors naming the file."""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from src.errors import DataError
from src.models.terrain_model import TerrainModel
from src.models.weights import load_weights
from src.params import require
from src.train.losses import LOSSES
from src.train.optimizers import OPTIMIZERS
from src.train.segmentation import build_segmentation_network

SEGMENTATION_NETWORKS = ("segnet", "enet")                              # dvc.yaml train_segmentation foreach
ROUGHNESS_GRID = tuple((optimizer, loss) for optimizer in OPTIMIZERS for loss in LOSSES)   # its matrix


def segmentation_weights(models_dir: Path, network: str) -> Path:
    return Path(models_dir) / "seg" / network / "model.pt"


def roughness_weights(models_dir: Path, optimizer: str, loss: str) -> Path:
    return Path(models_dir) / "rough" / f"{optimizer}-{loss}" / "model.pt"


def require_file(path: Path, stage: str) -> None:
    """DataError naming `path` unless it is a file (the stage that writes it has not run)."""
    if not Path(path).is_file():
        raise DataError(path, f"missing (run the {stage} stage first: dvc repro {stage})")


def _check_metadata(path: Path, metadata: dict, expected: dict) -> None:
    for key, value in expected.items():
        if key in metadata and metadata[key] != value:
            raise DataError(path, f"holds weights with {key} '{metadata[key]}', expected '{value}'")


def _network(name: str, params: dict) -> nn.Module:
    require(params, f"models.{name}")
    torch.manual_seed(int(require(params, "seed")))          # any weight the file does not set is reproducible
    return build_segmentation_network(name, {**params, "segmentation_training": {}})


def load_segmentation(network: str, params: dict, path: Path) -> nn.Module:
    """The `network` of `models.<network>` with the weights at `path`, in eval mode."""
    model = _network(network, params)
    _check_metadata(path, load_weights(path, model, f"{network} network"), {"network": network})
    return model.eval()


def load_terrain_model(optimizer: str, loss: str, params: dict, path: Path) -> TerrainModel:
    """The combined model (roughness_training.network + the branch of `roughness_branch`) at `path`."""
    network = require(params, "roughness_training.network")
    model = TerrainModel(_network(network, params), **require(params, "roughness_branch"))
    metadata = load_weights(path, model, f"{network} + roughness branch model")
    _check_metadata(path, metadata, {"network": network, "optimizer": optimizer, "loss": loss})
    return model.eval()


def load_models(params: dict, models_dir: Path) -> tuple[dict[str, nn.Module], dict[tuple[str, str], TerrainModel]]:
    """Every trained model the stage scores, all checked (present, of the right network) before any work."""
    seg = [(network, segmentation_weights(models_dir, network)) for network in SEGMENTATION_NETWORKS]
    rough = [((optimizer, loss), roughness_weights(models_dir, optimizer, loss)) for optimizer, loss in ROUGHNESS_GRID]
    for _, path in seg:
        require_file(path, "train_segmentation")
    for _, path in rough:
        require_file(path, "train_roughness")
    return ({network: load_segmentation(network, params, path) for network, path in seg},
            {key: load_terrain_model(*key, params, path) for key, path in rough})
