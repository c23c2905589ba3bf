"""Pretraining a segmentation network on a source task (App. C.1): the stand-in for the study's
Cityscapes / SUN RGB-D weights when no real file is given. The network (models.<network>, with a
classifier for the task's classes) trains on the task's photos outside the terrain val split with
unweighted cross-entropy and SGD; a seeded `pretraining.val_fraction` of them scores each epoch,
and the checkpoint rule keeps one. Its model.pt loads through segmentation_training.pretrained like
any weights file: every tensor but the classifier carries over to the terrain network."""

from __future__ import annotations

import hashlib
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader

from src.core.atomic import atomic_directory, write_text
from src.core.config import Params
from src.core.outputs import PretrainingEpoch, PretrainingSummary, check, write_output
from src.data.datasets import SegmentationArrays
from src.data.source_tasks import SourceTask, read_source_task
from src.evaluation.metrics import confusion_matrix, mean_iou
from src.models import build_model
from src.train import distributed
from src.train.checkpoint import fingerprint, save_weights
from src.train.checkpoint_rule import checkpoint_rule
from src.train.history import history_tsv
from src.train.loop import Run, Task, train_epochs
from src.train.losses import weighted_cross_entropy
from src.train.optimizers import build_optimizer

Part = tuple[list[str], np.ndarray, np.ndarray]            # names, images, labels of some photos


def split_source(task: SourceTask, val_fraction: float, seed: int) -> tuple[Part, Part, dict]:
    """(train, val, counts) of the task: a seeded permutation's first round(val_fraction x N) photos
    (at least one) are val; counts says how many photos went where (PretrainingImages)."""
    order = np.random.default_rng([seed, 11]).permutation(len(task.names))
    count = max(1, round(val_fraction * len(order)))
    if count >= len(order):
        raise ValueError(f"source task {task.name}: {len(order)} photo(s) leave none to train on")
    val, train = np.sort(order[:count]), np.sort(order[count:])

    def part(indices: np.ndarray) -> Part:
        return [task.names[i] for i in indices], task.images[indices], task.labels[indices]
    return (part(train), part(val),
            {"train": len(train), "val": len(val), "terrain_val_left_out": task.held_out, "unpaired": task.unpaired})


def pretraining_fingerprint(network: str, task: SourceTask, params: Params) -> str:
    """What decides the bytes of a pretraining: the network, the settings, the seed, the device, the
    task's data (by sha256, read in place) and the code; a checkpoint of another fingerprint is not
    resumed."""
    data = hashlib.sha256()
    for array in (task.images, task.labels):
        data.update(np.ascontiguousarray(array))
    return fingerprint({"network": network, "task": task.name, "model": params.models.of(network),
                        "pretraining": asdict(params.pretraining), "seed": params.seed, "device": params.device,
                        "data": data.hexdigest()})


@torch.inference_mode()
def score(model: nn.Module, val_set: SegmentationArrays, num_classes: int) -> dict:
    """Mean IoU (over the classes the val photos hold) and pixel accuracy of the labelled pixels."""
    model.eval()
    total = np.zeros((num_classes, num_classes + 1), np.int64)
    device = next(model.parameters()).device
    for images, labels in DataLoader(val_set, batch_size=8):
        predicted = model(images.to(device)).argmax(dim=1).cpu()
        total += confusion_matrix(predicted.numpy(), labels.numpy(), num_classes, ignore_index=num_classes)
    labelled = total.sum()
    return {"val_mean_iou": mean_iou(total),
            "val_pixel_accuracy": float(np.trace(total[:, :num_classes]) / labelled) if labelled else float("nan")}


class PretrainingTask(Task):
    """Training `network` on `task` (a source task): the network for the task's classes, SGD, the
    augmented train photos and the checkpoint; unweighted cross-entropy per batch, and the val mIoU
    and pixel accuracy per epoch."""

    def __init__(self, network: str, task: SourceTask, params: Params, train: Part, val: Part, output: Path,
                 checkpoint: Path):
        device = distributed.training_device(params.device)
        distributed.start(device)
        settings, seed = params.pretraining, params.seed
        torch.manual_seed(seed)
        self.classes = len(task.classes)
        self.model = build_model(network, self.classes, **params.models.of(network))
        optimizer = build_optimizer(list(self.model.parameters()), settings.optimizer)
        train_set = SegmentationArrays(output, *train, settings.augmentation, seed)
        self.val_set = SegmentationArrays(output, *val)
        self.uniform = torch.ones(self.classes, device=device)
        self.run = Run(f"pretrain {task.name} {network}", self.model, self.model, optimizer, train_set,
                       settings.epochs, settings.batch_size, seed, checkpoint,
                       pretraining_fingerprint(network, task, params),
                       checkpoint_rule("segmentation", settings.checkpoint_rule),
                       lr_schedule=settings.lr_schedule, device=device)

    def batch_loss(self, trained: nn.Module, batch: list[torch.Tensor]) -> torch.Tensor:
        images, labels = batch
        return weighted_cross_entropy(trained(images), labels, self.uniform, self.classes)

    def validate(self) -> dict:
        return score(self.model, self.val_set, self.classes)

    def describe(self, record: dict) -> str:
        return f"val mIoU {record['val_mean_iou']:.4f}, pixel accuracy {record['val_pixel_accuracy']:.4f}"


def pretrain(network: str, task_name: str, params: Params, terrain_val_index: Path, output: Path,
             checkpoint: Path, progress: bool = True) -> dict:
    """Train `network` on source task `task_name` on params.device into `output` (model.pt, history.tsv,
    summary.json, in one atomic step); returns the summary."""
    settings = params.pretraining
    task = read_source_task(task_name, params.data, terrain_val_index, (params.terrain.width, params.terrain.height))
    train, val, counts = split_source(task, settings.val_fraction, params.seed)
    training = PretrainingTask(network, task, params, train, val, output, checkpoint)
    history = train_epochs(training, progress)
    for record in history:
        check(PretrainingEpoch, record, output / "history.tsv")
    metadata = {"network": network, "task": task_name, "num_classes": training.classes, "classes": task.classes,
                "images": counts, "model_settings": params.models.of(network),
                "checkpoint_rule": settings.checkpoint_rule, "lr_schedule": settings.lr_schedule}
    summary = {**metadata, **history[training.run.checkpoint_rule.selected(history)]}
    with atomic_directory(output) as staging:
        save_weights(staging / "model.pt", training.model, **{key: metadata[key] for key in
                                                               ("network", "task", "num_classes", "model_settings")})
        write_text(staging / "history.tsv", history_tsv(history))
        write_output(staging / "summary.json", PretrainingSummary, summary)
    return summary
