"""Real time (Sec. V-B): frames per second of the robot's whole path against its camera's 30 fps.

    python -m benchmarks.realtime [--networks segnet_roughness,enet_roughness] [--paths eager,folded,compiled,aot,onnx]
        [--reading ahead,inline] [--size 192x384] [--frame 256x512] [--runs 600] [--max-seconds 120]
        [--warmup 5] [--threads N] [--out FILE]
docs/performance.md, "What each benchmark measures and records", has the details.
"""

from __future__ import annotations

import argparse
import os
import platform
import random
import tempfile
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import torch

from benchmarks.common import add_out_option, add_threads_option, argument_parser, error_line, one_line
from src.core.config import load_params
from src.core.config.models import WITH_ROUGHNESS, base_network
from src.core.config.robot import PolicySettings
from src.core.outputs import write_output
from src.core.terrain_classes import NUM_TERRAIN_CLASSES
from src.deploy.export import export_onnx
from src.inference.backends import AheadOfTimeBackend, CompiledBackend, OnnxBackend, PyTorchBackend
from src.inference.pipeline import Pipeline
from src.inference.read_ahead import read_ahead
from src.inference.sources import open_video
from src.inference.timing import device_name, randomise_batchnorm, summarise_times
from src.models import build_model
from src.models.fold import fold_batchnorm
from src.report.hand_run_files import BENCHMARK_SCHEMAS
from src.sizes import ROBOT_INPUT, parse_size, size_text

PATHS = ("eager", "folded", "compiled", "aot", "onnx")
READINGS = ("ahead", "inline")
STAGES = ("read", "wait", "network", "policy")
CAMERA_FPS = 30.0            # Kinect v1 on CENTAURO (Sec. V-B)
CAMERA_PERIOD_MS = 1e3 / CAMERA_FPS


def write_video(path: Path, count: int, frame: tuple[int, int], seed: int = 0) -> Path:
    """`count` smooth random RGB frames as an MJPG .avi at the camera's rate."""
    rng = np.random.default_rng(seed)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), CAMERA_FPS, frame[::-1])
    if not writer.isOpened():
        raise SystemExit(f"OpenCV cannot write an MJPG video to {path}")
    for _ in range(count):
        writer.write(cv2.GaussianBlur(rng.integers(0, 256, (*frame, 3), dtype=np.uint8), (9, 9), 3))
    writer.release()
    return path


def backend_for(model: torch.nn.Module, network: str, path: str, size: tuple[int, int], threads: int,
                scratch: Path):
    metadata = {"network": base_network(network), "num_classes": NUM_TERRAIN_CLASSES,
                "confidence_threshold": load_params().inference.confidence_threshold}
    if path in ("eager", "folded"):
        return PyTorchBackend(model, metadata, fold=path == "folded")
    if path == "compiled":
        return CompiledBackend(model, metadata)
    if path == "aot":
        return AheadOfTimeBackend(model, metadata)
    graph = export_onnx(fold_batchnorm(model), scratch / f"{network}.onnx", *size, dynamic=True)
    return OnnxBackend(graph, threads, metadata)


def percentile(values: list[float], share: float) -> float:
    """The `share` quantile of `values` (numpy's linear interpolation), in ms to 2 decimals."""
    return round(float(np.percentile(values, share * 100)), 2)


