"""Inference time of the study's networks (Table B.1, Table A.1, Sec. V-B), measured side by side.

    python -m benchmarks.inference [--models ...] [--sizes 256x512,192x384] [--paths eager,folded,...] [--runs 10]
        [--warmup 3] [--threads N] [--device cpu|cuda] [--compile-timeout 300] [--reference LABEL FILE] [--out FILE]

docs/performance.md, "What each benchmark measures and records", has the paths and the JSON fields.
"""

from __future__ import annotations

import argparse
import contextlib
import signal
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import torch

from benchmarks.common import (
    add_out_option,
    add_threads_option,
    argument_parser,
    error_line,
    machine,
    parse_sizes,
)
from src.core.config.evaluation import TIMED_PATHS
from src.core.config.models import MODEL_NAMES
from src.core.outputs import write_output
from src.core.terrain_classes import NUM_TERRAIN_CLASSES
from src.deploy.quantize import METHOD as QUANTIZATION_METHOD
from src.deploy.quantize import quantize_int8
from src.inference.compiled import AheadOfTimeNetwork, CompiledNetwork
from src.inference.timing import (
    count_gflops,
    count_parameters,
    label_agreement,
    max_abs_difference,
    onnxruntime_session,
    prepare_path,
    randomise_batchnorm,
    reference_throughput,
    select_device,
    speedup,
    summarise_times,
    time_interleaved,
    torch_threads,
)
from src.inference.winograd import NARROW_CHANNELS, WIDE_CHANNELS, WinogradConv2d
from src.models import build_model
from src.models.fold import fold_batchnorm
from src.report.hand_run_files import BENCHMARK_SCHEMAS
from src.sizes import ROBOT_INPUT, size_text

COMPILED_PATHS = ("compiled", "compiled_winograd", "aot_compiled")
PATHS = (*TIMED_PATHS, *COMPILED_PATHS, "onnxruntime", "onnxruntime_int8")
ONNX_PATHS = ("onnxruntime", "onnxruntime_int8")
REFERENCE = "peer"                 # the --reference network among a case's interleaved functions (no path's name)
CALIBRATION_INPUTS = 4
INT8_ACCURACY = ("untrained weights here (calibrated on random inputs): the val mIoU loss of int8 on the trained "
                 "networks is measured by `python -m benchmarks.quantization` (reports/benchmarks/quantization.json)")


class CompileTimeout(Exception):
    """torch.compile's first call ran past the allowed time."""


def parser() -> argparse.ArgumentParser:
    arguments = argument_parser("inference", __doc__)
    arguments.add_argument("--models", default=",".join(MODEL_NAMES))
    arguments.add_argument("--sizes", default=f"256x512,{size_text(ROBOT_INPUT)}")
    arguments.add_argument("--paths", default=",".join(PATHS))
    arguments.add_argument("--runs", type=int, default=10)
    arguments.add_argument("--warmup", type=int, default=3)
    add_threads_option(arguments)
    arguments.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    arguments.add_argument(
        "--compile-timeout",
        type=float,
        default=300.0,
        help="seconds torch.compile's first call may take before a compiled path is skipped",
    )
    arguments.add_argument("--reference", nargs=2, metavar=("LABEL", "FILE"),
                        help="a peer's network to time alongside: a Python file defining class ENet(num_classes) "
                             "(FILE:CLASS for another class), e.g. public-enet PyTorch-ENet/models/enet.py")
    add_out_option(arguments, "inference")
    return arguments


def main(argv: list[str] | None = None) -> list[dict]:
    args = parser().parse_args(argv)
    unknown = [path for path in args.paths.split(",") if path not in PATHS]
    if unknown:
        raise SystemExit(f"unknown path '{unknown[0]}': choose {', '.join(PATHS)}")
    parse_sizes(args.sizes)
    try:
        device = select_device(args.device)
    except ValueError as error:
        raise SystemExit(str(error)) from None
    reference = None if args.reference is None else (args.reference[0], load_reference(args.reference[1]))
    with torch_threads(args.threads) as threads:
        records = measure(args, device, machine(threads, device), reference)
    write_output(args.out, BENCHMARK_SCHEMAS["inference"], records)
    common = records[0]
    print(f"wrote {args.out} ({common['device']}, {common['threads']} threads, torch {common['torch']})")
    return records


