"""How each stage's cost grows with the data: wall time and peak memory at several release sizes.

    python -m benchmarks.scaling [--factors 1,4,16] [--study-sizes] [--stages synthesize,build_terrain,...]
        [--profile default] [--out reports/benchmarks/scaling.json]

For each factor f, the synthesizer writes releases of f times the profile's image and patch counts
(synthesize.ade20k.train_images / val_images, synthesize.opensurfaces.photos,
synthesize.geomat.*_per_class_and_scale, and terrain.selection.images), in a temporary folder, so the
repository's data/ is left alone. Then each stage runs as `dvc repro` runs it, one process per stage:
the data stages, one training epoch of each network (train_segmentation@segnet and @enet from
scratch, train_roughness@<optimizer>-<loss> on that SegNet) and evaluate, which scores every
network of the grid (the branch trained here stands in for the other five: evaluate's cost does
not depend on the weights). `--study-sizes` adds one run at factor 1 with the study's terrain size
(Sec. IV-A.1: 256x512) and photos to match.

The data stages run on $TSRE_WORKERS processes (default: every core; TSRE_WORKERS=1 gives the
serial times). Each record holds the stage's wall seconds and its peak resident memory (ru_maxrss of
the stage's process, and of its largest worker);
the summary gives each stage's log-log slope of time over the factors (1 = linear) and its peak
memory's spread (largest / smallest), the figures docs/performance.md projects from. Prints a
table and writes JSON."""

from __future__ import annotations

import contextlib
import io
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import torch
import yaml

from benchmarks.common import REPOSITORY, add_out_option, argument_parser, machine, one_line
from src.core.atomic import write_bytes
from src.core.config.training import LOSSES, OPTIMIZERS
from src.core.outputs import write_output
from src.data.parallel import worker_count
from src.models.weights import read_checkpoint
from src.params import compose_params
from src.report.hand_run_files import BENCHMARK_SCHEMAS

STAGES = ("synthesize", "build_terrain", "build_roughness", "train_segmentation@segnet", "train_segmentation@enet",
          "train_roughness", "evaluate")
# The stage in-process with the working folder's params.yaml, as `python -m stages.<name>` runs it, then
# the peak resident memory (ru_maxrss: KiB on Linux) of the process and of its largest worker on stderr.
STAGE_COMMAND = """
import resource, sys
from pathlib import Path
from src.core.stage import run_stage
from src.data.parallel import stop_workers
from stages.{module} import {factory}
try:
    run_stage({label!r}, {call}, Path("params.yaml"))
finally:
    stop_workers()
    print(f"peak_rss_kib={{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}}", file=sys.stderr)
    print(f"worker_peak_rss_kib={{resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss}}", file=sys.stderr)
"""
STUDY_SIZES = ["terrain.height=256", "terrain.width=512", "synthesize.ade20k.height=[384,512]",
               "synthesize.ade20k.width=[512,768]", "synthesize.opensurfaces.height=[384,512]",
               "synthesize.opensurfaces.width=[512,768]"]


def scaled_overrides(params: dict, factor: int) -> list[str]:
    """The Hydra overrides that make the profile's releases `factor` times as large, and one epoch
    of every training from scratch."""
    synthesize, terrain = params["synthesize"], params["terrain"]
    geomat = synthesize["geomat"]
    selected = terrain["selection"]["images"]
    return [f"synthesize.ade20k.train_images={synthesize['ade20k']['train_images'] * factor}",
            f"synthesize.ade20k.val_images={synthesize['ade20k']['val_images'] * factor}",
            f"synthesize.opensurfaces.photos={synthesize['opensurfaces']['photos'] * factor}",
            f"synthesize.geomat.train_per_class_and_scale={geomat['train_per_class_and_scale'] * factor}",
            f"synthesize.geomat.test_per_class_and_scale={geomat['test_per_class_and_scale'] * factor}",
            f"terrain.selection.images={'null' if selected is None else selected * factor}",
            "segmentation_training.epochs=1", "segmentation_training.pretrained.segnet=null",
            "segmentation_training.pretrained.enet=null", "roughness_training.epochs=1", "model=segnet",
            "roughness_training.network=segnet"]


