"""The measuring sections of params.yaml: `evaluate` (App. D.3), `benchmark` (Table B.1, Table A.1,
Sec. V-B) and `report`."""

from __future__ import annotations

from dataclasses import dataclass

from src.core import paths
from src.core.config.models import DEVICES, MODEL_NAMES
from src.core.config.rules import MAX_REPEATS, MAX_THREADS, choice, count, pair, positive
from src.core.errors import ConfigError

TIMED_PATHS = ("eager", "folded", "folded_channels_last")   # folded: BN merged into the convolutions (App. A)


@dataclass
class EvaluateSettings:
    samples: int = 4              # val images (Fig. 3) and roughness patches (Fig. 5) kept for the report

    def __post_init__(self) -> None:
        count("samples", self.samples, 0, MAX_REPEATS)


@dataclass
class BenchmarkSettings:
    """`benchmark`: batch-1 inference time of untrained networks at `width`."""

    models: list[str]
    sizes: list[list[int]]        # [[height, width], ...]
    paths: list[str]
    width: float
    warmup: int
    runs: int
    threads: int | None
    device: str

    def __post_init__(self) -> None:
        for key, names, known in (("models", self.models, MODEL_NAMES), ("paths", self.paths, TIMED_PATHS)):
            if not names:
                raise ConfigError(key, f"must be a non-empty list of {', '.join(known)}")
            for name in names:
                choice(key, name, known)
        if not self.sizes:
            raise ConfigError("sizes", "must be a non-empty list of [height, width]")
        for size in self.sizes:
            pair("sizes", size)
        positive("width", self.width)
        count("warmup", self.warmup, 0, MAX_REPEATS)
        count("runs", self.runs, 1, MAX_REPEATS)
        if self.threads is not None:
            count("threads", self.threads, 1, MAX_THREADS)
        choice("device", self.device, DEVICES)


@dataclass
class ReportSettings:
    sweeps_dir: str = paths.SWEEPS.as_posix()     # the sweep tables the report shows (python -m src.sweep)
