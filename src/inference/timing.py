"""Inference timing of the study's networks (Table B.1, Table A.1, Sec. V.B): batch-1 forward passes
in eval mode under torch.inference_mode, warm-up runs, then the median, min and max of the timed runs
(CUDA synchronised), with the forward GFLOPs, the parameter count and the machine that measured them.

One implementation for the `benchmark` stage (stages/benchmark.py) and `python -m benchmarks.inference`.
Times depend on the machine and vary from run to run; nothing else here does."""

from __future__ import annotations

import contextlib
import copy
import os
import platform
import random
import statistics
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import torch
from torch import nn
from torch.utils.flop_counter import FlopCounterMode

from src.core.config.evaluation import TIMED_PATHS
from src.core.config.models import DEVICES
from src.models.fold import fold_batchnorm


def synchronise(device: torch.device) -> None:
    """Wait for queued CUDA kernels, so that a timer measures the work and not its launch."""
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def time_runs(function: Callable[[], object], runs: int, warmup: int,
              device: torch.device | None = None) -> list[float]:
    """Call `function()` `warmup` times untimed, then `runs` times timed: the milliseconds of each timed call."""
    return time_interleaved({"function": function}, runs, warmup, device)["function"]


def summarise_times(times: list[float]) -> dict:
    """Median, min and max in ms (2 decimals) and the frame rate of the median (Table B.1's ms and fps)."""
    median = statistics.median(times)
    return {"ms_median": round(median, 2), "ms_min": round(min(times), 2), "ms_max": round(max(times), 2),
            "fps": round(1e3 / median, 2)}


def count_gflops(model: nn.Module, example: torch.Tensor) -> float:
    """Forward GFLOPs (a multiply-add = 2 FLOPs) counted by PyTorch's FLOP counter (convolutions and
    matrix products; BN, activations and pooling are not counted)."""
    counter = FlopCounterMode(display=False)
    with counter, torch.inference_mode():
        model(example)
    return counter.get_total_flops() / 1e9


def count_parameters(model: nn.Module) -> int:
    return sum(parameter.numel() for parameter in model.parameters())


@torch.no_grad()
def randomise_batchnorm(model: nn.Module, seed: int) -> nn.Module:
    """Seeded, non-trivial BN statistics and affine parameters (in place), so that the folded vs eager
    comparison of Table A.1 really exercises the merge (untrained BNs are the identity). Time does not
    depend on these values."""
    generator = torch.Generator().manual_seed(seed)
    for module in model.modules():
        if isinstance(module, nn.BatchNorm2d):
            size = module.num_features
            module.running_mean.copy_(torch.rand(size, generator=generator) - 0.5)
            module.running_var.copy_(torch.rand(size, generator=generator) + 0.5)
            module.weight.copy_(torch.rand(size, generator=generator) + 0.5)
            module.bias.copy_(torch.rand(size, generator=generator) - 0.5)
    return model


def prepare_path(model: nn.Module, path: str) -> tuple[nn.Module, torch.memory_format]:
    """The network to time for `path` and its input's memory format; ValueError if unknown.

    eager: the network as trained; folded: every BN merged into its convolution (App. A, Table A.1);
    folded_channels_last: folded, with NHWC tensors (often faster for convolutions on a CPU)."""
    if path == "eager":   # a copy too: weights allocated alongside the other paths' (else it measures slower)
        return copy.deepcopy(model), torch.contiguous_format
    if path == "folded":
        return fold_batchnorm(model), torch.contiguous_format
    if path == "folded_channels_last":
        return fold_batchnorm(model).to(memory_format=torch.channels_last), torch.channels_last
    raise ValueError(f"unknown path '{path}': choose {', '.join(TIMED_PATHS)}")


def max_abs_difference(first: torch.Tensor | tuple, second: torch.Tensor | tuple) -> float:
    """Largest absolute difference between two outputs (tensors, or tuples of them: logits, roughness)."""
    first = first if isinstance(first, tuple) else (first,)
    second = second if isinstance(second, tuple) else (second,)
    return max(float((a.float() - b.float()).abs().max()) for a, b in zip(first, second, strict=True))


def time_interleaved(functions: dict[str, Callable[[], object]], runs: int, warmup: int,
                     device: torch.device | None = None) -> dict[str, list[float]]:
    """Warm each function up `warmup` times, then `runs` rounds that call each once, in an order shuffled
    each round (seeded: the same orders every run): the ms of every timed call, by name. Interleaving
    spreads a slow spell of the machine (another process, a clock change) over all of them, and the
    shuffle keeps any one from always following the same other (whose caches or threads it would
    inherit; rotating a fixed order would not), so the ratios between paths stay honest (Table A.1)."""
    device = device or torch.device("cpu")
    for function in functions.values():
        for _ in range(warmup):
            function()
    synchronise(device)
    names = list(functions)
    times: dict[str, list[float]] = {name: [] for name in names}
    order = random.Random(0)  # noqa: S311 (an order of calls, not a secret)
    for _ in range(runs):
        for name in order.sample(names, len(names)):
            started = time.perf_counter()
            functions[name]()
            synchronise(device)
            times[name].append((time.perf_counter() - started) * 1e3)
    return times


