"""Run the deployed model on an image, a folder of images or a video, as the robot does (Sec. V-B/V-C).

    python -m src.inference INPUT --model models/deployed/model.pt [--out DIR] [--force] [--size 192x384]
        [--backend auto|pytorch|compiled|aot|onnx] [--jsonl-stdout] [--params params.yaml]
        [--allow-drops] [--max-pixels N] [--debug]
docs/robot.md, "Running the model on images and video", has the details.
"""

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

from src.core.config import read_settings
from src.core.config.robot import PolicySettings
from src.core.errors import ArgumentParser, DataError, add_debug_flag, one_line_errors, printable
from src.data.images import MAX_PIXELS
from src.params import REPOSITORY_PARAMS
from src.sizes import ROBOT_INPUT, network_size

COMMAND = "src.inference"
OUTPUT_ROOT = Path("outputs/infer")
VIDEO_RATE_RANGE_HZ = (1.0, 240.0)   # a container rate outside this is taken as unknown


def parser() -> argparse.ArgumentParser:
    from src.inference.backends import BACKENDS

    arguments = ArgumentParser(prog="python -m src.inference", description=__doc__.split("\n\n")[0],
                               formatter_class=argparse.RawDescriptionHelpFormatter)
    arguments.add_argument("input", type=Path, help="an image, a folder of images, or a video file")
    arguments.add_argument("--model", type=Path, required=True, help="models/deployed/model.pt or model.onnx")
    arguments.add_argument("--out", type=Path, default=None, help="output folder (default outputs/infer/<INPUT name>)")
    arguments.add_argument("--force", action="store_true",
                           help="write into an --out that holds other files too (only this command's own are replaced)")
    arguments.add_argument("--size", type=network_size, default=ROBOT_INPUT, help="network input HEIGHTxWIDTH")
    arguments.add_argument("--backend", choices=BACKENDS, default="auto", help="auto: by the --model file's suffix")
    arguments.add_argument("--jsonl-stdout", action="store_true",
                           help="stream each frame's JSON line to stdout as it is made (frames.jsonl is "
                                "written either way); the summary line then goes to stderr")
    arguments.add_argument("--params", type=Path, default=REPOSITORY_PARAMS,
                           help="params.yaml, or any YAML file with a robot: section (the policy's settings)")
    arguments.add_argument("--allow-drops", action="store_true",
                           help="exit 0 even when frames were dropped (images that cannot be used, video frames that "
                                "do not decode); run.json lists them either way")
    arguments.add_argument("--max-pixels", type=int, default=MAX_PIXELS,
                           help=f"refuse images whose header declares more pixels (default {MAX_PIXELS})")
    add_debug_flag(arguments)
    return arguments


def default_out(source: Path) -> Path:
    return OUTPUT_ROOT / (source.resolve().stem or "input")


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


def dropped_frames(source) -> list[dict]:
    """run.json's list of the frames that did not reach the network: failed ones, then missing ones."""
    listed = [{"source": name, "problem": problem} for name, problem in source.failed]
    if source.missing:
        listed.append({"source": None, "problem": f"{source.missing} frame(s) the container announces never came"})
    return listed