def load_reference(spec: str) -> Callable[[int], torch.nn.Module]:
    """The network class of --reference's FILE[:CLASS] (default class ENet), imported from that file;
    a missing file, a file that does not import, or no such class end the run with one line."""
    import importlib.util

    file, _, name = spec.partition(":")
    name, path = name or "ENet", Path(file)
    if not path.is_file():
        raise SystemExit(f"error: {path}: --reference: no such file")
    module_spec = importlib.util.spec_from_file_location(f"tsre_reference_{path.stem}", path)
    module = importlib.util.module_from_spec(module_spec)
    try:
        module_spec.loader.exec_module(module)
    except Exception as error:  # the user's file: any error it raises is reported, in one line
        raise SystemExit(f"error: {path}: --reference: importing it failed ({error_line(error)})") from None
    network = getattr(module, name, None)
    if not (isinstance(network, type) and issubclass(network, torch.nn.Module)):
        raise SystemExit(f"error: {path}: --reference: defines no torch.nn.Module class {name} (FILE:CLASS names one)")
    return network


@contextlib.contextmanager
def deadline(seconds: float) -> Iterator[None]:
    """Raise CompileTimeout in the block after `seconds` (SIGALRM; main thread on POSIX only, else no limit)."""
    usable = seconds > 0 and hasattr(signal, "setitimer") and _in_main_thread()
    if not usable:
        yield
        return

    def expire(signum, frame):  # noqa: ARG001
        raise CompileTimeout(f"torch.compile took longer than {seconds:g} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _in_main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def prepare(
    base: torch.nn.Module, path: str, example: torch.Tensor, threads: int, workdir: Path, compile_timeout: float
) -> tuple[Callable[[], object], dict]:
    """A no-argument forward for `path` (returning the output as a tensor or tuple of tensors) and the
    path's extra fields; raises on failure (the caller turns that into a "skipped" record)."""
    extra: dict = {}
    if path in TIMED_PATHS:
        network, memory_format = prepare_path(base, path)
        x = example.contiguous(memory_format=memory_format)
        return (lambda: network(x)), extra
    if path in COMPILED_PATHS:
        network = (AheadOfTimeNetwork(base) if path == "aot_compiled" else
                   CompiledNetwork(base, winograd="wide" if path == "compiled_winograd" else "none"))
        if path == "compiled_winograd" and not any(isinstance(m, WinogradConv2d) for m in network.modules()):
            raise ValueError("no convolution wide enough for Winograd (src.inference.winograd.pays_off): it would "
                             "be the compiled path")
        started = time.perf_counter()
        with deadline(compile_timeout), torch.inference_mode():
            network(example)  # compiles
        extra["compile_s"] = round(time.perf_counter() - started, 1)
        extra["compiler"] = (f"{'AOTInductor' if path == 'aot_compiled' else 'inductor'}, freezing, channels_last "
                             "(src/inference/compiled.py)")
        if path == "compiled_winograd":
            extra["winograd"] = (f"F(2x2, 3x3) for 3x3 convolutions with >= {WIDE_CHANNELS} channels on one side "
                                 f"and >= {NARROW_CHANNELS} on the other")
        return (lambda: network(example)), extra
    if path in ONNX_PATHS:
        if example.device.type != "cpu":
            raise RuntimeError("the onnxruntime paths run on the CPU only")
        from src.deploy.export import INPUT_NAME, export_onnx

        fp32 = workdir / "folded.onnx"
        if not fp32.exists():
            export_onnx(fold_batchnorm(base), fp32, example.shape[2], example.shape[3])
        graph = fp32
        if path == "onnxruntime_int8":
            started = time.perf_counter()
            generator = torch.Generator().manual_seed(0)
            calibration = [torch.randn(example.shape, generator=generator).numpy() for _ in range(CALIBRATION_INPUTS)]
            graph = quantize_int8(fp32, workdir / "folded_int8.onnx", calibration)
            extra.update(
                {
                    "quantization": QUANTIZATION_METHOD,
                    "calibration_inputs": CALIBRATION_INPUTS,
                    "quantize_s": round(time.perf_counter() - started, 1),
                    "accuracy": INT8_ACCURACY,
                }
            )
        session = onnxruntime_session(graph, threads)
        feed = {INPUT_NAME: example.cpu().numpy()}

        def forward() -> tuple[torch.Tensor, ...]:
            return tuple(torch.from_numpy(output) for output in session.run(None, feed))

        extra["onnxruntime"] = __import__("onnxruntime").__version__
        return forward, extra
    raise ValueError(f"unknown path '{path}': choose {', '.join(PATHS)}")


