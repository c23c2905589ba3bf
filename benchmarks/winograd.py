"""Where Winograd F(2x2, 3x3) pays, and what it costs in accuracy (src/inference/winograd.py).

    python -m benchmarks.winograd [--size 256x512] [--runs 10] [--warmup 2] [--threads N] [--channels IN:OUT,...]
        [--params params.yaml] [--terrain data/terrain] [--models-dir models] [--out FILE]

docs/performance.md, "Winograd for SegNet's wide layers", has the details.
"""

from __future__ import annotations

import argparse
import contextlib
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import torch
from torch import nn
from torch.nn import functional

import src.models.segnet as segnet_module
from benchmarks.common import add_out_option, add_threads_option, argument_parser, machine, one_line, parse_sizes
from src.core import paths
from src.core.config import PARAMS_FILE, Params, load_params
from src.core.outputs import write_output
from src.core.terrain_classes import NUM_TERRAIN_CLASSES
from src.data.datasets import TerrainSegmentationDataset
from src.evaluation.metrics import segmentation_scores
from src.evaluation.predictions import MODES, add_confusions, empty_confusions
from src.inference.compiled import CompiledNetwork
from src.inference.timing import (
    max_abs_difference,
    speedup,
    summarise_times,
    time_interleaved,
    torch_threads,
)
from src.inference.winograd import (
    NARROW_CHANNELS,
    WIDE_CHANNELS,
    WinogradConv2d,
    pays_off,
    supports,
)
from src.models import build_model
from src.models.fold import fold_batchnorm
from src.models.trained import load_segmentation, require_file, segmentation_weights
from src.report.hand_run_files import BENCHMARK_SCHEMAS

NETWORK = "segnet"
TOLERANCE = 1e-4            # fp32 paths must give eager's outputs within this


def layer_shapes(model: nn.Module, height: int, width: int) -> Counter:
    """(in channels, out channels, height, width) of each supported convolution, run on one image."""
    shapes: Counter = Counter()

    def record(conv: nn.Conv2d, inputs: tuple[torch.Tensor, ...], _output: torch.Tensor) -> None:
        shapes[(conv.in_channels, conv.out_channels, *inputs[0].shape[2:])] += 1

    hooks = [module.register_forward_hook(record) for module in model.modules() if supports(module)]
    with torch.inference_mode():
        model(torch.zeros(1, 3, height, width))
    for hook in hooks:
        hook.remove()
    return shapes


def measure_layer(shape: tuple[int, int, int, int], count: int, runs: int, warmup: int) -> dict:
    """One layer shape: compiled direct vs compiled Winograd, times and float32 errors."""
    channels, out, height, width = shape
    generator = torch.Generator().manual_seed(0)
    conv = nn.Conv2d(channels, out, 3, padding=1).eval()
    image = torch.randn(1, channels, height, width, generator=generator).contiguous(memory_format=torch.channels_last)
    with torch.no_grad():
        exact = functional.conv2d(image.double(), conv.weight.double(), conv.bias.double(), padding=1).relu()
    variants = {"direct": CompiledNetwork(nn.Sequential(conv, nn.ReLU())),
                "winograd": CompiledNetwork(nn.Sequential(WinogradConv2d(conv), nn.ReLU()))}
    with torch.inference_mode():
        errors = {name: max_abs_difference(network(image).double(), exact) for name, network in variants.items()}
        times = time_interleaved({name: (lambda n=network: n(image)) for name, network in variants.items()},
                                 runs, warmup)
    torch._dynamo.reset()
    return {"in_channels": channels, "out_channels": out, "size": f"{height}x{width}", "layers": count,
            "replaced": pays_off(conv),
            **{f"{name}_ms": summarise_times(times[name])["ms_median"] for name in variants},
            "winograd_speedup": speedup(times["winograd"], times["direct"]),
            **{f"{name}_max_error": errors[name] for name in variants}}


