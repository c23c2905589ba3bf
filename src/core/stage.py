"""Running a DVC stage: read params.yaml as typed settings, call the stage, known failures as one line."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from src.core.config import PARAMS_FILE, Params, load_params
from src.core.errors import one_line_errors


def run_stage(name: str, stage: Callable[[Params], None], params_file: Path = PARAMS_FILE) -> None:
    """Call `stage(params)`; a DataError, ConfigError or OSError prints `error: <stage>: <what>` and exits 1."""
    started = time.perf_counter()
    with one_line_errors(name):
        stage(load_params(params_file))
    print(f"{name}: done in {time.perf_counter() - started:.1f} s")
