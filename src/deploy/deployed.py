"""The model the robot runs (Fig. 1, Sec. V-B): the segmentation network chosen by `model` with the
roughness branch trained with `optimizer` x `loss`, in one weights file that says how to rebuild it.

The branch's training output (models/rough/<optimizer>-<loss>/model.pt) already holds the whole
combined network, the frozen segmentation weights included; this module checks it is the network
`model` names, adds what inference needs (class count, confidence threshold) and rebuilds it."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import torch

from src.core.config import Params
from src.core.errors import ConfigError, DataError
from src.core.terrain_classes import NUM_TERRAIN_CLASSES
from src.models import build_model
from src.models.terrain_model import TerrainModel
from src.models.weights import load_weights, read_checkpoint, save_weights

REBUILD_KEYS = ("network", "model_settings", "branch", "num_classes")


def deployed_metadata(params: Params) -> dict:
    """What rebuilds the selected model and how it is used (all plain values)."""
    network = params.roughness_training.network
    if network != params.model:
        raise ConfigError("roughness_training.network", f"is '{network}' but model is "
                                                        f"'{params.model}': the branch must sit on that network")
    return {"network": params.model, "model_settings": params.models.of(params.model),
            "branch": asdict(params.roughness_branch), "num_classes": NUM_TERRAIN_CLASSES,
            "optimizer": params.optimizer, "loss": params.loss,
            "confidence_threshold": params.inference.confidence_threshold}


def build_deployed(metadata: dict) -> TerrainModel:
    return build_model(f"{metadata['network']}_roughness", int(metadata["num_classes"]),
                       **metadata["model_settings"], **metadata["branch"])


def assemble(params: Params, roughness_weights: Path) -> tuple[TerrainModel, dict]:
    """The combined network of `model` + the `optimizer`-`loss` branch, with its metadata."""
    metadata = deployed_metadata(params)
    if not roughness_weights.is_file():
        raise DataError(roughness_weights, f"missing: train the {params.optimizer}-{params.loss} branch first "
                                           "(stage train_roughness)")
    torch.manual_seed(params.seed)
    model = build_deployed(metadata)
    load_weights(roughness_weights, model, f"{metadata['network']} network with the roughness branch")
    return model.eval(), metadata


def save_deployed(path: Path, model: TerrainModel, metadata: dict) -> None:
    save_weights(path, model, **metadata)


def load_deployed(path: str | Path) -> tuple[TerrainModel, dict]:
    """Rebuild a model written by `save_deployed` from its own metadata; one-line DataError if the
    file is not one (another network, missing metadata, not a checkpoint)."""
    metadata = {k: v for k, v in read_checkpoint(path).items() if k != "model"}
    missing = [key for key in REBUILD_KEYS if key not in metadata]
    if missing:
        raise DataError(path, f"not a deployed terrain model (no {', '.join(missing)}; "
                              "stage export_model writes one: models/deployed/model.pt)")
    try:
        model = build_deployed(metadata)
    except (TypeError, ValueError) as error:
        raise DataError(path, f"cannot rebuild the model it describes ({error})") from error
    load_weights(path, model, f"{metadata['network']} network with the roughness branch")
    return model.eval(), metadata