def run(args: argparse.Namespace) -> dict:
    """Everything but the argument parsing and the error lines; returns run.json's content."""
    from tqdm import tqdm

    from src.core.atomic import write_json
    from src.core.owned_folder import check_replaceable, owned_folder
    from src.data.images import write_png
    from src.inference.backends import open_backend
    from src.inference.overlays import ROUGHNESS_SCALE_MAX_CM, label_overlay, roughness_heatmap
    from src.inference.pipeline import Pipeline
    from src.inference.read_ahead import read_ahead
    from src.inference.sources import open_source, quiet_native_logs
    from src.robot.policy import with_threshold

    quiet_native_logs()
    settings = read_settings(PolicySettings, args.params, "robot", section=True)
    out = args.out if args.out is not None else default_out(args.input)
    check_replaceable(out, COMMAND, "--force", args.force)
    source = open_source(args.input, args.max_pixels)
    backend = open_backend(args.model, args.backend)
    settings, roughness_threshold = with_threshold(settings, backend.metadata, str(backend.path))
    settings = stream_settings(settings, source)
    summary_stream = sys.stderr if args.jsonl_stdout else sys.stdout
    if source.skipped:
        shown = ", ".join(source.skipped[:5]) + (", ..." if len(source.skipped) > 5 else "")
        print(printable(f"note: {source.path}: {len(source.skipped)} entr{'y' if len(source.skipped) == 1 else 'ies'} "
                        f"not an image file, skipped: {shown}"), file=sys.stderr)
    pipeline = Pipeline(backend, settings, args.size)
    totals, states = [], Counter()
    started = time.perf_counter()
    with removed_if_failed(missing_parents(out)), owned_folder(out, COMMAND, "--force", args.force) as staging:
        with open(staging / "frames.jsonl", "w", encoding="utf-8") as lines, \
                tqdm(total=source.count, file=sys.stderr, unit="frame", desc=printable(source.path.name),
                     disable=True if source.kind == "image" else None) as progress:
            for frame in read_ahead(source):      # decoding the next frame overlaps this one's network
                try:
                    result = pipeline.process(frame)
                except DataError as error:
                    if source.kind == "image":
                        raise
                    source.failed.append((frame.source, error.problem))
                    continue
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
        if not totals:
            raise DataError(source.path, f"no frame reached the network ({source.dropped} dropped, the first: "
                                         f"{source.failed[0][1] if source.failed else 'none decoded'})")
        report = {
            "input": str(source.path), "kind": source.kind, "frames": len(totals),
            "container_frame_count": source.count if source.kind == "video" else None,
            "skipped": {"total": len(source.skipped), "names": source.skipped},
            "dropped": {"total": source.dropped, "frames": dropped_frames(source)},
            "model": str(backend.path), "backend": backend.name, "network": backend.network,
            "confidence_threshold": backend.threshold, "size": list(args.size),
            "roughness_threshold": {key: roughness_threshold[key] for key in ("cm", "source")},
            "policy_frame_rate_hz": settings.frame_rate_hz, "hold_frames": settings.hold_frames,
            "roughness_heatmap": {"colour_map": "magma", "min_cm": 0.0, "max_cm": ROUGHNESS_SCALE_MAX_CM},
            "latency_ms_total_median": round(statistics.median(totals), 3),
            "states": dict(sorted(states.items())), "wall_s": round(time.perf_counter() - started, 3),
        }
        write_json(staging / "run.json", report)
    median = report["latency_ms_total_median"]
    decided = ", ".join(f"{state} {count}" for state, count in report["states"].items())
    skipped = f"; {len(source.skipped)} non-image entries skipped" if source.skipped else ""
    dropped = f"; {source.dropped} frame(s) dropped (run.json lists them)" if source.dropped else ""
    print(printable(f"infer: {len(totals)} frame(s) of {source.path} ({backend.name}, {backend.network}, "
                    f"{args.size[0]}x{args.size[1]}) -> {out}: {median:.1f} ms/frame median read->decision "
                    f"({1e3 / max(median, 1e-6):.1f} fps); states: {decided}{skipped}{dropped}"), file=summary_stream)
    if source.dropped and not args.allow_drops:
        first = source.failed[0] if source.failed else (None, "frames the container announces never came")
        where = f"frame {first[0]}: " if first[0] is not None else ""
        raise DataError(source.path, f"{source.dropped} of {source.dropped + len(totals)} frames dropped ({where}"
                                     f"{first[1]}); the others are in {out}; --allow-drops accepts this")
    return report


def main(argv: list[str] | None = None) -> None:
    arguments = parser()
    args = arguments.parse_args(argv)
    if args.max_pixels < 1:
        arguments.error(f"--max-pixels must be positive, got {args.max_pixels}")
    with one_line_errors():
        run(args)