class TimedPath:
    """One network x path x reading over its own pass of the video: frames timed one at a time, from
    asking for the frame to the policy's decision, until --runs frames or --max-seconds."""

    def __init__(self, record: dict, backend, settings: PolicySettings, video: Path, size: tuple[int, int]):
        self.record, self.pipeline = record, Pipeline(backend, settings, size)
        source = open_video(video)
        self.frames = iter(read_ahead(source) if record["reading"] == "ahead" else source)
        self.latencies: list[dict] = []
        self.totals: list[float] = []
        self.elapsed_ms = 0.0

    def step(self, timed: bool = True) -> None:
        started = time.perf_counter()
        latency = self.pipeline.process(next(self.frames)).record["latency_ms"]
        if timed:
            self.totals.append((time.perf_counter() - started) * 1e3)
            self.latencies.append(latency)
            self.elapsed_ms += self.totals[-1]

    def close(self) -> None:
        self.frames.close()

    def summary(self) -> dict:
        """The frames' times per stage and in total, and how the total compares with the camera."""
        stages = {stage: summarise_times([entry[stage] for entry in self.latencies]) for stage in STAGES}
        total = {**summarise_times(self.totals), "ms_p99": percentile(self.totals, 0.99)}
        fps = total["fps"]
        return {"frames": len(self.totals), "stages": stages, "total": total, "camera_fps": CAMERA_FPS,
                "share_of_camera_rate": round(fps / CAMERA_FPS, 3),
                "speedup_needed_for_camera_rate": round(max(1.0, CAMERA_FPS / fps), 2),
                "p99_within_camera_period": total["ms_p99"] <= CAMERA_PERIOD_MS}


def time_paths(paths: list[TimedPath], runs: int, warmup: int, max_seconds: float) -> None:
    """Warm each path up (its first frame compiles), then rounds that time one frame of every path
    still running, in an order shuffled each round (seeded): a slow spell of the machine lands on all
    paths alike, and no path always follows the same other (whose threads or caches it would inherit).
    A path stops after `runs` frames or once its timed frames took `max_seconds`; one that fails is given
    its error and dropped."""
    def guarded(path: TimedPath, timed: bool) -> bool:
        try:
            path.step(timed)
            return True
        except Exception as error:  # report a path that stops working and go on with the others
            path.record["error"] = error_line(error)
            return False

    running = [path for path in paths if all(guarded(path, timed=False) for _ in range(warmup))]
    order = random.Random(0)
    for _ in range(runs):
        if not running:
            break
        for path in order.sample(running, len(running)):
            if not guarded(path, timed=True) or path.elapsed_ms > max_seconds * 1e3:
                running.remove(path)


def measure(args: argparse.Namespace, settings: PolicySettings, log: Callable[[str], None] = print) -> dict:
    size, frame = args.size, args.frame
    records = []
    header = (f"{'network':<18} {'path':<8} {'reading':<7} {'frames':>6} {'read':>6} {'wait':>6} {'network':>8} "
              f"{'policy':>6} {'total ms':>8} {'p99':>7} {'max':>7} {'fps':>6}  vs 30 fps")
    log(header)
    log("-" * len(header))
    with tempfile.TemporaryDirectory(prefix="realtime-") as scratch:
        scratch = Path(scratch)
        video = write_video(scratch / "camera.avi", args.warmup + args.runs + 1, frame)
        for network in args.networks.split(","):
            torch.manual_seed(0)
            model = randomise_batchnorm(build_model(network, NUM_TERRAIN_CLASSES), seed=0).eval()
            timed: list[TimedPath] = []
            network_records = []
            for path in args.paths.split(","):
                for reading in args.reading.split(","):
                    record = {"network": network, "path": path, "reading": reading}
                    network_records.append(record)
                    try:
                        backend = backend_for(model, network, path, size, args.threads, scratch)
                        timed.append(TimedPath(record, backend, settings, video, size))
                    except Exception as error:  # a path that cannot be built is reported, the others run
                        record["error"] = error_line(error)
            try:
                with torch.inference_mode():
                    time_paths(timed, args.runs, args.warmup, args.max_seconds)
            finally:
                for path in timed:
                    path.close()
            for path in timed:
                if "error" not in path.record:
                    path.record.update(path.summary())
            for record in network_records:
                log_record(record, log)
            records.extend(network_records)
    return {"records": records, "size": list(size), "frame": list(frame), "runs": args.runs, "warmup": args.warmup,
            "max_seconds": args.max_seconds}


