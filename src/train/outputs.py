"""What a finished training leaves in its output folder (a DVC stage's, or a sweep job's): the
weights, the per-epoch curves and a summary of the last epoch, written in one atomic step."""

from __future__ import annotations

from pathlib import Path

from torch import nn

from src.atomic import atomic_directory, write_json, write_text
from src.train.checkpoint import save_weights
from src.train.history import history_tsv


def write_training_outputs(directory: Path, model: nn.Module, history: list[dict], metadata: dict,
                           summary: dict | None = None) -> None:
    """directory/{model.pt (weights + metadata), history.tsv, summary.json (metadata, the last
    epoch, and `summary`)}."""
    with atomic_directory(directory) as staging:
        save_weights(staging / "model.pt", model, **metadata)
        write_text(staging / "history.tsv", history_tsv(history))
        write_json(staging / "summary.json", {**metadata, **history[-1], **(summary or {})})
