"""The project's own exceptions: each one prints as a single line that names the file or key."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


class DataError(Exception):
    """A problem with one input file or dataset root; `reason` is what a skip of it is counted as."""

    def __init__(self, path: str | Path, problem: str, reason: str = "unreadable or invalid file"):
        super().__init__(f"{path}: {problem}")
        self.path = str(path)
        self.problem = problem
        self.reason = reason


class ConfigError(Exception):
    """A missing or out-of-range configuration value."""

    def __init__(self, key: str, problem: str):
        super().__init__(f"config key {key}: {problem}")
        self.key = key
        self.problem = problem


@contextmanager
def one_line_errors(name: str = "") -> Iterator[None]:
    """Inside it, a DataError, ConfigError or OSError (disk full, read-only output, permissions) ends
    the program as one line on stderr, `error: <name>: <what>`, with exit status 1 and no traceback."""
    prefix = f"error: {name}: " if name else "error: "
    try:
        yield
    except (DataError, ConfigError) as error:
        print(f"{prefix}{error}", file=sys.stderr)
        raise SystemExit(1) from None
    except OSError as error:
        where = f"{error.filename}: " if error.filename else ""
        print(f"{prefix}{where}{error.strerror or error}", file=sys.stderr)
        raise SystemExit(1) from None