def log_record(record: dict, log: Callable[[str], None]) -> None:
    """Print a record's row (or its error)."""
    network, path, reading = record["network"], record["path"], record["reading"]
    if "error" in record:
        log(f"{network:<18} {path:<8} {reading:<7} failed: {record['error']}")
        return
    total, fps, stages = record["total"], record["total"]["fps"], record["stages"]
    log(f"{network:<18} {path:<8} {reading:<7} {record['frames']:>6} {stages['read']['ms_median']:>6.1f} "
        f"{stages['wait']['ms_median']:>6.1f} {stages['network']['ms_median']:>8.1f} "
        f"{stages['policy']['ms_median']:>6.1f} {total['ms_median']:>8.1f} {total['ms_p99']:>7.1f} "
        f"{total['ms_max']:>7.1f} {fps:>6.2f}  "
        + ("meets it" if fps >= CAMERA_FPS else
           f"{record['share_of_camera_rate']:.0%} of it, {record['speedup_needed_for_camera_rate']:.1f}x short")
        + ("" if record["p99_within_camera_period"] else f"; p99 over {CAMERA_PERIOD_MS:.1f} ms"))


def main(argv: list[str] | None = None) -> dict:
    parser = argument_parser("realtime", __doc__)
    parser.add_argument("--networks", default=",".join(WITH_ROUGHNESS))
    parser.add_argument("--paths", default=",".join(PATHS))
    parser.add_argument("--size", type=parse_size, default=size_text(ROBOT_INPUT),
                        help="network input HEIGHTxWIDTH (the robot's ROI)")
    parser.add_argument("--frame", type=parse_size, default="256x512", help="camera frame HEIGHTxWIDTH in the video")
    parser.add_argument("--reading", default="ahead",
                        help="ahead (the reader thread src.inference uses), inline, or both: ahead,inline")
    parser.add_argument("--runs", type=int, default=600, help="frames timed per path (the p99 needs hundreds)")
    parser.add_argument("--max-seconds", type=float, default=120.0,
                        help="stop timing a path once its frames took this long (a slow network times fewer)")
    parser.add_argument("--warmup", type=int, default=5)
    add_threads_option(parser)
    add_out_option(parser, "realtime")
    args = parser.parse_args(argv)
    unknown = [name for name in args.networks.split(",") if name not in WITH_ROUGHNESS]
    unknown += [name for name in args.paths.split(",") if name not in PATHS]
    unknown += [name for name in args.reading.split(",") if name not in READINGS]
    if unknown:
        raise SystemExit(f"unknown network, path or reading '{unknown[0]}': networks {', '.join(WITH_ROUGHNESS)}; "
                         f"paths {', '.join(PATHS)}; readings {', '.join(READINGS)}")
    if args.runs < 1 or args.warmup < 0 or args.threads < 1 or args.max_seconds <= 0:
        raise SystemExit("--runs and --threads must be >= 1, --warmup >= 0, --max-seconds > 0")
    import onnxruntime

    with one_line("realtime"):
        settings = load_params().robot
        if settings.roughness_threshold_cm is None:     # random weights have no calibrated threshold; the
            settings = replace(settings, roughness_threshold_cm=settings.roughness_cut_cm)   # value costs no time
        previous_torch, previous_cv = torch.get_num_threads(), cv2.getNumThreads()
        torch.set_num_threads(args.threads)
        cv2.setNumThreads(args.threads)
        load_before = os.getloadavg()
        try:
            result = measure(args, settings)
        finally:
            torch.set_num_threads(previous_torch)
            cv2.setNumThreads(previous_cv)
        result.update({
            "device": device_name(torch.device("cpu")),
            "threads": {"torch": args.threads, "onnxruntime_intra_op": args.threads, "opencv": args.threads},
            "load_average_1min": {"before": round(load_before[0], 2), "after": round(os.getloadavg()[0], 2)},
            "versions": {"python": platform.python_version(), "torch": torch.__version__,
                         "onnxruntime": onnxruntime.__version__, "opencv": cv2.__version__},
            "note": "full path per frame: video read + decode, ROI crop + resize, network + confidence rule, "
                    "observe + CoMPolicy.step (src.inference.pipeline); untrained full-width networks; "
                    "times vary from run to run and machine to machine",
        })
        write_output(args.out, BENCHMARK_SCHEMAS["realtime"], result)
    print(f"wrote {args.out} ({result['device']}, {args.threads} threads, load average "
          f"{result['load_average_1min']['before']} -> {result['load_average_1min']['after']})")
    return result


if __name__ == "__main__":
    main()