def stage_command(stage: str, params: dict) -> str:
    """The in-process command of `stage` (train_segmentation@<network>, train_roughness: the selected
    optimizer x loss)."""
    name, _, network = stage.partition("@")
    if name == "train_segmentation":
        return STAGE_COMMAND.format(module=name, factory="make_stage", label=stage, call=f"make_stage({network!r})")
    if name == "train_roughness":
        optimizer, loss = params["optimizer"], params["loss"]
        return STAGE_COMMAND.format(module=name, factory="make_stage", label=f"{stage}@{optimizer}-{loss}",
                                    call=f"make_stage({optimizer!r}, {loss!r})")
    function = "stage" if name == "evaluate" else name        # the function each stage script hands run_stage
    return STAGE_COMMAND.format(module=name, factory=function, label=stage, call=function)


def run_stage_process(stage: str, params: dict, work: Path) -> dict:
    """One stage in its own process in `work`: wall seconds, peak resident MiB (of the process, and of
    its largest worker: src/data/parallel.py) and its summary line."""
    environment = {**os.environ, "PYTHONPATH": str(REPOSITORY)}
    started = time.perf_counter()
    result = subprocess.run([sys.executable, "-c", stage_command(stage, params)], cwd=work, env=environment,
                            capture_output=True, text=True, check=False)
    seconds = time.perf_counter() - started
    if result.returncode != 0:
        raise SystemExit(f"{stage} failed in {work}:\n{result.stdout[-2000:]}\n{result.stderr[-4000:]}")
    peaks = dict(line.split("=") for line in result.stderr.splitlines() if "peak_rss_kib=" in line)
    name = stage.partition("@")[0]
    summary = next((line for line in result.stdout.splitlines() if line.startswith(f"{name}: wrote")), "")
    return {"stage": stage, "seconds": round(seconds, 2), "peak_rss_mib": round(int(peaks["peak_rss_kib"]) / 1024, 1),
            "worker_peak_rss_mib": round(int(peaks["worker_peak_rss_kib"]) / 1024, 1), "summary": summary}


def fill_roughness_grid(work: Path, params: dict) -> None:
    """models/rough/<optimizer>-<loss>/model.pt for every grid entry evaluate reads, from the one
    trained here, each with its own optimizer and loss in the metadata."""
    trained = work / "models" / "rough" / f"{params['optimizer']}-{params['loss']}" / "model.pt"
    weights = read_checkpoint(trained)
    for optimizer in OPTIMIZERS:
        for loss in LOSSES:
            target = work / "models" / "rough" / f"{optimizer}-{loss}" / "model.pt"
            if target != trained:
                buffer = io.BytesIO()
                torch.save({**weights, "optimizer": optimizer, "loss": loss}, buffer)
                write_bytes(target, buffer.getvalue())


@contextlib.contextmanager
def stage_workspace(overrides: list[str]) -> Iterator[tuple[Path, dict]]:
    """A temporary folder to run stages in, with params.yaml composed from `overrides` (the
    repository's data/ is left alone); yields the folder and those params."""
    with tempfile.TemporaryDirectory(prefix="tsre-stages-") as folder:
        work = Path(folder)
        text = compose_params(overrides)
        (work / "params.yaml").write_text(text, encoding="utf-8")
        (work / "conf").symlink_to(REPOSITORY / "conf")
        yield work, yaml.safe_load(text)


