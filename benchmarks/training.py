"""Training steps split into their parts: data loading should stay under 10 % of a training step.

    python -m benchmarks.training [--profile default] [--trainings segnet,enet,roughness] [--steps 20]
        [--warmup 2] [--threads N] [--data data] [--models models] [--out FILE] [override ...]

docs/performance.md, "What each benchmark measures and records", has the details.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Iterator
from pathlib import Path

import torch
import yaml
from torch import nn

from benchmarks.common import REPOSITORY, add_out_option, argument_parser, one_line
from src.core import paths
from src.core.config import Params, as_params
from src.core.config.models import TRAINED_NETWORKS
from src.core.outputs import write_output
from src.inference.timing import device_name, synchronise, torch_threads
from src.models.trained import require_file, segmentation_weights
from src.params import compose_params
from src.report.hand_run_files import BENCHMARK_SCHEMAS
from src.train import distributed
from src.train.loop import Run, Task, epoch_loader
from src.train.roughness import RoughnessTask
from src.train.segmentation import SegmentationTask

TRAININGS = (*TRAINED_NETWORKS, "roughness")
PARTS = ("data", "to_device", "forward_loss", "backward", "optimizer")
TARGET = 0.10                # data loading's largest share of a training step


def main(argv: list[str] | None = None) -> dict:
    parser = argument_parser("training", __doc__)
    parser.add_argument("--profile", default="default")
    parser.add_argument("--trainings", default=",".join(TRAININGS))
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--threads", type=int, help="torch threads (default: torch's own, as the stages run)")
    parser.add_argument("--data", type=Path, default=REPOSITORY / paths.TERRAIN.parent,
                        help="holds terrain/ and roughness/")
    parser.add_argument("--models", type=Path, default=REPOSITORY / paths.MODELS, help="holds seg/<network>/model.pt")
    add_out_option(parser, "training")
    parser.add_argument("overrides", nargs="*", help="params overrides, e.g. device=cuda")
    args = parser.parse_args(argv)
    trainings = args.trainings.split(",")
    unknown = [name for name in trainings if name not in TRAININGS]
    if unknown:
        raise SystemExit(f"unknown training '{unknown[0]}': choose {', '.join(TRAININGS)}")
    if args.steps < 1 or args.warmup < 0:
        raise SystemExit("--steps must be >= 1 and --warmup >= 0")
    with one_line("training"):
        params = as_params(yaml.safe_load(compose_params([f"profile={args.profile}", *args.overrides])))
        with torch_threads(args.threads or torch.get_num_threads()) as threads:
            records = [measure(name, params, args) for name in trainings]
        report = {"profile": args.profile, "overrides": args.overrides, "device": records[0]["device"],
                  "threads": threads, "torch": torch.__version__, "steps": args.steps, "warmup": args.warmup,
                  "load_average": [round(load, 2) for load in os.getloadavg()], "target": TARGET,
                  "meets_target": all(r["meets_target"] for r in records), "records": records}
        print_table(report)
        write_output(args.out, BENCHMARK_SCHEMAS["training"], report)
    print(f"wrote {args.out}")
    return report


def build(name: str, params: Params, args: argparse.Namespace) -> tuple[Task, dict]:
    """The task of training `name`, as its stage builds it, and what identifies it.
    Checkpoint paths are the stages'; nothing is written to them here."""
    if name in TRAINED_NETWORKS:
        terrain = args.data / paths.TERRAIN.name
        require_file(terrain / "stats.json", "build_terrain")
        checkpoint = paths.training_checkpoint(paths.segmentation_model(name))
        return SegmentationTask(name, params, terrain, checkpoint), {"stage": f"train_segmentation@{name}"}
    roughness, network = args.data / paths.ROUGHNESS.name, params.roughness_training.network
    optimizer, loss = params.optimizer, params.loss
    weights = segmentation_weights(args.models, network)
    require_file(roughness / "stats.json", "build_roughness")
    require_file(weights, f"train_segmentation@{network}")
    checkpoint = paths.training_checkpoint(paths.roughness_model(optimizer, loss))
    return (RoughnessTask(optimizer, loss, params, roughness, weights, checkpoint),
            {"stage": f"train_roughness@{optimizer}-{loss}", "network": network})


