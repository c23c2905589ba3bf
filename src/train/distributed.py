"""Multi-process training with torchrun (DistributedDataParallel on the gloo backend): several CPU
processes on one or more nodes. Without torchrun's environment everything is a single process.
The training loop runs on the CPU for now; the GPU path (NCCL, SyncBatchNorm, tensors on the device)
is not written yet.

    torchrun --nproc_per_node=2 -m stages.train_segmentation --network segnet
    torchrun --nnodes=2 --node_rank=0 --master_addr=HOST --nproc_per_node=4 -m stages.train_segmentation ...

Each process trains on its shard of every epoch (DistributedSampler, reshuffled per epoch with
set_epoch); gradients are averaged; rank 0 alone writes checkpoints and outputs."""

from __future__ import annotations

import os

import torch.distributed as dist
from torch import nn


def start() -> None:
    """Join the process group torchrun describes (WORLD_SIZE > 1); a no-op otherwise."""
    if int(os.environ.get("WORLD_SIZE", "1")) > 1 and not dist.is_initialized():
        dist.init_process_group(backend="gloo")


def active() -> bool:
    return dist.is_available() and dist.is_initialized() and dist.get_world_size() > 1


def is_main_process() -> bool:
    return not active() or dist.get_rank() == 0


def synchronise() -> None:
    if active():
        dist.barrier()


def wrap(module: nn.Module) -> nn.Module:
    """DistributedDataParallel around the module that trains. Train-mode BN sees only this process's
    shard of the batch (SyncBatchNorm, the remedy, needs GPUs)."""
    return nn.parallel.DistributedDataParallel(module) if active() else module
