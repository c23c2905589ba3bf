"""Inference time of the study's networks (Table B.1, Table A.1, Sec. V.B), measured side by side.

    python benchmarks/inference.py [--models segnet,enet,fcn8s,segnet_roughness,enet_roughness]
        [--sizes 256x512,192x384] [--paths eager,folded,folded_channels_last] [--runs 10] [--warmup 3]
        [--threads N] [--device cpu|cuda] [--out reports/benchmarks/inference.json]

Batch 1, eval mode, torch.inference_mode; warm-up runs, then the median, min and max of the timed
runs (CUDA synchronised). Untrained weights with the study's width (1.0) and 6 terrain classes:
time does not depend on the weights. One record per model x size x path, plus a "reference"
record with this run's fp32 GEMM and 3x3-conv throughput, so the numbers can be put in context.
The measuring code is src/timing.py, shared with the `benchmark` stage (metrics/timing.json)."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import torch

REPOSITORY = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPOSITORY))

from src.atomic import write_json  # noqa: E402
from src.models import MODEL_NAMES, build_model  # noqa: E402
from src.timing import (  # noqa: E402
    PATHS,
    count_gflops,
    count_parameters,
    device_name,
    reference_throughput,
    select_device,
    time_paths,
    torch_threads,
)

NUM_CLASSES = 6


def parse_size(text: str) -> tuple[int, int]:
    try:
        height, width = (int(value) for value in text.split("x"))
    except ValueError:
        raise SystemExit(f"bad size '{text}': write HEIGHTxWIDTH, e.g. 256x512") from None
    return height, width


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", default=",".join(MODEL_NAMES))
    parser.add_argument("--sizes", default="256x512,192x384")
    parser.add_argument("--paths", default="eager,folded,folded_channels_last")
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--threads", type=int, default=os.cpu_count())
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--out", type=Path, default=REPOSITORY / "reports" / "benchmarks" / "inference.json")
    args = parser.parse_args(argv)
    unknown = [path for path in args.paths.split(",") if path not in PATHS]
    if unknown:
        raise SystemExit(f"unknown path '{unknown[0]}': choose {', '.join(PATHS)}")
    try:
        device = select_device(args.device)
    except ValueError as error:
        raise SystemExit(str(error)) from None
    with torch_threads(args.threads) as threads:
        records = measure(args, device, {"threads": threads, "device": device_name(device),
                                         "torch": torch.__version__})
    write_json(args.out, records)
    common = records[0]
    print(f"wrote {args.out} ({common['device']}, {common['threads']} threads, torch {common['torch']})")
    return records


def measure(args: argparse.Namespace, device: torch.device, common: dict) -> list[dict]:
    records = [{"model": "reference", **reference_throughput(args.runs, device), **common}]
    print(f"{'model':<18} {'size':<8} {'path':<22} {'ms median':>10} {'min':>8} {'max':>8} {'fps':>7} {'GFLOPs':>8}")
    for name in args.models.split(","):
        base = build_model(name, NUM_CLASSES).eval().to(device)
        for size in args.sizes.split(","):
            example = torch.randn(1, 3, *parse_size(size), device=device)
            flops = count_gflops(base, example)
            for result in time_paths(base, example, args.paths.split(","), args.runs, args.warmup, device):
                result.pop("max_abs_diff_vs_eager", None)
                record = {"model": name, "size": size, **result, "gflops": round(flops, 2),
                          "params": count_parameters(base), **common}
                records.append(record)
                print(f"{name:<18} {size:<8} {result['path']:<22} {result['ms_median']:>10.1f} "
                      f"{result['ms_min']:>8.1f} {result['ms_max']:>8.1f} {result['fps']:>7.2f} {flops:>8.1f}",
                      flush=True)
    return records


if __name__ == "__main__":
    main()