def batches(run: Run) -> Iterator[list[torch.Tensor]]:
    """The run's training batches, epoch after epoch, each epoch's loader built as train_epochs does."""
    epoch = 0
    while True:
        yield from epoch_loader(run, epoch)
        epoch += 1


class Laps:
    """Seconds per part, added up over steps; lap(part) charges the time since the last lap to `part`."""

    def __init__(self, device: torch.device):
        self.device, self.seconds, self.last = device, dict.fromkeys(PARTS, 0.0), time.perf_counter()

    def lap(self, part: str) -> None:
        synchronise(self.device)
        now = time.perf_counter()
        self.seconds[part] += now - self.last
        self.last = now


def step(task: Task, trained: nn.Module, source: Iterator, laps: Laps) -> int:
    """One optimizer step of train_epochs, part by part; returns the batch's sample count."""
    run = task.run
    batch = next(source)
    laps.lap("data")
    run.optimizer.zero_grad(set_to_none=True)
    laps.lap("optimizer")
    batch = [tensor.to(run.device, non_blocking=True) for tensor in batch]
    laps.lap("to_device")
    loss = task.batch_loss(trained, batch)
    laps.lap("forward_loss")
    loss.backward()
    laps.lap("backward")
    if run.clip_grad_norm:
        nn.utils.clip_grad_norm_(run.trained.parameters(), run.clip_grad_norm)
    run.optimizer.step()
    loss.item()
    laps.lap("optimizer")
    return len(batch[0])


def measure(name: str, params: Params, args: argparse.Namespace) -> dict:
    task, identity = build(name, params, args)
    run = task.run
    run.model.to(run.device)
    run.model.train()
    trained = distributed.wrap(run.trained, run.device)
    source = batches(run)
    warmup = max(args.warmup, len(epoch_loader(run, 0))) if name == "roughness" else args.warmup
    for _ in range(warmup):
        step(task, trained, source, Laps(run.device))
    laps = Laps(run.device)
    samples = sum(step(task, trained, source, laps) for _ in range(args.steps))
    total = sum(laps.seconds.values())
    loader = epoch_loader(run, 0)
    height, width = run.train_set[0][0].shape[1:]
    share = laps.seconds["data"] / total
    return {"training": name, **identity, "device": device_name(run.device), "warmup_steps": warmup,
            "batch_size": run.batch_size,
            "num_workers": loader.num_workers, "pin_memory": loader.pin_memory, "input_size": f"{height}x{width}",
            "samples": samples, "ms_per_step": round(1e3 * total / args.steps, 3),
            "parts": {part: {"ms": round(1e3 * seconds / args.steps, 3), "share": round(seconds / total, 4)}
                      for part, seconds in laps.seconds.items()},
            "samples_per_s": round(samples / total, 2), "data_loading_share": round(share, 4), "target": TARGET,
            "meets_target": bool(share < TARGET)}


def print_table(report: dict) -> None:
    print(f"profile {report['profile']}, {report['device']}, {report['threads']} threads, torch {report['torch']}, "
          f"{report['steps']} steps after {report['warmup']} warm-up, load average {report['load_average'][0]}")
    print(f"{'training':<10} {'batch':>5} {'input':>8} {'workers':>7} {'ms/step':>8}"
          + "".join(f" {part:>18}" for part in PARTS) + f" {'samples/s':>9} {'data share':>10}")
    for record in report["records"]:
        parts = "".join(f" {p['ms']:>9.1f} ({100 * p['share']:>4.1f} %)" for p in record["parts"].values())
        verdict = "ok" if record["meets_target"] else f">= {100 * TARGET:.0f} %"
        print(f"{record['training']:<10} {record['batch_size']:>5} {record['input_size']:>8} "
              f"{record['num_workers']:>7} {record['ms_per_step']:>8.1f}{parts} {record['samples_per_s']:>9.1f} "
              f"{100 * record['data_loading_share']:>8.1f} % {verdict}")


if __name__ == "__main__":
    main()
