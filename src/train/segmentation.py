"""Fine-tuning a segmentation network on the terrain dataset (Sec. III-A, App. B.1.3, C): weighted
cross-entropy with the median-frequency weights, label 6 ignored, normalised as Caffe's; SGD at a
constant learning rate, the first convolutions frozen, on-the-fly augmentation, validation mIoU and
class-average accuracy after every epoch, and a checkpoint after every epoch from which a killed run resumes exactly."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import torch
from torch import nn

from src.core.config import Params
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
from src.train.loop import Run, Task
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


class SegmentationTask(Task):
    """Training `name` (segnet, enet) on terrain_dir/{train,val}: the network from its initial weights,
    the first convolutions frozen, SGD, the augmented train split and the checkpoint; the weighted
    cross-entropy per batch, and the val mIoU with and without the confidence rule per epoch."""

    def __init__(self, name: str, params: Params, terrain_dir: Path, checkpoint_path: Path):
        settings, seed = params.segmentation_training, params.seed
        device = distributed.training_device(params.device)
        distributed.start(device)
        torch.manual_seed(seed)
        self.model = build_segmentation_network(name, params.models, settings.pretrained_for(name))
        freeze_first_n_convs(self.model, settings.freeze_first_convs)
        optimizer = build_optimizer([p for p in self.model.parameters() if p.requires_grad], settings.optimizer)
        self.class_weights = load_class_weights(terrain_dir / "stats.json").to(device)
        train_set = TerrainSegmentationDataset(terrain_dir, "train", settings.augmentation, seed=seed)
        self.val_set = TerrainSegmentationDataset(terrain_dir, "val")
        self.threshold = params.inference.confidence_threshold
        self.run = Run(name, self.model, self.model, optimizer, train_set, settings.epochs, settings.batch_size, seed,
                       checkpoint_path, segmentation_fingerprint(name, params, terrain_dir),
                       checkpoint_rule("segmentation", settings.checkpoint_rule), device=device,
                       lr_schedule=settings.lr_schedule)

    def batch_loss(self, trained: nn.Module, batch: list[torch.Tensor]) -> torch.Tensor:
        images, labels = batch
        return weighted_cross_entropy(trained(images), labels, self.class_weights, UNLABELLED)

    def validate(self) -> dict:
        confusion, _ = segmentation_confusions(self.model, self.val_set, self.threshold)   # one pass, both matrices
        plain = confusion["without_threshold"]
        return {"val_mean_iou": mean_iou(plain), "val_class_average_accuracy": class_average_accuracy(plain),
                "val_mean_iou_thresholded": mean_iou(confusion["with_threshold"])}

    def describe(self, record: dict) -> str:
        return f"val mIoU {record['val_mean_iou']:.4f}, class accuracy {record['val_class_average_accuracy']:.4f}"
