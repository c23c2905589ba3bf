"""The epoch loop every training shares: the epoch's learning rate, shuffle per epoch, one optimizer
step per batch, validate, record the epoch, keep the weights the checkpoint rule selects, checkpoint,
report; resumable from the checkpoint of the same run. What differs between the trainings is a Task
(src/train/segmentation.py, roughness.py, pretraining.py)."""

from __future__ import annotations

import copy
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn
from torch.utils.data import DataLoader, Dataset, DistributedSampler, RandomSampler, Sampler
from tqdm import tqdm

from src.train import distributed
from src.train.checkpoint import resume, save_checkpoint
from src.train.checkpoint_rule import CheckpointRule
from src.train.schedule import set_epoch_learning_rate


def epoch_sampler(dataset: Dataset, seed: int, epoch: int) -> Sampler:
    """A shuffle of its own per epoch (App. D.1: shuffled each epoch), independent of any RNG state;
    under torchrun, this process's shard of it."""
    if distributed.active():
        sampler = DistributedSampler(dataset, shuffle=True, seed=seed, drop_last=False)
        sampler.set_epoch(epoch)
        return sampler
    return RandomSampler(dataset, generator=torch.Generator().manual_seed(seed * 100_003 + epoch))


@dataclass
class Run:
    """One training run: what it trains, on what, and where it keeps its checkpoint."""

    label: str                                   # for progress lines, e.g. "segnet" or "sgd-berhu"
    model: nn.Module                             # what the checkpoint holds
    trained: nn.Module                           # the part that learns (the model, or the roughness branch)
    optimizer: torch.optim.Optimizer
    train_set: Dataset                           # with set_epoch(epoch) for the augmentation draws
    epochs: int
    batch_size: int
    seed: int
    checkpoint: Path
    fingerprint: str
    checkpoint_rule: CheckpointRule              # which epoch's weights the run ends with
    clip_grad_norm: float | None = None          # largest gradient norm of a step (None: no clipping)
    device: torch.device = torch.device("cpu")   # where the model and the batches go (distributed.training_device)
    lr_schedule: str = "constant"                # src/train/schedule.py


class Task(ABC):
    """One kind of training as the loop runs it: a subclass's __init__ builds `run` from the settings;
    the loop calls batch_loss for every batch and validate after every epoch."""

    run: Run

    @abstractmethod
    def batch_loss(self, trained: nn.Module, batch: list[torch.Tensor]) -> torch.Tensor:
        """The loss of one batch (on run.device). The forward pass must go through `trained`: under
        torchrun, the DDP wrapper of run.trained that averages the gradients."""

    @abstractmethod
    def validate(self) -> dict:
        """The val scores of the weights as they are: the epoch's record holds them."""

    @abstractmethod
    def describe(self, record: dict) -> str:
        """One epoch's scores for its progress line."""


def epoch_loader(run: Run, epoch: int) -> DataLoader:
    """The training batches of `epoch`: the split's augmentation draw of that epoch, in its shuffle."""
    run.train_set.set_epoch(epoch)
    return DataLoader(run.train_set, batch_size=run.batch_size, sampler=epoch_sampler(run.train_set, run.seed, epoch))


def train_epochs(task: Task, progress: bool = True) -> list[dict]:
    """Train task.run through its epochs, resuming from its checkpoint; returns one record per epoch:
    {"epoch", "train_loss", **task.validate()} (no wall-clock time: the records are outputs, and the
    same run must give the same bytes). The model ends with the weights of the epoch
    run.checkpoint_rule selects from those records."""
    run = task.run
    run.model.to(run.device)                     # before resuming: the optimizer state follows the parameters
    done, history, selected = resume(run.checkpoint, run.model, run.optimizer, run.fingerprint)
    progress = progress and distributed.is_main_process()
    if progress and done:
        print(f"{run.label}: resumed from {run.checkpoint} after epoch {done}", flush=True)
    trained = distributed.wrap(run.trained, run.device)
    for epoch in range(done, run.epochs):
        started = time.perf_counter()
        set_epoch_learning_rate(run.optimizer, run.lr_schedule, epoch, run.epochs)
        loader = epoch_loader(run, epoch)
        run.model.train()
        losses = []
        for batch in tqdm(loader, desc=f"{run.label} epoch {epoch + 1}", leave=False, disable=not progress or None):
            run.optimizer.zero_grad(set_to_none=True)
            loss = task.batch_loss(trained, [tensor.to(run.device, non_blocking=True) for tensor in batch])
            loss.backward()
            if run.clip_grad_norm:
                nn.utils.clip_grad_norm_(run.trained.parameters(), run.clip_grad_norm)
            run.optimizer.step()
            losses.append(loss.item())
        record = {"epoch": epoch + 1, "train_loss": sum(losses) / len(losses), **task.validate()}
        history.append(record)
        if run.checkpoint_rule.selected(history) == epoch:
            selected = copy.deepcopy(run.model.state_dict())
        if distributed.is_main_process():
            save_checkpoint(run.checkpoint, run.model, run.optimizer, epoch + 1, history, run.fingerprint, selected)
        distributed.synchronise()
        if progress:
            print(f"{run.label} epoch {epoch + 1}/{run.epochs}: loss {record['train_loss']:.4f}, "
                  f"{task.describe(record)} ({time.perf_counter() - started:.1f} s)", flush=True)
    run.model.load_state_dict(selected)
    return history
