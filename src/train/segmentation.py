"""Fine-tuning a segmentation network on the terrain dataset (Sec. III-A, App. B.1.3, C): weighted
cross-entropy with the median-frequency weights, label 6 ignored, normalised as Caffe's; SGD at a
constant learning rate, the first convolutions frozen, on-the-fly augmentation, validation mIoU and
class-average accuracy after every epoch, and a checkpoint after every epoch from which a killed run resumes exactly."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

import torch
from torch import nn

from src.core.config import Params, as_params
from src.core.terrain_classes import UNLABELLED
from src.data.datasets import TerrainSegmentationDataset, load_class_weights
from src.evaluation.metrics import class_average_accuracy, mean_iou
from src.evaluation.predictions import segmentation_confusions
from src.models import freeze_first_n_convs
from src.models.pretrained import pretrained_source
from src.models.trained import build_segmentation_network
from src.train import distributed
from src.train.checkpoint import fingerprint
from src.train.checkpoint_rule import checkpoint_rule
from src.train.loop import Run, train_epochs
from src.train.losses import weighted_cross_entropy
from src.train.optimizers import build_optimizer


def segmentation_fingerprint(name: str, params: Params, terrain_dir: Path) -> str:
    """What decides the bytes of training `name` on terrain_dir: the settings, the initial weights
    (by sha256), the seed, the device, the data and the code."""
    settings = params.segmentation_training
    training = {key: value for key, value in asdict(settings).items() if key != "pretrained"}   # by sha256 below
    return fingerprint({"network": name, "model": params.models.of(name), "training": training,
                        "pretrained": pretrained_source(settings.pretrained_for(name)), "seed": params.seed,
                        "device": params.device, "data": (terrain_dir / "stats.json").read_text(encoding="utf-8")})


def segmentation_run(name: str, params: Params, terrain_dir: Path, checkpoint_path: Path
                     ) -> tuple[Run, Callable[[nn.Module, tuple], torch.Tensor], Callable[[], dict]]:
    """What training `name` (segnet, enet) on terrain_dir/{train,val} steps through: the run (network,
    optimizer, augmented train split, checkpoint), the batch loss and the validation pass."""
    settings, seed = params.segmentation_training, params.seed
    device = distributed.training_device(params.device)
    distributed.start(device)
    torch.manual_seed(seed)
    model = build_segmentation_network(name, params.models, settings.pretrained_for(name))
    freeze_first_n_convs(model, settings.freeze_first_convs)
    optimizer = build_optimizer("sgd", [p for p in model.parameters() if p.requires_grad], settings.optimizer)
    weights = load_class_weights(terrain_dir / "stats.json").to(device)
    train_set = TerrainSegmentationDataset(terrain_dir, "train", settings.augmentation, seed=seed)
    val_set = TerrainSegmentationDataset(terrain_dir, "val")
    run = segmentation_fingerprint(name, params, terrain_dir)
    threshold = params.inference.confidence_threshold

    def validate() -> dict:
        confusion, _ = segmentation_confusions(model, val_set, threshold)      # one pass, both matrices
        plain = confusion["without_threshold"]
        return {"val_mean_iou": mean_iou(plain), "val_class_average_accuracy": class_average_accuracy(plain),
                "val_mean_iou_thresholded": mean_iou(confusion["with_threshold"])}

    return (Run(name, model, model, optimizer, train_set, settings.epochs, settings.batch_size, seed,
                checkpoint_path, run, checkpoint_rule("segmentation", settings.checkpoint_rule), device=device,
                lr_schedule=settings.lr_schedule),
            lambda trained, batch: weighted_cross_entropy(trained(batch[0]), batch[1], weights, UNLABELLED), validate)


def train_segmentation(name: str, params: Params | dict, terrain_dir: Path, checkpoint_path: Path,
                       progress: bool = True) -> tuple[nn.Module, list[dict]]:
    """Train `name` (segnet, enet) on terrain_dir/{train,val}; returns the model and the per-epoch history."""
    run, batch_loss, validate = segmentation_run(name, as_params(params), terrain_dir, checkpoint_path)
    history = train_epochs(
        run, batch_loss=batch_loss, validate=validate,
        describe=lambda r: f"val mIoU {r['val_mean_iou']:.4f}, class accuracy {r['val_class_average_accuracy']:.4f}",
        progress=progress)
    return run.model, history
