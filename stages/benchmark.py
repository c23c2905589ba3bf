"""Stage benchmark (Table B.1, Table A.1, Sec. V.B): batch-1 inference time of the study's networks
-> metrics/timing.json (src/inference/network_timing.py), the one output whose values vary from run to run."""

from __future__ import annotations

from src.core.stage import run_stage
from src.inference.network_timing import benchmark

if __name__ == "__main__":
    run_stage("benchmark", benchmark)