def speedup(times: list[float], baseline: list[float]) -> float:
    """The median over rounds of baseline / times (same-round pairs of time_interleaved): > 1 is faster."""
    return round(statistics.median(b / t for b, t in zip(baseline, times, strict=True)), 3)


def label_agreement(first: torch.Tensor | tuple, second: torch.Tensor | tuple) -> float:
    """Share of pixels whose class (argmax of the logits, the first output) is the same in both outputs:
    what a segmentation user sees of a numerical difference (SegNet's max-unpooling turns a near-tie in
    a pooling window into a moved value, a large but local difference)."""
    first = first[0] if isinstance(first, tuple) else first
    second = second[0] if isinstance(second, tuple) else second
    return round(float((first.argmax(dim=1) == second.argmax(dim=1)).float().mean()), 6)


def time_paths(model: nn.Module, example: torch.Tensor, paths: list[str], runs: int, warmup: int,
               device: torch.device) -> Iterator[dict]:
    """Time `model` (eval mode, already on `device`) on `example` for each path, interleaved
    (time_interleaved); yield, path by path, {"path", "ms_median", "ms_min", "ms_max", "fps"} and, for
    a path other than eager, "max_abs_diff_vs_eager" (its output against the eager network's on the
    same input) and, when eager is timed too, "speedup_vs_eager" (Table A.1's ratio)."""
    example = example.to(device)
    networks = {path: prepare_path(model, path) for path in paths}
    outputs: dict[str, object] = {}

    def forward(path: str) -> Callable[[], None]:
        network, memory_format = networks[path]
        network, x = network.to(device), example.contiguous(memory_format=memory_format)

        def call() -> None:
            outputs[path] = network(x)
        return call

    with torch.inference_mode():
        times = time_interleaved({path: forward(path) for path in paths}, runs, warmup, device)
        eager_output = outputs["eager"] if "eager" in outputs else model(example)
    for path in paths:
        result = {"path": path, **summarise_times(times[path])}
        if path != "eager":
            result["max_abs_diff_vs_eager"] = max_abs_difference(outputs[path], eager_output)
            if "eager" in times:
                result["speedup_vs_eager"] = speedup(times[path], times["eager"])
        yield result


def onnxruntime_session(path: str | Path, threads: int):
    """An ONNX Runtime CPU session set up for timing: all graph optimisations, `threads` intra-op threads,
    sequential, and no spinning: an idle thread pool that spins after a run would steal the cores from
    whatever is timed next (time_interleaved runs the paths in turn)."""
    import onnxruntime

    options = onnxruntime.SessionOptions()
    options.graph_optimization_level = onnxruntime.GraphOptimizationLevel.ORT_ENABLE_ALL
    options.intra_op_num_threads, options.inter_op_num_threads = threads, 1
    options.execution_mode = onnxruntime.ExecutionMode.ORT_SEQUENTIAL
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    options.log_severity_level = 3
    return onnxruntime.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])


def select_device(name: str) -> torch.device:
    """`cpu` or `cuda`; ValueError for another name or for cuda on a machine without a usable GPU."""
    if name not in DEVICES:
        raise ValueError(f"unknown device '{name}': choose {' or '.join(DEVICES)}")
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError("cuda was asked for, but torch.cuda.is_available() is False on this machine")
    return torch.device(name)


def default_threads() -> int:
    """One torch thread per core this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


@contextlib.contextmanager
def torch_threads(count: int) -> Iterator[int]:
    """torch's intra-op thread count set to `count` inside the block (restored after); yields the count set."""
    previous = torch.get_num_threads()
    torch.set_num_threads(count)
    try:
        yield torch.get_num_threads()
    finally:
        torch.set_num_threads(previous)


def cpu_name() -> str:
    """The CPU's model string (/proc/cpuinfo on Linux, else platform) and its core count."""
    model = ""
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace").splitlines():
            if line.lower().startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    model = model or platform.processor() or platform.machine() or "unknown"
    return f"{model} ({os.cpu_count()} cores)"


def device_name(device: torch.device) -> str:
    """What measured the times: the CUDA device's name, or the CPU's model string."""
    if device.type == "cuda":
        return torch.cuda.get_device_name(device)
    return cpu_name()


def reference_throughput(runs: int, device: torch.device) -> dict:
    """GFLOP/s of a 2048^3 fp32 GEMM and of one 3x3 conv, 256 -> 256 channels at 64x128: this machine's
    speed, so that the networks' times can be put in context."""
    a, b = torch.randn(2048, 2048, device=device), torch.randn(2048, 2048, device=device)
    gemm_ms = statistics.median(time_runs(lambda: a @ b, runs, 2, device))
    conv = nn.Conv2d(256, 256, 3, padding=1, bias=False).to(device).eval()
    x = torch.randn(1, 256, 64, 128, device=device)
    with torch.inference_mode():
        conv_ms = statistics.median(time_runs(lambda: conv(x), runs, 2, device))
    conv_flops = 2 * 256 * 256 * 9 * 64 * 128
    return {"gemm_gflops_per_s": round(2 * 2048**3 / gemm_ms / 1e6, 1),
            "conv3x3_gflops_per_s": round(conv_flops / conv_ms / 1e6, 1)}