def measure(label: str, overrides: list[str], factor: int, stages: tuple[str, ...]) -> list[dict]:
    """Every stage of `stages` on releases composed from `overrides`, in a temporary folder."""
    records = []
    with stage_workspace(overrides) as (work, params):
        for stage in stages:
            if stage == "evaluate":
                fill_roughness_grid(work, params)
            record = {"run": label, "factor": factor, **run_stage_process(stage, params, work)}
            print(f"{label:<8} {factor:>3}x {stage:<28} {record['seconds']:>8.1f} s {record['peak_rss_mib']:>8.1f} MiB",
                  flush=True)
            records.append(record)
    return records


def log_log_slope(factors: list[float], seconds: list[float]) -> float | None:
    """The least-squares slope of log(seconds) over log(factor): 1 is linear, 2 quadratic; None with
    fewer than two factors."""
    if len(set(factors)) < 2:
        return None
    x, y = [math.log(f) for f in factors], [math.log(max(s, 1e-3)) for s in seconds]
    mean_x, mean_y = sum(x) / len(x), sum(y) / len(y)
    return round(sum((a - mean_x) * (b - mean_y) for a, b in zip(x, y, strict=True))
                 / sum((a - mean_x) ** 2 for a in x), 3)


def summarise(records: list[dict]) -> list[dict]:
    """Per stage over the factors of the scaled runs: the time slope and the peak memory's spread."""
    scaled = [record for record in records if record["run"] == "scaled"]
    rows = []
    for stage in dict.fromkeys(record["stage"] for record in scaled):
        mine = sorted((record for record in scaled if record["stage"] == stage), key=lambda r: r["factor"])
        factors, seconds = [record["factor"] for record in mine], [record["seconds"] for record in mine]
        memory = [record["peak_rss_mib"] for record in mine]
        workers = [record["worker_peak_rss_mib"] for record in mine]
        rows.append({"stage": stage, "factors": factors, "seconds": seconds,
                     "time_slope": log_log_slope(factors, seconds),
                     "peak_rss_mib": memory, "memory_spread": round(max(memory) / min(memory), 3),
                     "worker_peak_rss_mib": workers})
    return rows


def main(argv: list[str] | None = None) -> dict:
    parser = argument_parser("scaling", __doc__)
    parser.add_argument("--factors", default="1,4,16", help="release sizes, as multiples of the profile's")
    parser.add_argument("--stages", default=",".join(STAGES))
    parser.add_argument("--profile", default="default")
    parser.add_argument("--study-sizes", action="store_true", help="also one run at the study's image sizes")
    add_out_option(parser, "scaling")
    args = parser.parse_args(argv)
    factors = [int(factor) for factor in args.factors.split(",")]
    stages = tuple(args.stages.split(","))
    if unknown := [stage for stage in stages if stage not in STAGES]:
        parser.error(f"unknown stage(s) {', '.join(unknown)}: choose from {', '.join(STAGES)}")
    base = [f"profile={args.profile}"]
    profile = yaml.safe_load(compose_params(base))
    started = time.perf_counter()
    records = [record for factor in factors
               for record in measure("scaled", base + scaled_overrides(profile, factor), factor, stages)]
    if args.study_sizes:
        records += measure("study", base + scaled_overrides(profile, 1) + STUDY_SIZES, 1, stages)
    report = {"command": " ".join(["python -m benchmarks.scaling", *(argv if argv is not None else sys.argv[1:])]),
              "profile": args.profile, **machine(torch.get_num_threads()), "cpus": os.cpu_count(),
              "workers": worker_count(),
              "wall_s": round(time.perf_counter() - started, 1), "records": records, "summary": summarise(records)}
    print(f"\n{'stage':<28} {'slope':>6} {'memory spread':>14}")
    for row in report["summary"]:
        slope = "-" if row["time_slope"] is None else f"{row['time_slope']:.2f}"
        print(f"{row['stage']:<28} {slope:>6} {row['memory_spread']:>14.2f}")
    write_output(args.out, BENCHMARK_SCHEMAS["scaling"], report)
    print(f"wrote {args.out}")
    return report


if __name__ == "__main__":
    with one_line("scaling"):
        main()
