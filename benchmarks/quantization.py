"""What int8 costs in accuracy and gains in time on the trained segmentation networks (the rule: an
int8 path is kept only where val mean IoU drops by <= 1 point; Fig. 2 / Table B.3's metric).

    python -m benchmarks.quantization [--models segnet,enet] [--calibration 16] [--runs 10] [--warmup 2]
        [--threads N] [--params params.yaml] [--terrain data/terrain] [--models-dir models]
        [--out reports/benchmarks/quantization.json]

Per trained network (models/seg/<network>/model.pt, rebuilt with params.yaml's settings, the evaluate
stage's loader): BN folded, exported to ONNX, quantised to int8 by src/models/quantize.py with its
activation ranges calibrated on the first --calibration images of the TRAIN split (never val). The
whole val split is then scored three ways with the evaluate stage's code (one confusion matrix, with
and without the confidence threshold): eager PyTorch (the evaluate stage's numbers), ONNX Runtime
fp32 and ONNX Runtime int8. Last, the three are timed interleaved (src/inference/timing.py) on the
first val image. Accuracy depends on the weights, so this is measured at the width the pipeline trained
(models.<network>.width); `python -m benchmarks.inference` times the study-width networks."""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
import torch
from torch import nn

from benchmarks.common import add_out_option, add_threads_option, argument_parser, machine, one_line
from src import paths
from src.config import PARAMS_FILE, Params, load_params
from src.config.models import TRAINED_NETWORKS
from src.data.torch_datasets import TerrainSegmentationDataset
from src.evaluation.predictions import MODES, segmentation_confusions
from src.evaluation.segmentation import scores
from src.inference.timing import (
    onnxruntime_session,
    speedup,
    summarise_times,
    time_interleaved,
    torch_threads,
)
from src.models.export import INPUT_NAME, export_onnx
from src.models.fold import fold_batchnorm
from src.models.quantize import METHOD, quantize_int8
from src.models.trained import load_segmentation, require_file, segmentation_weights
from src.outputs import BENCHMARK_SCHEMAS, write_output

MAX_LOSS_POINTS = 1.0           # an int8 path is kept only where val mIoU drops by <= 1 point
VARIANTS = ("eager", "onnxruntime", "onnxruntime_int8")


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
    return {mode: {key: round(scores(matrices[mode])[key], 6)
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
        int8 = quantize_int8(fp32, Path(workdir) / "int8.onnx", calibration_batches(train, args.calibration))
        networks = {"eager": eager, "onnxruntime": OnnxNetwork(fp32, threads),
                    "onnxruntime_int8": OnnxNetwork(int8, threads)}
        print(f"{name}: scoring {len(val)} val images three ways", flush=True)
        scored = {variant: score(network, val, threshold) for variant, network in networks.items()}
        with torch.inference_mode():
            times = time_interleaved({variant: (lambda n=network: n(example)) for variant, network in networks.items()},
                                     args.runs, args.warmup)
    loss = 100 * (scored["onnxruntime"]["without_threshold"]["mean_iou"]
                  - scored["onnxruntime_int8"]["without_threshold"]["mean_iou"])
    return {"model": name, "weights": weights.as_posix(), "settings": params.models.of(name),
            "size": f"{height}x{width}", "val_images": len(val),
            "calibration_images": min(args.calibration, len(train)),
            "quantization": METHOD, "threshold": threshold, "scores": scored,
            "times": {variant: {**summarise_times(times[variant]),
                                **({} if variant == "eager" else {"speedup_vs_eager": speedup(times[variant],
                                                                                              times["eager"])})}
                      for variant in VARIANTS},
            "int8_mean_iou_loss_points": round(loss, 2), "max_loss_points": MAX_LOSS_POINTS,
            "int8_kept": loss <= MAX_LOSS_POINTS}


def format_table(records: list[dict]) -> str:
    lines = [f"{'model':<8} {'variant':<18} {'val mIoU':>9} {'thresholded':>12} {'ms median':>10} {'speed-up':>9}"]
    for record in records:
        for variant in VARIANTS:
            score_, time_ = record["scores"][variant], record["times"][variant]
            ratio = time_.get("speedup_vs_eager")
            lines.append(f"{record['model']:<8} {variant:<18} {score_['without_threshold']['mean_iou']:>9.4f} "
                         f"{score_['with_threshold']['mean_iou']:>12.4f} {time_['ms_median']:>10.1f} "
                         f"{'' if ratio is None else f'{ratio:8.2f}x'}")
        verdict = "kept" if record["int8_kept"] else "dropped"
        lines.append(f"{record['model']:<8} int8 loses {record['int8_mean_iou_loss_points']:.2f} mIoU points "
                     f"(limit {MAX_LOSS_POINTS:g}): {verdict}")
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
        common = {**machine(threads), "onnxruntime": __import__("onnxruntime").__version__}
        records = [{**record, **common} for record in records]
        write_output(args.out, BENCHMARK_SCHEMAS["quantization"], records)
    print(format_table(records))
    print(f"wrote {args.out}")
    return records


if __name__ == "__main__":
    main()
