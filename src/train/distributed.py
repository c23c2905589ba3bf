"""Where training runs, and multi-process training with torchrun (DistributedDataParallel).

`device: cpu` (the default, deterministic) trains on the CPU; several torchrun processes then use
the gloo backend. `device: cuda` trains on one GPU per process (LOCAL_RANK), on the NCCL backend,
with SyncBatchNorm so that train-mode BN normalises over the global batch, as one process would.

    torchrun --nproc_per_node=2 -m stages.train_segmentation --network segnet
    torchrun --nnodes=2 --node_rank=0 --master_addr=HOST --nproc_per_node=4 -m stages.train_segmentation ...

Each process trains on its shard of every epoch (DistributedSampler, reshuffled per epoch with
set_epoch); gradients are averaged; rank 0 alone writes checkpoints and outputs. The CUDA path is
written for GPUs but tested only on CPU machines: its pieces (device choice, SyncBatchNorm
conversion, the NCCL choice) are unit-tested, a GPU run is not part of CI."""

from __future__ import annotations

import os

import torch
import torch.distributed as dist
from torch import nn

from src.core.config.models import DEVICES
from src.core.config.rules import choice
from src.core.errors import ConfigError


def training_device(name: str) -> torch.device:
    """The device of this process (the `device` setting): the CPU, or under torchrun the GPU numbered
    LOCAL_RANK."""
    choice("device", name, DEVICES)
    if name == "cpu":
        return torch.device("cpu")
    if not torch.cuda.is_available():
        raise ConfigError("device", "cuda was asked for but this machine has no CUDA GPU (set device=cpu)")
    device = torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
    torch.cuda.set_device(device)
    return device


def backend(device: torch.device) -> str:
    return "nccl" if device.type == "cuda" else "gloo"


def start(device: torch.device) -> None:
    """Join the process group torchrun describes (WORLD_SIZE > 1); a no-op otherwise."""
    if int(os.environ.get("WORLD_SIZE", "1")) > 1 and not dist.is_initialized():
        dist.init_process_group(backend=backend(device))


def active() -> bool:
    return dist.is_available() and dist.is_initialized() and dist.get_world_size() > 1


def is_main_process() -> bool:
    return not active() or dist.get_rank() == 0


def synchronise() -> None:
    if active():
        dist.barrier()


def wrap(module: nn.Module, device: torch.device) -> nn.Module:
    """DistributedDataParallel around the module that trains, when there are several processes.
    On GPUs its BN layers become SyncBatchNorm first (in place: the parameters, and so the
    optimizer's references and the checkpoint's keys, stay the same). On the CPU, train-mode BN
    sees only this process's shard of the batch (SyncBatchNorm does not run on the CPU)."""
    if not active():
        return module
    if device.type == "cuda":
        module = nn.SyncBatchNorm.convert_sync_batchnorm(module)
        return nn.parallel.DistributedDataParallel(module, device_ids=[device.index])
    return nn.parallel.DistributedDataParallel(module)
