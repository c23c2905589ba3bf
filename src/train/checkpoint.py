"""Training checkpoints: everything needed to resume a run exactly (model, optimizer, the global
torch RNG, the epoch, the history so far, the weights the checkpoint rule has selected so far),
written atomically and read with weights_only=True, so a checkpoint file cannot run code. A
checkpoint carries the fingerprint of the settings that made it; a run resumes only from a
checkpoint of the same settings."""

from __future__ import annotations

import copy
import hashlib
import io
import json
from pathlib import Path

import torch
from torch import nn

from src.core.atomic import write_bytes
from src.models.weights import load_weights, read_checkpoint, save_weights
from src.train.code_hash import source_hash

__all__ = ["fingerprint", "load_weights", "read_checkpoint", "resume", "save_checkpoint", "save_weights"]

def fingerprint(settings: dict) -> str:
    """A short hash of what defines a run: its JSON-serialisable settings (and data), the code, and
    torch's thread count (the CPU kernels' sums, hence the last bits of the weights, depend on it)."""
    payload = json.dumps({"settings": settings, "code": source_hash(), "threads": torch.get_num_threads()},
                         sort_keys=True, default=str)
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


def save_checkpoint(path: Path, model: nn.Module, optimizer: torch.optim.Optimizer, epoch: int,
                    history: list[dict], run_fingerprint: str, selected: dict) -> None:
    buffer = io.BytesIO()
    state = {"model": model.state_dict(), "optimizer": optimizer.state_dict(), "epoch": epoch,
             "torch_rng": torch.get_rng_state(), "history": history, "fingerprint": run_fingerprint,
             "selected": selected}
    if torch.cuda.is_initialized():
        state["cuda_rng"] = torch.cuda.get_rng_state_all()
    torch.save(state, buffer)
    write_bytes(path, buffer.getvalue())


def resume(path: Path, model: nn.Module, optimizer: torch.optim.Optimizer, run_fingerprint: str
           ) -> tuple[int, list[dict], dict]:
    """Load the checkpoint at `path` if it belongs to this run; returns (epochs done, history, the
    selected weights so far). A missing checkpoint or one of other settings starts from scratch:
    (0, [], the model's weights as they are)."""
    if not path.exists() or (checkpoint := read_checkpoint(path)).get("fingerprint") != run_fingerprint:
        return 0, [], copy.deepcopy(model.state_dict())
    model.load_state_dict(checkpoint["model"])
    optimizer.load_state_dict(checkpoint["optimizer"])
    torch.set_rng_state(checkpoint["torch_rng"])
    if "cuda_rng" in checkpoint and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(checkpoint["cuda_rng"])
    return int(checkpoint["epoch"]), list(checkpoint["history"]), checkpoint["selected"]
