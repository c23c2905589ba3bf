"""Running a DVC stage: read params.yaml, call the stage, turn known failures into one line."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable

from src.errors import ConfigError, DataError
from src.params import load_params


def run_stage(name: str, stage: Callable[[dict], None], params_file: str = "params.yaml") -> None:
    """Call `stage(params)`; a DataError or ConfigError prints `error: <stage>: <what>` and exits 1."""
    started = time.perf_counter()
    try:
        stage(load_params(params_file))
    except (DataError, ConfigError) as error:
        print(f"error: {name}: {error}", file=sys.stderr)
        raise SystemExit(1) from None
    except OSError as error:  # disk full, read-only output, permissions
        where = f"{error.filename}: " if error.filename else ""
        print(f"error: {name}: {where}{error.strerror or error}", file=sys.stderr)
        raise SystemExit(1) from None
    print(f"{name}: done in {time.perf_counter() - started:.1f} s")
