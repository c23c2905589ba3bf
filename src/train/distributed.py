"""Multi-process training with torchrun (DistributedDataParallel): one process per GPU (NCCL) or,
on CPUs, per core group (gloo). Without torchrun's environment everything is a single process.

    torchrun --nproc_per_node=2 -m stages.train_segmentation --network segnet
    torchrun --nnodes=2 --node_rank=0 --master_addr=HOST --nproc_per_node=4 -m stages.train_segmentation ...

Each process trains on its shard of every epoch (DistributedSampler, reshuffled per epoch with
set_epoch); gradients are averaged; rank 0 alone writes checkpoints and outputs."""

from __future__ import annotations

import os

import torch
import torch.distributed as dist
from torch import nn


def start() -> None:
    """Join the process group torchrun describes (WORLD_SIZE > 1); a no-op otherwise."""
    if int(os.environ.get("WORLD_SIZE", "1")) > 1 and not dist.is_initialized():
        dist.init_process_group(backend="nccl" if torch.cuda.is_available() else "gloo")
        if torch.cuda.is_available():
            torch.cuda.set_device(int(os.environ.get("LOCAL_RANK", "0")))


def active() -> bool:
    return dist.is_available() and dist.is_initialized() and dist.get_world_size() > 1


def is_main_process() -> bool:
    return not active() or dist.get_rank() == 0


def synchronise() -> None:
    if active():
        dist.barrier()


def wrap(module: nn.Module) -> nn.Module:
    """DistributedDataParallel around the module that trains (SyncBatchNorm on GPUs, where each
    process's batch is a shard; train-mode BN on CPUs sees only the local shard)."""
    if not active():
        return module
    if torch.cuda.is_available():
        module = nn.SyncBatchNorm.convert_sync_batchnorm(module).cuda()
        return nn.parallel.DistributedDataParallel(module, device_ids=[torch.cuda.current_device()])
    return nn.parallel.DistributedDataParallel(module)
