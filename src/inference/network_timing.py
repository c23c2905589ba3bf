"""The benchmark stage's measurement (Table B.1, Table A.1, Sec. V.B): batch-1 inference time of the
study's networks -> metrics/timing.json.

Per model x input size x path (eager, or BN folded into the convolutions): the median, min and max of
`benchmark.runs` timed forward passes after `benchmark.warmup` untimed ones, the frame rate, forward
GFLOPs and parameter count; for a folded path also the largest difference of its output from the
eager network's on the timed input (Table A.1: merging BN must not change the result). Untrained
weights seeded with `seed` (time does not depend on the weights; BN statistics are randomised so the
folding check is not trivially met), 6 terrain classes, `benchmark.width` for SegNet / FCN-8s.

The times vary from run to run by nature: metrics/timing.json is the one output of the pipeline that
is exempt from byte-equality (reproducibility) checks; everything else in it is deterministic."""

from __future__ import annotations

from pathlib import Path

import torch

from src.core import paths
from src.core.config import Params
from src.core.config.evaluation import BenchmarkSettings
from src.core.errors import ConfigError
from src.core.outputs import Timing, write_output
from src.core.terrain_classes import NUM_TERRAIN_CLASSES
from src.inference.timing import (
    count_gflops,
    count_parameters,
    default_threads,
    device_name,
    randomise_batchnorm,
    select_device,
    time_paths,
    torch_threads,
)
from src.models import build_model

NOTE = ("untrained weights (seeded; BN statistics randomised): inference time does not depend on the weights; "
        "batch 1, eval mode, torch.inference_mode; times vary from run to run and machine to machine")


def build_network(name: str, settings: BenchmarkSettings, seed: int, device: torch.device) -> torch.nn.Module:
    """Untrained, seeded, eval-mode network `name` at the benchmark's width (SegNet's and FCN-8s's
    channels scale with it), on `device`."""
    torch.manual_seed(seed)
    base = name.removesuffix("_roughness")
    keywords = {"width": float(settings.width)} if base in ("segnet", "fcn8s") else {}
    network = build_model(name, NUM_TERRAIN_CLASSES, **keywords)
    return randomise_batchnorm(network, seed).eval().to(device)


def measure(settings: BenchmarkSettings, seed: int, device: torch.device) -> list[dict]:
    """One record per model x size x path (Table B.1 / Table A.1 / Sec. V.B), in the config's order."""
    records = []
    for name in settings.models:
        network = build_network(name, settings, seed, device)
        parameters = count_parameters(network)
        for height, width in settings.sizes:
            generator = torch.Generator().manual_seed(seed)
            example = torch.randn(1, 3, height, width, generator=generator).to(device)
            gflops = round(count_gflops(network, example), 3)
            for result in time_paths(network, example, settings.paths, settings.runs, settings.warmup, device):
                records.append({"model": name, "size": f"{height}x{width}", **result, "gflops": gflops,
                                "params": parameters})
        del network
    return records


def format_table(records: list[dict]) -> str:
    lines = [f"{'model':<18} {'size':<8} {'path':<22} {'ms median':>10} {'fps':>8}"]
    lines += [f"{r['model']:<18} {r['size']:<8} {r['path']:<22} {r['ms_median']:>10.1f} {r['fps']:>8.2f}"
              for r in records]
    return "\n".join(lines)


def benchmark(params: Params, output: Path = paths.TIMING) -> dict:
    """Time every configured network and write `output` (metrics/timing.json); returns what it wrote."""
    settings = params.benchmark
    try:
        device = select_device(settings.device)
    except ValueError as error:          # cuda asked for on a machine without one
        raise ConfigError("benchmark.device", str(error)) from None
    with torch_threads(settings.threads or default_threads()) as threads:
        print(f"benchmark: {len(settings.models)} networks x {len(settings.sizes)} sizes x "
              f"{len(settings.paths)} paths, {settings.warmup} warm-up + {settings.runs} timed runs, "
              f"{device_name(device)}, {threads} threads", flush=True)
        records = measure(settings, params.seed, device)
    timing = {"device": device_name(device), "threads": threads, "torch": torch.__version__,
              "warmup": settings.warmup, "runs": settings.runs, "width": settings.width,
              "note": NOTE, "records": records}
    write_output(output, Timing, timing)
    print(format_table(records))
    folded = [r["max_abs_diff_vs_eager"] for r in records if "max_abs_diff_vs_eager" in r]
    if folded:
        print(f"benchmark: folded vs eager outputs differ by at most {max(folded):.2e}")
    print(f"benchmark: wrote {output}")
    return timing
