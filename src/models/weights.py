"""Weights files: written atomically with plain metadata; read with `torch.load(weights_only=True)`, so
a file cannot run code, and loaded into a network only when every tensor fits. One-line DataErrors
name the file.

Besides tensors and plain values, the loader accepts a numpy float64 scalar: davidtvs/PyTorch-ENet's
checkpoints ({'epoch', 'miou', 'state_dict', 'optimizer'}, utils.py save_checkpoint) hold their mean
IoU as one. Unpickling it takes numpy's `scalar` (which builds a scalar from a dtype and raw bytes),
`numpy.dtype` and the float64 dtype's class (whose state the pickle sets): exactly these are
allowed, under the name numpy 2 pickles `scalar` with and the one numpy 1 did; none runs code."""

from __future__ import annotations

import io
import pickle
from contextlib import nullcontext
from pathlib import Path

import numpy as np
import torch
from torch import nn

from src.core.atomic import write_bytes
from src.core.errors import DataError


def _numpy_scalar_globals() -> list:
    try:
        from numpy._core.multiarray import scalar  # numpy >= 2
    except ImportError:                                     # pragma: no cover - numpy 1.x
        from numpy.core.multiarray import scalar
    return [(scalar, "numpy._core.multiarray.scalar"), (scalar, "numpy.core.multiarray.scalar"), np.dtype,
            type(np.dtype(np.float64))]


NUMPY_SCALAR_GLOBALS = _numpy_scalar_globals()


def _allow_numpy_scalars():
    safe_globals = getattr(torch.serialization, "safe_globals", None)   # torch >= 2.5
    return safe_globals(NUMPY_SCALAR_GLOBALS) if safe_globals is not None else nullcontext()


def _refusal(error: pickle.UnpicklingError) -> str:
    """What torch's weights-only loader met, from its message (whose other lines advise
    weights_only=False: exactly what must not be done with such a file)."""
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    after = next((i + 1 for i, line in enumerate(lines) if "WeightsUnpickler error" in line), len(lines))
    return lines[after] if after < len(lines) else type(error).__name__


def read_checkpoint(path: str | Path) -> dict:
    """A checkpoint (or weights) file as a dict of tensors and plain values; DataError if it is
    not one (random bytes, a pickle that would run code, a truncated or missing file)."""
    try:
        with _allow_numpy_scalars():
            checkpoint = torch.load(Path(path), map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as error:
        raise DataError(path, f"not a PyTorch checkpoint: the safe loader refused it ({_refusal(error)}); a file "
                              "that holds more than tensors and plain values is never loaded") from error
    except (RuntimeError, EOFError, OSError, ValueError) as error:
        detail = next(iter(str(error).splitlines()), "") or type(error).__name__   # EOFError of an empty file: ""
        raise DataError(path, f"not a PyTorch checkpoint ({detail})") from error
    if not isinstance(checkpoint, dict):
        raise DataError(path, "not a checkpoint (expected a dict)")
    return checkpoint


def load_weights(path: str | Path, model: nn.Module, what: str) -> dict:
    """Load a state dict, or {"model": state dict, ...metadata}, into `model`; a file of another
    network or class count is a DataError naming the file and the first tensor that does not fit.
    Returns the metadata."""
    weights = read_checkpoint(path)
    state = weights.get("model", weights)
    own = model.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    wrong = [k for k in own if k in state and getattr(state[k], "shape", None) != own[k].shape]
    if missing or unexpected or wrong:
        if wrong:
            found = getattr(state[wrong[0]], "shape", type(state[wrong[0]]).__name__)
            detail = f"{wrong[0]} is {tuple(found)}, expected {tuple(own[wrong[0]].shape)}"
        else:
            detail = f"missing {missing[0]}" if missing else f"unexpected {unexpected[0]}"
        raise DataError(path, f"not weights of this {what}: {detail}")
    model.load_state_dict(state)
    return {k: v for k, v in weights.items() if k != "model"}


def save_weights(path: Path, model: nn.Module, **metadata) -> None:
    """The trained weights (on the CPU, whatever device trained them) with plain metadata (network
    name, class count, ...), atomically."""
    buffer = io.BytesIO()
    torch.save({"model": {k: v.cpu() for k, v in model.state_dict().items()}, **metadata}, buffer)
    write_bytes(path, buffer.getvalue())
