"""What int8 costs in accuracy and gains in time on the trained segmentation networks (kept at <= 1 mIoU point lost).

    python -m benchmarks.quantization [--models segnet,enet] [--calibration 16] [--runs 10] [--warmup 2]
        [--threads N] [--params params.yaml] [--terrain data/terrain] [--models-dir models] [--out FILE]

docs/performance.md, "What each benchmark measures and records" and "int8 on the trained networks", has the details.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
import torch
from torch import nn

from benchmarks.common import add_out_option, add_threads_option, argument_parser, machine, one_line
from src.core import paths
from src.core.config import PARAMS_FILE, Params, load_params
from src.core.config.models import TRAINED_NETWORKS
from src.core.outputs import write_output
from src.data.datasets import TerrainSegmentationDataset
from src.deploy.export import INPUT_NAME, export_onnx
from src.deploy.quantize import METHOD, quantize_int8
from src.evaluation.metrics import segmentation_scores
from src.evaluation.predictions import MODES, segmentation_confusions
from src.inference.timing import (
    onnxruntime_session,
    speedup,
    summarise_times,
    time_interleaved,
    torch_threads,
)
from src.models.fold import fold_batchnorm
from src.models.trained import load_segmentation, require_file, segmentation_weights
from src.report.hand_run_files import BENCHMARK_SCHEMAS

MAX_LOSS_POINTS = 1.0           # an int8 path is kept only where val mIoU drops by <= 1 point
VARIANTS = ("eager", "onnxruntime", "onnxruntime_int8", "onnxruntime_int8_edges_fp32")
INT8_VARIANTS = {"onnxruntime_int8": "int8_mean_iou_loss_points",
                 "onnxruntime_int8_edges_fp32": "int8_edges_fp32_mean_iou_loss_points"}
CEILING_LAYER = (512, 512, 32, 64)        # in, out channels, height, width
INT8_INSTRUCTIONS = ("avx512_vnni", "avx_vnni", "amx_int8")


class OnnxNetwork(nn.Module):
    """An ONNX Runtime session behind a module's call, so the evaluate stage's passes can score it."""

    def __init__(self, path: Path, threads: int):
        super().__init__()
        self.session = onnxruntime_session(path, threads)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        (logits, *_) = self.session.run(None, {INPUT_NAME: images.numpy()})
        return torch.from_numpy(logits)


def calibration_batches(train: TerrainSegmentationDataset, count: int) -> list[np.ndarray]:
    """The first `count` train images (no augmentation), one (1, 3, H, W) batch each."""
    return [train[i][0].unsqueeze(0).numpy() for i in range(min(count, len(train)))]


def score(network: nn.Module, val: TerrainSegmentationDataset, threshold: float) -> dict:
    """{mode: mean IoU, class-average and pixel accuracy} over the whole val split (Fig. 2's scores)."""
    matrices, _ = segmentation_confusions(network, val, threshold)
    return {mode: {key: round(segmentation_scores(matrices[mode])[key], 6)
                   for key in ("mean_iou", "class_average_accuracy", "pixel_accuracy")} for mode in MODES}


def measure(name: str, params: Params, args: argparse.Namespace, threads: int) -> dict:
    """One record: the three variants' val scores and times, and the int8 verdict."""
    weights = segmentation_weights(args.models_dir, name)
    require_file(weights, "train_segmentation")
    eager = load_segmentation(name, params.models, weights)
    train, val = (TerrainSegmentationDataset(args.terrain, split) for split in ("train", "val"))
    threshold = float(params.inference.confidence_threshold)
    example = val[0][0].unsqueeze(0)
    height, width = example.shape[2:]
    with tempfile.TemporaryDirectory(prefix="tsre-quantization-") as workdir:
        fp32 = export_onnx(fold_batchnorm(eager), Path(workdir) / "fp32.onnx", height, width, dynamic=True)
        calibration = calibration_batches(train, args.calibration)
        networks = {"eager": eager, "onnxruntime": OnnxNetwork(fp32, threads)}
        for variant in INT8_VARIANTS:
            graph = quantize_int8(fp32, Path(workdir) / f"{variant}.onnx", calibration,
                                  keep_edges_float=variant.endswith("edges_fp32"))
            networks[variant] = OnnxNetwork(graph, threads)
        print(f"{name}: scoring {len(val)} val images {len(networks)} ways", flush=True)
        scored = {variant: score(network, val, threshold) for variant, network in networks.items()}
        with torch.inference_mode():
            times = time_interleaved({variant: (lambda n=network: n(example)) for variant, network in networks.items()},
                                     args.runs, args.warmup)
    fp32_iou = scored["onnxruntime"]["without_threshold"]["mean_iou"]
    losses = {variant: round(100 * (fp32_iou - scored[variant]["without_threshold"]["mean_iou"]), 2)
              for variant in INT8_VARIANTS}
    kept = [variant for variant, loss in losses.items() if loss <= MAX_LOSS_POINTS]
    fastest = min(kept, key=lambda variant: summarise_times(times[variant])["ms_median"], default=None)
    return {"model": name, "weights": weights.as_posix(), "settings": params.models.of(name),
            "size": f"{height}x{width}", "val_images": len(val),
            "calibration_images": min(args.calibration, len(train)),
            "quantization": METHOD, "threshold": threshold, "scores": scored,
            "times": {variant: {**summarise_times(times[variant]),
                                **({} if variant == "eager" else {"speedup_vs_eager": speedup(times[variant],
                                                                                              times["eager"])})}
                      for variant in VARIANTS},
            **{key: losses[variant] for variant, key in INT8_VARIANTS.items()}, "max_loss_points": MAX_LOSS_POINTS,
            "int8_kept": bool(kept), "int8_variant": fastest}


def cpu_int8_instructions() -> list[str]:
    """The int8 dot-product extensions /proc/cpuinfo lists (Linux; [] where it cannot be read)."""
    try:
        flags = next((line.split(":", 1)[1].split() for line in Path("/proc/cpuinfo").read_text().splitlines()
                      if line.startswith("flags")), [])
    except OSError:
        return []
    return [flag for flag in INT8_INSTRUCTIONS if flag in flags]


def int8_ceiling(args: argparse.Namespace, threads: int) -> dict:
    """One wide 3x3 convolution + ReLU, fp32 and int8 (calibrated on random inputs: time does not depend on
    the values) in ONNX Runtime, timed interleaved: the most int8 can gain on this CPU's instructions."""
    channels, out, height, width = CEILING_LAYER
    layer = nn.Sequential(nn.Conv2d(channels, out, 3, padding=1), nn.ReLU()).eval()
    generator = torch.Generator().manual_seed(0)
    image = torch.randn(1, channels, height, width, generator=generator)
    with tempfile.TemporaryDirectory(prefix="tsre-int8-ceiling-") as workdir:
        fp32 = export_onnx(layer, Path(workdir) / "fp32.onnx", height, width, channels=channels)
        int8 = quantize_int8(fp32, Path(workdir) / "int8.onnx", [image.numpy()])
        sessions = {"fp32": OnnxNetwork(fp32, threads), "int8": OnnxNetwork(int8, threads)}
        with torch.inference_mode():
            times = time_interleaved({key: (lambda n=network: n(image)) for key, network in sessions.items()},
                                     args.runs, args.warmup)
    fp32_ms, int8_ms = (summarise_times(times[key])["ms_median"] for key in ("fp32", "int8"))
    return {"layer": f"3x3 conv {channels}->{out} at {height}x{width}", "fp32_ms": fp32_ms, "int8_ms": int8_ms,
            "int8_speedup": speedup(times["int8"], times["fp32"]), "cpu_int8_instructions": cpu_int8_instructions()}


def format_table(records: list[dict]) -> str:
    lines = [f"{'model':<8} {'variant':<18} {'val mIoU':>9} {'thresholded':>12} {'ms median':>10} {'speed-up':>9}"]
    for record in records:
        for variant in VARIANTS:
            score_, time_ = record["scores"][variant], record["times"][variant]
            ratio = time_.get("speedup_vs_eager")
            lines.append(f"{record['model']:<8} {variant:<18} {score_['without_threshold']['mean_iou']:>9.4f} "
                         f"{score_['with_threshold']['mean_iou']:>12.4f} {time_['ms_median']:>10.1f} "
                         f"{'' if ratio is None else f'{ratio:8.2f}x'}")
        losses = ", ".join(f"{variant} {record[key]:.2f}" for variant, key in INT8_VARIANTS.items())
        verdict = f"kept: {record['int8_variant']}" if record["int8_kept"] else "dropped"
        ceiling = record["int8_ceiling"]
        lines.append(f"{record['model']:<8} int8 loses (mIoU points, limit {MAX_LOSS_POINTS:g}) {losses}: {verdict}; "
                     f"{ceiling['layer']}: int8 {ceiling['int8_speedup']:.2f}x fp32 "
                     f"(int8 instructions: {', '.join(ceiling['cpu_int8_instructions']) or 'none'})")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argument_parser("quantization", __doc__)
    parser.add_argument("--models", default=",".join(TRAINED_NETWORKS))
    parser.add_argument("--calibration", type=int, default=16, help="train images that calibrate the int8 ranges")
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--warmup", type=int, default=2)
    add_threads_option(parser)
    parser.add_argument("--params", type=Path, default=PARAMS_FILE)
    parser.add_argument("--terrain", type=Path, default=paths.TERRAIN)
    parser.add_argument("--models-dir", type=Path, default=paths.MODELS)
    add_out_option(parser, "quantization")
    args = parser.parse_args(argv)
    unknown = [name for name in args.models.split(",") if name not in TRAINED_NETWORKS]
    if unknown:
        raise SystemExit(f"unknown model '{unknown[0]}': choose {', '.join(TRAINED_NETWORKS)}")
    if args.calibration < 1 or args.runs < 1 or args.warmup < 0:
        raise SystemExit("--calibration and --runs must be >= 1, --warmup >= 0")
    with one_line("quantization"):
        params = load_params(args.params)
        with torch_threads(args.threads) as threads:
            records = [measure(name, params, args, threads) for name in args.models.split(",")]
            ceiling = int8_ceiling(args, threads)
        common = {**machine(threads), "onnxruntime": __import__("onnxruntime").__version__, "int8_ceiling": ceiling}
        records = [{**record, **common} for record in records]
        write_output(args.out, BENCHMARK_SCHEMAS["quantization"], records)
    print(format_table(records))
    print(f"wrote {args.out}")
    return records


if __name__ == "__main__":
    main()