def measure_case(base: torch.nn.Module, example: torch.Tensor, args: argparse.Namespace, device: torch.device,
                 threads: int, reference: torch.nn.Module | None = None) -> tuple[list[dict], list[float] | None]:
    """One record body per path for one network and input: the paths that could be prepared are timed
    interleaved (src.inference.timing.time_interleaved), with max_abs_diff_vs_eager and speedup_vs_eager (and
    speedup_vs_reference with a `reference` network timed eager in the same rounds, whose times come second); a
    path that fails to prepare or run is {"path", "skipped": reason}."""
    forwards, extras, skipped = {}, {}, {}
    outputs: dict[str, object] = {}
    if reference is not None:
        forwards[REFERENCE] = lambda: reference(example)
    with tempfile.TemporaryDirectory(prefix="tsre-bench-") as workdir:
        for path in args.paths.split(","):
            try:
                forward, extras[path] = prepare(base, path, example, threads, Path(workdir), args.compile_timeout)
                with torch.inference_mode():
                    outputs[path] = forward()       # a path that cannot run fails here, before timing
            except Exception as error:  # recorded, not fatal
                skipped[path] = error_line(error, 300)
                continue
            forwards[path] = _keeping(forward, outputs, path)
        with torch.inference_mode():
            times = time_interleaved(forwards, args.runs, args.warmup, device)
            eager_output = outputs["eager"] if "eager" in outputs else base(example)   # its last timed output
    torch._dynamo.reset()
    results = []
    for path in args.paths.split(","):
        if path in skipped:
            results.append({"path": path, "skipped": skipped[path]})
            continue
        result = {"path": path, **summarise_times(times[path]), **extras[path]}
        if path != "eager":
            result["max_abs_diff_vs_eager"] = max_abs_difference(outputs[path], eager_output)
            result["label_agreement_vs_eager"] = label_agreement(outputs[path], eager_output)
            if "eager" in times:
                result["speedup_vs_eager"] = speedup(times[path], times["eager"])
        if reference is not None:
            result["speedup_vs_reference"] = speedup(times[path], times[REFERENCE])
        results.append(result)
    return results, times.get(REFERENCE)


def _keeping(forward: Callable[[], object], outputs: dict, path: str) -> Callable[[], None]:
    """`forward`, storing its latest output in outputs[path] (compared with eager's after timing)."""
    def call() -> None:
        outputs[path] = forward()
    return call


def measure(args: argparse.Namespace, device: torch.device, common: dict,
            reference: tuple[str, Callable[[int], torch.nn.Module]] | None = None) -> list[dict]:
    records = [{"model": "reference", **reference_throughput(args.runs, device), **common}]
    peer = None
    if reference is not None:
        torch.manual_seed(0)
        peer = randomise_batchnorm(reference[1](NUM_TERRAIN_CLASSES).eval(), seed=0).to(device)
    print(
        f"{'model':<18} {'size':<8} {'path':<22} {'ms median':>10} {'min':>8} {'max':>8} {'fps':>7} {'GFLOPs':>8}"
        f" {'max|diff|':>9} {'speedup':>7}"
    )
    for name in args.models.split(","):
        base = randomise_batchnorm(build_model(name, NUM_TERRAIN_CLASSES).eval(), seed=0).to(device)
        for size, shape in zip(args.sizes.split(","), parse_sizes(args.sizes), strict=True):
            example = torch.randn(1, 3, *shape, generator=torch.Generator().manual_seed(1)).to(device)
            flops = count_gflops(base, example)
            results, peer_times = measure_case(base, example, args, device, common["threads"], peer)
            for result in results:
                records.append({"model": name, "size": size, **result, "gflops": round(flops, 2),
                                "params": count_parameters(base), **common})
                print_row(name, size, result, flops)
            if peer is not None:
                label, peer_flops = reference[0], count_gflops(peer, example)
                result = {"path": "eager", **summarise_times(peer_times), "reference_file": args.reference[1],
                          "timed_with": name}
                records.append({"model": label, "size": size, **result, "gflops": round(peer_flops, 2),
                                "params": count_parameters(peer), **common})
                print_row(label, size, result, peer_flops)
    return records


def print_row(name: str, size: str, result: dict, flops: float) -> None:
    if "skipped" in result:
        print(f"{name:<18} {size:<8} {result['path']:<22} skipped: {result['skipped']}", flush=True)
        return
    diff, ratio = result.get("max_abs_diff_vs_eager"), result.get("speedup_vs_eager")
    print(
        f"{name:<18} {size:<8} {result['path']:<22} {result['ms_median']:>10.1f} {result['ms_min']:>8.1f} "
        f"{result['ms_max']:>8.1f} {result['fps']:>7.2f} {flops:>8.1f} {'' if diff is None else f'{diff:9.1e}'}"
        f" {'' if ratio is None else f'{ratio:7.2f}x'}",
        flush=True,
    )


if __name__ == "__main__":
    main()
