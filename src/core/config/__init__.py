"""Typed configuration: one dataclass per section of params.yaml (the schema: types, defaults and
range rules) and the functions that turn a mapping, a DictConfig or a file into checked settings."""

from __future__ import annotations

from pathlib import Path

from src.core import paths
from src.core.config.loading import as_settings, read_settings
from src.core.config.schema import Params, SweepParams

PARAMS_FILE = paths.PARAMS               # what the stages read, where DVC runs them: the repository root


def load_params(path: str | Path = PARAMS_FILE) -> Params:
    """params.yaml as checked, typed settings (every stage reads it here)."""
    return read_settings(Params, path)


def as_params(params: object) -> Params:
    """`params` (a mapping, a DictConfig or Params) as Params."""
    return as_settings(Params, params)


__all__ = ["Params", "SweepParams", "as_params", "as_settings", "load_params", "read_settings"]
