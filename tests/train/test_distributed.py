"""Multi-process training (torchrun / DistributedDataParallel on the gloo backend, 2 CPU processes):
the averaged gradients equal one process's on the same global batch, and a torchrun training runs."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as multiprocessing
import yaml

from src.models.segnet import SegNet
from tests.helpers import REPOSITORY

GLOBAL_BATCH = 4


def _model_and_batch() -> tuple[torch.nn.Module, torch.Tensor, torch.Tensor]:
    torch.manual_seed(0)
    # eval-mode BN: train-mode BN would normalise each process's shard on its own (SyncBatchNorm,
    # which the GPU path uses, does not run on the CPU)
    model = SegNet(6, width=0.125).eval()
    return model, torch.randn(GLOBAL_BATCH, 3, 32, 48), torch.randn(GLOBAL_BATCH, 6, 32, 48)


def _gradients(model: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {name: p.grad.clone() for name, p in model.named_parameters()}


def _rank_step(rank: int, world: int, store: str, out: str) -> None:
    dist.init_process_group("gloo", init_method=f"file://{store}", rank=rank, world_size=world)
    model, images, target = _model_and_batch()
    wrapped = torch.nn.parallel.DistributedDataParallel(model)
    shard = slice(rank * GLOBAL_BATCH // world, (rank + 1) * GLOBAL_BATCH // world)
    torch.nn.functional.mse_loss(wrapped(images[shard]), target[shard]).backward()
    if rank == 0:
        torch.save(_gradients(model), out)
    dist.barrier()
    dist.destroy_process_group()


def test_two_process_gradients_equal_one_process_on_the_global_batch(tmp_path):
    multiprocessing.spawn(_rank_step, args=(2, str(tmp_path / "store"), str(tmp_path / "grads.pt")), nprocs=2)
    averaged = torch.load(tmp_path / "grads.pt", weights_only=True)
    model, images, target = _model_and_batch()
    torch.nn.functional.mse_loss(model(images), target).backward()
    single = _gradients(model)
    assert averaged.keys() == single.keys()
    worst = max((averaged[k] - single[k]).abs().max().item() for k in single)
    assert worst < 1e-5


@pytest.mark.slow
def test_torchrun_trains_and_rank_zero_writes_once(tmp_path, raw_root, smoke_params, build_terrain):
    from src.core.atomic import write_json

    stats = build_terrain(raw_root, tmp_path / "data" / "terrain")
    write_json(tmp_path / "data" / "terrain" / "stats.json", stats)
    params = {**smoke_params, "segmentation_training": {**smoke_params["segmentation_training"], "epochs": 1}}
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))
    torchrun = Path(sys.executable).parent / "torchrun"
    result = subprocess.run([str(torchrun), "--standalone", "--nproc_per_node=2", "-m", "stages.train_segmentation",
                             "--network", "enet"], cwd=tmp_path, capture_output=True, text=True, check=False,
                            env={**os.environ, "PYTHONPATH": str(REPOSITORY), "OMP_NUM_THREADS": "1"})
    assert result.returncode == 0, result.stdout + result.stderr
    assert result.stdout.count("train_segmentation: wrote") == 1          # rank 0 only
    summary = yaml.safe_load((tmp_path / "models/seg/enet/summary.json").read_text())
    assert summary["epoch"] == 1


def test_training_device_is_the_cpu_or_a_clear_error():
    from src.core.config import as_params
    from src.core.errors import ConfigError
    from src.params import compose_params
    from src.train import distributed

    assert distributed.training_device("cpu") == torch.device("cpu")
    assert distributed.backend(torch.device("cpu")) == "gloo"
    assert distributed.backend(torch.device("cuda", 0)) == "nccl"
    with pytest.raises(ConfigError, match="config key device: 'tpu' must be one of cpu, cuda"):
        as_params({**yaml.safe_load(compose_params(["profile=smoke"])), "device": "tpu"})
    if not torch.cuda.is_available():
        with pytest.raises(ConfigError, match="no CUDA GPU"):
            distributed.training_device("cuda")


def test_sync_batchnorm_conversion_keeps_parameters_and_checkpoint_keys():
    """What the GPU path relies on: converting BN to SyncBatchNorm in place keeps the very
    parameter objects the optimizer holds, and the state-dict keys a checkpoint is saved under."""
    model = SegNet(6, width=0.125)
    parameters, keys = list(model.parameters()), list(model.state_dict())
    converted = torch.nn.SyncBatchNorm.convert_sync_batchnorm(model)
    assert converted is model
    assert any(isinstance(m, torch.nn.SyncBatchNorm) for m in model.modules())
    assert all(a is b for a, b in zip(parameters, model.parameters(), strict=True))
    assert list(model.state_dict()) == keys
