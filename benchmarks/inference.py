"""Inference time of the study's networks (Table B.1, Table A.1, Sec. V.B), measured side by side.

    python benchmarks/inference.py [--models segnet,enet,fcn8s,segnet_roughness,enet_roughness]
        [--sizes 256x512,192x384] [--paths eager,folded,folded_channels_last] [--runs 10] [--warmup 3]
        [--threads N] [--device cpu|cuda] [--out reports/benchmarks/inference.json]

Batch 1, eval mode, torch.inference_mode; warm-up runs, then the median, min and max of the timed
runs (CUDA synchronised). Untrained weights with the study's width (1.0) and 6 terrain classes:
time does not depend on the weights. One record per model x size x path, plus a "reference"
record with this run's fp32 GEMM and 3x3-conv throughput, so the numbers can be put in context."""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import torch
from torch.utils.flop_counter import FlopCounterMode

REPOSITORY = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPOSITORY))

from src.atomic import write_json  # noqa: E402
from src.models import MODEL_NAMES, build_model, fold_batchnorm  # noqa: E402

NUM_CLASSES = 6


def synchronise(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def time_runs(function, runs: int, warmup: int, device: torch.device) -> list[float]:
    """Milliseconds of each timed call of `function()`."""
    for _ in range(warmup):
        function()
    synchronise(device)
    times = []
    for _ in range(runs):
        started = time.perf_counter()
        function()
        synchronise(device)
        times.append((time.perf_counter() - started) * 1e3)
    return times


def gflops(model: torch.nn.Module, example: torch.Tensor) -> float:
    """Forward GFLOPs (multiply-add = 2 FLOPs) counted by PyTorch's FLOP counter."""
    counter = FlopCounterMode(display=False)
    with counter, torch.inference_mode():
        model(example)
    return counter.get_total_flops() / 1e9


def prepare(model: torch.nn.Module, path: str) -> tuple[torch.nn.Module, torch.memory_format]:
    if path == "eager":
        return model, torch.contiguous_format
    if path == "folded":
        return fold_batchnorm(model), torch.contiguous_format
    if path == "folded_channels_last":
        return fold_batchnorm(model).to(memory_format=torch.channels_last), torch.channels_last
    raise SystemExit(f"unknown path '{path}': choose eager, folded, folded_channels_last")


def reference_throughput(runs: int, device: torch.device) -> dict:
    """GFLOP/s of a 2048^3 fp32 GEMM and of one 3x3 conv, 256 -> 256 channels at 64x128."""
    a, b = torch.randn(2048, 2048, device=device), torch.randn(2048, 2048, device=device)
    gemm_ms = statistics.median(time_runs(lambda: a @ b, runs, 2, device))
    conv = torch.nn.Conv2d(256, 256, 3, padding=1, bias=False).to(device).eval()
    x = torch.randn(1, 256, 64, 128, device=device)
    with torch.inference_mode():
        conv_ms = statistics.median(time_runs(lambda: conv(x), runs, 2, device))
    conv_flops = 2 * 256 * 256 * 9 * 64 * 128
    return {"gemm_gflops_per_s": round(2 * 2048**3 / gemm_ms / 1e6, 1),
            "conv3x3_gflops_per_s": round(conv_flops / conv_ms / 1e6, 1)}


def device_name(device: torch.device) -> str:
    if device.type == "cuda":
        return torch.cuda.get_device_name(device)
    return f"{platform.processor() or platform.machine()} CPU ({os.cpu_count()} cores)"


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
    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    common = {"threads": torch.get_num_threads(), "device": device_name(device), "torch": torch.__version__}
    records = [{"model": "reference", **reference_throughput(args.runs, device), **common}]
    print(f"{'model':<18} {'size':<8} {'path':<22} {'ms median':>10} {'min':>8} {'max':>8} {'fps':>7} {'GFLOPs':>8}")
    for name in args.models.split(","):
        base = build_model(name, NUM_CLASSES).eval()
        for size in args.sizes.split(","):
            height, width = (int(v) for v in size.split("x"))
            example = torch.randn(1, 3, height, width)
            flops = gflops(base, example)
            for path in args.paths.split(","):
                model, memory_format = prepare(base, path)
                model = model.to(device)
                x = example.to(device).contiguous(memory_format=memory_format)
                with torch.inference_mode():
                    times = time_runs(lambda: model(x), args.runs, args.warmup, device)  # noqa: B023
                median = statistics.median(times)
                record = {"model": name, "size": size, "path": path, "ms_median": round(median, 2),
                          "ms_min": round(min(times), 2), "ms_max": round(max(times), 2),
                          "fps": round(1e3 / median, 2), "gflops": round(flops, 2),
                          "parameters": sum(p.numel() for p in base.parameters()), **common}
                records.append(record)
                print(f"{name:<18} {size:<8} {path:<22} {median:>10.1f} {min(times):>8.1f} {max(times):>8.1f} "
                      f"{record['fps']:>7.2f} {flops:>8.1f}", flush=True)
    write_json(args.out, records)
    print(f"wrote {args.out} ({common['device']}, {common['threads']} threads, torch {common['torch']})")
    return records


if __name__ == "__main__":
    main()
