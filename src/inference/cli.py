"""Run the deployed model on an image, a folder of images or a video, the way the robot runs it on
its camera stream (thesis Sec. V-B/V-C): per frame the ROI in front of the wheels (the bottom
192x384 of a 256x512 frame, scaled for other sizes), the network at --size, the CoM policy.

    python -m src.inference INPUT --model models/deployed/model.pt [--out DIR] [--size 192x384]
        [--backend auto|pytorch|compiled|aot|onnx] [--jsonl-stdout] [--params params.yaml]

INPUT: an image file (.png .jpg .jpeg .bmp .tif .tiff .webp), a folder of them (sorted by name; other
entries are counted and reported), or a video file OpenCV can read. --model: models/deployed/model.pt
or model.onnx (the pair stage export_model writes); --backend picks which of the two runs (auto: the
file named; the ONNX graph takes its threshold and class count from summary.json beside it); compiled
runs model.pt through torch.compile, aot through AOTInductor (the fastest fp32 paths on a CPU; the first
frame of each size compiles).

Writes, under --out (default outputs/infer/<INPUT name>/, replaced as a whole on success, never left
half-written): per frame NNNNNN_labels.png (class overlay on the ROI, the report's colours) and
NNNNNN_roughness.png (heat map, magma, fixed scale 0..1 cm), frames.jsonl (one JSON line per frame)
and run.json (what ran on what). Stdout: one summary line; with --jsonl-stdout each frame's JSON line
as it is produced instead (the summary then goes to stderr). A progress bar goes to stderr when it is
a terminal. Bad input: one line `error: <path>: <what>` on stderr and exit code 1."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import statistics
import sys
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

from src.config import read_settings
from src.config.robot import PolicySettings
from src.errors import DataError, one_line_errors
from src.params import REPOSITORY_PARAMS
from src.sizes import parse_size

OUTPUT_ROOT = Path("outputs/infer")
VIDEO_RATE_RANGE_HZ = (1.0, 240.0)   # a container rate outside this is taken as unknown


def parser() -> argparse.ArgumentParser:
    from src.inference.backends import BACKENDS

    arguments = argparse.ArgumentParser(prog="python -m src.inference", description=__doc__.split("\n\n")[0],
                                        formatter_class=argparse.RawDescriptionHelpFormatter)
    arguments.add_argument("input", type=Path, help="an image, a folder of images, or a video file")
    arguments.add_argument("--model", type=Path, required=True, help="models/deployed/model.pt or model.onnx")
    arguments.add_argument("--out", type=Path, default=None, help="output folder (default outputs/infer/<INPUT name>)")
    arguments.add_argument("--size", type=parse_size, default=(192, 384), help="network input HEIGHTxWIDTH")
    arguments.add_argument("--backend", choices=BACKENDS, default="auto", help="auto: by the --model file's suffix")
    arguments.add_argument("--jsonl-stdout", action="store_true",
                           help="stream each frame's JSON line to stdout as it is made (frames.jsonl is "
                                "written either way); the summary line then goes to stderr")
    arguments.add_argument("--params", type=Path, default=REPOSITORY_PARAMS,
                           help="params.yaml, or any YAML file with a robot: section (the policy's settings)")
    return arguments


def default_out(source: Path) -> Path:
    return OUTPUT_ROOT / (source.resolve().stem or "input")


def check_out(out: Path) -> None:
    """--out is replaced as a whole: refuse a file, or a folder with content that src.inference did not write."""
    if out.exists() and not out.is_dir():
        raise DataError(out, "--out exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not (out / "frames.jsonl").is_file():
        raise DataError(out, "--out is a non-empty folder that src.inference did not write (no frames.jsonl), and it "
                             "would be replaced: choose another --out")


def missing_parents(out: Path) -> list[Path]:
    """The folders above --out that do not exist yet, deepest first."""
    return [parent for parent in out.absolute().parents if not parent.exists()]


@contextlib.contextmanager
def removed_if_failed(folders: list[Path]) -> Iterator[None]:
    """On an exception, remove `folders` (created for --out, deepest first) where they are empty."""
    try:
        yield
    except BaseException:
        for folder in folders:
            with contextlib.suppress(OSError):
                folder.rmdir()
        raise


def stream_settings(settings, source):
    """The policy's settings for this stream: a video's own frame rate sets how many frames the hold
    time (robot.hold_distance_m / robot.speed_m_s seconds) lasts; images use robot.frame_rate_hz."""
    low, high = VIDEO_RATE_RANGE_HZ
    if source.kind == "video" and source.frame_rate_hz and low <= source.frame_rate_hz <= high:
        return dataclasses.replace(settings, frame_rate_hz=float(source.frame_rate_hz))
    return settings


def run(args: argparse.Namespace) -> dict:
    """Everything but the argument parsing and the error lines; returns run.json's content."""
    from tqdm import tqdm

    from src.atomic import atomic_directory, write_json
    from src.data.images import write_png
    from src.inference.backends import open_backend
    from src.inference.overlays import ROUGHNESS_SCALE_MAX_CM, label_overlay, roughness_heatmap
    from src.inference.pipeline import Pipeline
    from src.inference.read_ahead import read_ahead
    from src.inference.sources import open_source, quiet_native_logs

    quiet_native_logs()
    settings = read_settings(PolicySettings, args.params, "robot", section=True)
    source = open_source(args.input)
    backend = open_backend(args.model, args.backend)
    settings = stream_settings(settings, source)
    out = args.out if args.out is not None else default_out(args.input)
    check_out(out)
    summary_stream = sys.stderr if args.jsonl_stdout else sys.stdout
    if source.skipped:
        shown = ", ".join(source.skipped[:5]) + (", ..." if len(source.skipped) > 5 else "")
        print(f"note: {source.path}: {len(source.skipped)} entr{'y' if len(source.skipped) == 1 else 'ies'} "
              f"not an image file, skipped: {shown}", file=sys.stderr)
    pipeline = Pipeline(backend, settings, args.size)
    totals, states = [], Counter()
    started = time.perf_counter()
    with removed_if_failed(missing_parents(out)), atomic_directory(out) as staging:
        with open(staging / "frames.jsonl", "w", encoding="utf-8") as lines, \
                tqdm(total=source.count, file=sys.stderr, unit="frame", desc=source.path.name,
                     disable=True if source.kind == "image" else None) as progress:
            for frame in read_ahead(source):      # decoding the next frame overlaps this one's network
                result = pipeline.process(frame)
                name = f"{frame.index:06d}"
                write_png(staging / f"{name}_labels.png", label_overlay(result.network_input, result.labels))
                write_png(staging / f"{name}_roughness.png", roughness_heatmap(result.roughness_cm))
                line = json.dumps(result.record, allow_nan=False)
                lines.write(line + "\n")
                if args.jsonl_stdout:
                    print(line, flush=True)
                totals.append(result.record["latency_ms"]["total"])
                states[result.record["decision"]["state"]] += 1
                progress.update()
        report = {
            "input": str(source.path), "kind": source.kind, "frames": len(totals),
            "container_frame_count": source.count if source.kind == "video" else None,
            "skipped": {"total": len(source.skipped), "names": source.skipped},
            "model": str(backend.path), "backend": backend.name, "network": backend.network,
            "confidence_threshold": backend.threshold, "size": list(args.size),
            "policy_frame_rate_hz": settings.frame_rate_hz, "hold_frames": settings.hold_frames,
            "roughness_heatmap": {"colour_map": "magma", "min_cm": 0.0, "max_cm": ROUGHNESS_SCALE_MAX_CM},
            "latency_ms_total_median": round(statistics.median(totals), 3),
            "states": dict(sorted(states.items())), "wall_s": round(time.perf_counter() - started, 3),
        }
        write_json(staging / "run.json", report)
    if source.kind == "video" and source.count is not None and source.count != len(totals):
        print(f"note: {source.path}: decoded {len(totals)} frames, the container announces {source.count} "
              "(truncated, or an estimate)", file=sys.stderr)
    median = report["latency_ms_total_median"]
    decided = ", ".join(f"{state} {count}" for state, count in report["states"].items())
    skipped = f"; {len(source.skipped)} non-image entries skipped" if source.skipped else ""
    print(f"infer: {len(totals)} frame(s) of {source.path} ({backend.name}, {backend.network}, "
          f"{args.size[0]}x{args.size[1]}) -> {out}: {median:.1f} ms/frame median read->decision "
          f"({1e3 / max(median, 1e-6):.1f} fps); states: {decided}{skipped}", file=summary_stream)
    return report


def main(argv: list[str] | None = None) -> None:
    args = parser().parse_args(argv)
    with one_line_errors():
        run(args)
