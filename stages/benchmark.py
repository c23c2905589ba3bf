"""Stage benchmark (Table B.1, Table A.1, Sec. V.B): batch-1 inference time of the study's networks
-> metrics/timing.json.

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

from src.atomic import write_json
from src.errors import ConfigError
from src.models import MODEL_NAMES, build_model
from src.params import require
from src.stage import run_stage
from src.timing import (
    PATHS,
    count_gflops,
    count_parameters,
    default_threads,
    device_name,
    randomise_batchnorm,
    select_device,
    time_paths,
    torch_threads,
)

OUTPUT = Path("metrics/timing.json")
NUM_CLASSES = 6
WIDTH_SCALED = ("segnet", "fcn8s", "segnet_roughness")   # build_model's `width` applies to SegNet and FCN-8s
NOTE = ("untrained weights (seeded; BN statistics randomised): inference time does not depend on the weights; "
        "batch 1, eval mode, torch.inference_mode; times vary from run to run and machine to machine")


def _is_integer(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def read_settings(params: dict) -> dict:
    """The `benchmark` section, checked: a bad value is a one-line ConfigError naming its key."""
    if not isinstance(require(params, "benchmark"), dict):
        raise ConfigError("benchmark", "must be a mapping")
    settings = {key: require(params, f"benchmark.{key}")
                for key in ("models", "sizes", "paths", "width", "warmup", "runs", "threads", "device")}
    settings["seed"] = require(params, "seed")
    for key, known in (("models", MODEL_NAMES), ("paths", PATHS)):
        names = settings[key]
        if not isinstance(names, list) or not names:
            raise ConfigError(f"benchmark.{key}", f"must be a non-empty list of {', '.join(known)}")
        for name in names:
            if name not in known:
                raise ConfigError(f"benchmark.{key}", f"unknown '{name}': choose from {', '.join(known)}")
    sizes = settings["sizes"]
    if not isinstance(sizes, list) or not sizes:
        raise ConfigError("benchmark.sizes", "must be a non-empty list of [height, width]")
    for size in sizes:
        if not (isinstance(size, list) and len(size) == 2 and all(_is_integer(v) and v > 0 for v in size)):
            raise ConfigError("benchmark.sizes", f"{size!r} is not [height, width] in positive whole pixels")
    width = settings["width"]
    if not isinstance(width, int | float) or isinstance(width, bool) or width <= 0:
        raise ConfigError("benchmark.width", f"must be a positive number, got {width!r}")
    if not _is_integer(settings["runs"]) or settings["runs"] < 1:
        raise ConfigError("benchmark.runs", f"must be a whole number >= 1, got {settings['runs']!r}")
    if not _is_integer(settings["warmup"]) or settings["warmup"] < 0:
        raise ConfigError("benchmark.warmup", f"must be a whole number >= 0, got {settings['warmup']!r}")
    threads = settings["threads"]
    if threads is not None and (not _is_integer(threads) or threads < 1):
        raise ConfigError("benchmark.threads", f"must be null (one per core) or a whole number >= 1, got {threads!r}")
    if not _is_integer(settings["seed"]):
        raise ConfigError("seed", f"must be a whole number, got {settings['seed']!r}")
    try:
        settings["device"] = select_device(settings["device"])
    except ValueError as error:
        raise ConfigError("benchmark.device", str(error)) from None
    return settings


def build_network(name: str, settings: dict, device: torch.device) -> torch.nn.Module:
    """Untrained, seeded, eval-mode network `name` at the benchmark's width, on `device`."""
    torch.manual_seed(settings["seed"])
    keywords = {"width": float(settings["width"])} if name in WIDTH_SCALED else {}
    network = build_model(name, NUM_CLASSES, **keywords)
    return randomise_batchnorm(network, settings["seed"]).eval().to(device)


def measure(settings: dict) -> list[dict]:
    """One record per model x size x path (Table B.1 / Table A.1 / Sec. V.B), in the config's order."""
    device, records = settings["device"], []
    for name in settings["models"]:
        network = build_network(name, settings, device)
        parameters = count_parameters(network)
        for height, width in settings["sizes"]:
            generator = torch.Generator().manual_seed(settings["seed"])
            example = torch.randn(1, 3, height, width, generator=generator).to(device)
            gflops = round(count_gflops(network, example), 3)
            for result in time_paths(network, example, settings["paths"], settings["runs"], settings["warmup"],
                                     device):
                records.append({"model": name, "size": f"{height}x{width}", **result, "gflops": gflops,
                                "params": parameters})
        del network
    return records


def format_table(records: list[dict]) -> str:
    lines = [f"{'model':<18} {'size':<8} {'path':<22} {'ms median':>10} {'fps':>8}"]
    lines += [f"{r['model']:<18} {r['size']:<8} {r['path']:<22} {r['ms_median']:>10.1f} {r['fps']:>8.2f}"
              for r in records]
    return "\n".join(lines)


def benchmark(params: dict, output: Path = OUTPUT) -> dict:
    """Time every configured network and write `output` (metrics/timing.json); returns what it wrote."""
    settings = read_settings(params)
    device = settings["device"]
    with torch_threads(settings["threads"] or default_threads()) as threads:
        print(f"benchmark: {len(settings['models'])} networks x {len(settings['sizes'])} sizes x "
              f"{len(settings['paths'])} paths, {settings['warmup']} warm-up + {settings['runs']} timed runs, "
              f"{device_name(device)}, {threads} threads", flush=True)
        records = measure(settings)
    timing = {"device": device_name(device), "threads": threads, "torch": torch.__version__,
              "warmup": settings["warmup"], "runs": settings["runs"], "width": settings["width"],
              "note": NOTE, "records": records}
    write_json(output, timing)
    print(format_table(records))
    folded = [r["max_abs_diff_vs_eager"] for r in records if "max_abs_diff_vs_eager" in r]
    if folded:
        print(f"benchmark: folded vs eager outputs differ by at most {max(folded):.2e}")
    print(f"benchmark: wrote {output}")
    return timing


if __name__ == "__main__":
    run_stage("benchmark", benchmark)
