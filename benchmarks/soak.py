"""Memory over a long run of `python -m src.inference` on a video (Sec. V-B): resident set growth after warm-up.

    python -m benchmarks.soak [--model models/deployed/model.pt] [--network enet] [--backend compiled]
        [--frames 10000] [--warmup-frames 500] [--sample-every 100] [--frame 256x512] [--size 192x384] [--threads N]
docs/performance.md, "What each benchmark measures and records", has the details.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from benchmarks.common import REPOSITORY, add_out_option, add_threads_option, argument_parser, machine, one_line
from benchmarks.realtime import write_video
from src.core.config import load_params
from src.core.config.models import TRAINED_NETWORKS
from src.core.errors import DataError
from src.core.outputs import write_output
from src.deploy.deployed import build_deployed, deployed_metadata, save_deployed
from src.inference.backends import BACKENDS
from src.inference.timing import randomise_batchnorm
from src.report.hand_run_files import BENCHMARK_SCHEMAS
from src.sizes import ROBOT_INPUT, parse_size, size_text

TARGET_GROWTH_MB = 5.0


def resident_mb(pid: int) -> float:
    """VmRSS of process `pid` in MB (1e6 bytes), from /proc (Linux)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024 / 1e6
    raise RuntimeError(f"/proc/{pid}/status has no VmRSS line")


def untrained_model(network: str, path: Path) -> Path:
    """A deployed model.pt of the untrained full-width `network` with the roughness branch. Untrained
    weights have nothing to calibrate a roughness threshold on: it carries the study's 0.3 cm (the value
    does not change what memory the path holds)."""
    params = load_params()
    settings = params.models.of(network)
    if "width" in settings:
        settings["width"] = 1.0                       # the study's width
    stand_in = {"rule": "none: untrained weights, the study's value", "threshold_cm": params.robot.roughness_cut_cm}
    metadata = {**deployed_metadata(params), "network": network, "model_settings": settings,
                "roughness_threshold": stand_in}
    torch.manual_seed(0)
    save_deployed(path, randomise_batchnorm(build_deployed(metadata), seed=0).eval(), metadata)
    return path


def slope_per_thousand(samples: list[list[float]]) -> float:
    """MB per 1000 frames of the least-squares line through (frame, MB) `samples` (0 for < 2 samples)."""
    if len(samples) < 2:
        return 0.0
    frames, megabytes = np.array(samples, dtype=np.float64).T
    return float(np.polyfit(frames, megabytes, 1)[0] * 1000)


def soak(command: list[str], threads: int, warmup_frames: int, sample_every: int) -> dict:
    """Run `command` (src.inference with --jsonl-stdout) on `threads` threads, sampling its RSS; raise
    if it fails."""
    started = time.perf_counter()
    samples: list[list[float]] = []              # [frames done, MB], as the JSON holds them
    frames = 0
    with tempfile.TemporaryFile("w+", encoding="utf-8") as errors:
        child = subprocess.Popen(command, cwd=REPOSITORY, stdout=subprocess.PIPE, stderr=errors, text=True,
                                 env={**os.environ, "OMP_NUM_THREADS": str(threads)})
        for _ in child.stdout:
            frames += 1
            if frames % sample_every == 0 or frames == warmup_frames:
                samples.append([frames, round(resident_mb(child.pid), 2)])
                if frames % (sample_every * 10) == 0:
                    print(f"  frame {frames}: {samples[-1][1]:.1f} MB", flush=True)
        if child.wait() != 0:
            errors.seek(0)
            last = errors.read().strip().splitlines()[-1:] or ["no message"]
            raise RuntimeError(f"src.inference exited {child.returncode}: {last[0]}")
    after = [sample for sample in samples if sample[0] >= warmup_frames]
    if not after:
        raise ValueError(f"--warmup-frames {warmup_frames} leaves no sample of the {frames} frames to judge")
    growth = round(after[-1][1] - after[0][1], 2)
    return {"frames": frames, "rss_mb": samples, "rss_after_warmup_mb": after[0][1], "rss_last_mb": after[-1][1],
            "rss_max_mb": max(mb for _, mb in samples), "growth_mb": growth,
            "slope_mb_per_1000_frames": round(slope_per_thousand(after), 3), "target_growth_mb": TARGET_GROWTH_MB,
            "within_target": growth <= TARGET_GROWTH_MB, "wall_s": round(time.perf_counter() - started, 1)}


def main(argv: list[str] | None = None) -> dict:
    parser = argument_parser("soak", __doc__)
    parser.add_argument("--model", type=Path, default=None, help="a deployed model.pt or model.onnx")
    parser.add_argument("--network", choices=TRAINED_NETWORKS, default="enet",
                        help="without --model: the untrained network to run")
    parser.add_argument("--backend", choices=BACKENDS, default="compiled")
    parser.add_argument("--frames", type=int, default=10_000)
    parser.add_argument("--warmup-frames", type=int, default=500)
    parser.add_argument("--sample-every", type=int, default=100)
    parser.add_argument("--frame", type=parse_size, default="256x512", help="the video's frame HEIGHTxWIDTH")
    parser.add_argument("--size", type=parse_size, default=size_text(ROBOT_INPUT),
                        help="the network's input HEIGHTxWIDTH")
    add_threads_option(parser)
    add_out_option(parser, "soak")
    args = parser.parse_args(argv)
    if min(args.frames, args.sample_every, args.threads) < 1 or not 0 <= args.warmup_frames < args.frames:
        raise SystemExit("--frames, --sample-every and --threads must be >= 1, 0 <= --warmup-frames < --frames")
    if not Path("/proc/self/status").is_file():
        raise SystemExit("benchmarks.soak reads the child's memory from /proc: Linux only")
    with one_line("soak"), tempfile.TemporaryDirectory(prefix="tsre-soak-") as scratch:
        scratch = Path(scratch)
        if args.model is not None and not args.model.is_file():
            raise DataError(args.model, "no such model file")
        model = args.model or untrained_model(args.network, scratch / "model.pt")
        video = write_video(scratch / "camera.avi", args.frames, args.frame)
        command = [sys.executable, "-m", "src.inference", str(video), "--model", str(model), "--backend",
                   args.backend, "--size", f"{args.size[0]}x{args.size[1]}", "--jsonl-stdout",
                   "--out", str(scratch / "out")]
        print(f"soak: {args.frames} frames of {args.frame[0]}x{args.frame[1]} through {model} ({args.backend})")
        result = {"command": "python -m src.inference VIDEO --model MODEL --backend "
                             f"{args.backend} --size {args.size[0]}x{args.size[1]} --jsonl-stdout --out OUT",
                  "model": str(args.model) if args.model else f"untrained {args.network} + roughness branch",
                  "backend": args.backend, "frame": list(args.frame), "size": list(args.size),
                  "warmup_frames": args.warmup_frames, "sample_every": args.sample_every,
                  **soak(command, args.threads, args.warmup_frames, args.sample_every), **machine(args.threads)}
    write_output(args.out, BENCHMARK_SCHEMAS["soak"], result)
    print(f"soak: {result['frames']} frames, RSS {result['rss_after_warmup_mb']:.1f} MB after the warm-up -> "
          f"{result['rss_last_mb']:.1f} MB ({result['growth_mb']:+.1f} MB, {result['slope_mb_per_1000_frames']:+.2f} "
          f"MB per 1000 frames; target <= {TARGET_GROWTH_MB:g} MB: {'met' if result['within_target'] else 'missed'})"
          f"; wrote {args.out}")
    return result


if __name__ == "__main__":
    main()