@contextlib.contextmanager
def recorded_pooling() -> Iterator[list[torch.Tensor]]:
    """Within the block, every SegNet max-pooling appends its indices to the yielded list. The recorder is
    excluded from torch.compile (a graph break at each pooling): the arithmetic between poolings is compiled
    as in the timed path, the pooling itself runs eagerly, so its choice can be compared with eager's."""
    indices: list[torch.Tensor] = []
    original = segnet_module.max_pool_with_indices

    @torch.compiler.disable
    def recording(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        pooled, chosen = original(x)
        indices.append(chosen)
        return pooled, chosen

    segnet_module.max_pool_with_indices = recording
    try:
        yield indices
    finally:
        segnet_module.max_pool_with_indices = original


def measure_trained(params: Params, args: argparse.Namespace) -> dict:
    """The trained SegNet against eager over the val split: folded (the study's deployment step), compiled,
    and compiled with all its supported convolutions Winograd. Per path also the images on which every
    max-pooling picked eager's pixels, and the largest difference on those."""
    weights = segmentation_weights(args.models_dir, NETWORK)
    require_file(weights, "train_segmentation")
    eager = load_segmentation(NETWORK, params.models, weights)
    val = TerrainSegmentationDataset(args.terrain, "val")
    threshold = float(params.inference.confidence_threshold)
    compared = {"folded": fold_batchnorm(eager), "compiled": CompiledNetwork(eager),
                "compiled_winograd_everywhere": CompiledNetwork(eager, winograd="everywhere")}
    largest, largest_where_pooling_agrees = dict.fromkeys(compared, 0.0), dict.fromkeys(compared, 0.0)
    within, same, pooling_agrees = Counter(), Counter(), Counter()
    confusions = {name: empty_confusions() for name in ("eager", *compared)}   # the evaluate stage's matrices
    logits = pixels = 0
    print(f"{NETWORK}: comparing {len(val)} val images", flush=True)
    with torch.inference_mode(), recorded_pooling() as indices:
        for index in range(len(val)):
            image, labels = (item.unsqueeze(0) for item in val[index])
            indices.clear()
            reference, reference_indices = eager(image), list(indices)
            add_confusions(confusions["eager"], reference, labels, threshold)
            logits, pixels = logits + reference.numel(), pixels + reference[:, 0].numel()
            for name, network in compared.items():
                indices.clear()
                output = network(image)
                add_confusions(confusions[name], output, labels, threshold)
                difference = (output - reference).abs()
                image_largest = difference.max().item()
                largest[name] = max(largest[name], image_largest)
                within[name] += int((difference <= TOLERANCE).sum())
                same[name] += int((output.argmax(1) == reference.argmax(1)).sum())
                if all(torch.equal(ours, theirs) for ours, theirs in zip(indices, reference_indices, strict=True)):
                    pooling_agrees[name] += 1
                    largest_where_pooling_agrees[name] = max(largest_where_pooling_agrees[name], image_largest)
    val_scores = {name: {mode: round(segmentation_scores(matrices[mode])["mean_iou"], 6) for mode in MODES}
                  for name, matrices in confusions.items()}
    torch._dynamo.reset()
    return {"model": NETWORK, "weights": weights.as_posix(), "settings": params.models.of(NETWORK),
            "val_images": len(val), "size": "x".join(map(str, val[0][0].shape[1:])),
            "winograd_layers": sum(map(supports, eager.modules())), "tolerance": TOLERANCE,
            "paths": {name: {"max_abs_diff_vs_eager": largest[name],
                             "logits_within_tolerance": round(within[name] / logits, 8),
                             "label_agreement_vs_eager": round(same[name] / pixels, 8),
                             "images_pooling_as_eager": pooling_agrees[name],
                             "max_abs_diff_where_pooling_as_eager": largest_where_pooling_agrees[name],
                             "val_mean_iou": val_scores[name]} for name in compared},
            "eager_val_mean_iou": val_scores["eager"]}


def format_tables(result: dict) -> str:
    lines = [f"{'in':>4} {'out':>4} {'size':<9} {'layers':>6} {'direct ms':>10} {'winograd ms':>12} {'speed-up':>9}"
             f" {'direct err':>10} {'wino err':>9}  replaced"]
    for layer in result["layers"]:
        lines.append(f"{layer['in_channels']:>4} {layer['out_channels']:>4} {layer['size']:<9} {layer['layers']:>6} "
                     f"{layer['direct_ms']:>10.2f} {layer['winograd_ms']:>12.2f} {layer['winograd_speedup']:>8.2f}x "
                     f"{layer['direct_max_error']:>10.1e} {layer['winograd_max_error']:>9.1e}  "
                     f"{'yes' if layer['replaced'] else 'no'}")
    trained = result["trained"]
    lines.append(f"trained {trained['model']} ({trained['val_images']} val images, {trained['size']}), eager val mIoU "
                 f"{trained['eager_val_mean_iou']['without_threshold']:.4f}:")
    lines.append(f"  {'path':<30} {'val mIoU':>8} {'max |Δ|':>8} {'logits within ' + format(TOLERANCE, 'g'):>20}"
                 f" {'pixels as eager':>16} {'pooling as eager':>17} {'max |Δ| there':>13}")
    for name, path in trained["paths"].items():
        lines.append(f"  {name:<30} {path['val_mean_iou']['without_threshold']:>8.4f} "
                     f"{path['max_abs_diff_vs_eager']:>8.1e} {path['logits_within_tolerance']:>20.6%} "
                     f"{path['label_agreement_vs_eager']:>16.6%} "
                     f"{path['images_pooling_as_eager']:>10} images "
                     f"{path['max_abs_diff_where_pooling_as_eager']:>13.1e}")
    return "\n".join(lines)


def channel_pairs(text: str) -> set[tuple[int, int]]:
    """--channels: comma-separated IN:OUT pairs of channel counts."""
    try:
        pairs = {tuple(int(count) for count in pair.split(":")) for pair in text.split(",")}
    except ValueError:
        pairs = set()
    if not pairs or any(len(pair) != 2 for pair in pairs):
        raise argparse.ArgumentTypeError(f"--channels takes IN:OUT pairs such as 64:64,512:512, got {text!r}")
    return pairs


def main(argv: list[str] | None = None) -> dict:
    parser = argument_parser("winograd", __doc__)
    parser.add_argument("--size", default="256x512", help="input size of the layer timings")
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--channels", type=channel_pairs, default=None,
                        help="time only the layer shapes of these IN:OUT channels, e.g. 3:64,512:512 (default: "
                             "every shape; each is compiled twice, some seconds each: a short run)")
    add_threads_option(parser)
    parser.add_argument("--params", type=Path, default=PARAMS_FILE)
    parser.add_argument("--terrain", type=Path, default=paths.TERRAIN)
    parser.add_argument("--models-dir", type=Path, default=paths.MODELS)
    add_out_option(parser, "winograd")
    args = parser.parse_args(argv)
    if args.runs < 1 or args.warmup < 0:
        raise SystemExit("--runs must be >= 1, --warmup >= 0")
    sizes = parse_sizes(args.size)
    if len(sizes) != 1:
        raise SystemExit(f"--size takes one HEIGHTxWIDTH, got {args.size!r}")
    height, width = sizes[0]
    with one_line("winograd"):
        params = load_params(args.params)
        with torch_threads(args.threads) as threads:
            shapes = layer_shapes(build_model(NETWORK, NUM_TERRAIN_CLASSES).eval(), height, width)
            if args.channels is not None:
                shapes = Counter({shape: count for shape, count in shapes.items() if shape[:2] in args.channels})
                if not shapes:
                    raise SystemExit(f"--channels: no {NETWORK} layer has these channels at {args.size}")
            layers = []
            for shape, count in shapes.items():
                layers.append(measure_layer(shape, count, args.runs, args.warmup))
                print(f"layer {shape}: {layers[-1]['winograd_speedup']:.2f}x", flush=True)
            result = {"size": args.size, "wide_channels": WIDE_CHANNELS, "narrow_channels": NARROW_CHANNELS,
                      "layers": layers, "trained": measure_trained(params, args), **machine(threads)}
        write_output(args.out, BENCHMARK_SCHEMAS["winograd"], result)
    print(format_tables(result))
    print(f"wrote {args.out}")
    return result


if __name__ == "__main__":
    main()
