"""The project's own exceptions: each one prints as a single line that names the file or key."""

from __future__ import annotations

from pathlib import Path


class DataError(Exception):
    """A problem with one input file or dataset root."""

    def __init__(self, path: str | Path, problem: str):
        super().__init__(f"{path}: {problem}")
        self.path = str(path)
        self.problem = problem


class ConfigError(Exception):
    """A missing or out-of-range configuration value."""

    def __init__(self, key: str, problem: str):
        super().__init__(f"config key {key}: {problem}")
        self.key = key
        self.problem = problem
