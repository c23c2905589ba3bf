"""Where a forward pass spends its time: torch.profiler's operator table for each network, path and
input, so a speed-up can be aimed at what costs.

    python -m benchmarks.operators [--models segnet,enet_roughness] [--sizes 256x512,192x384]
        [--paths eager,folded_channels_last] [--runs 3] [--top 8] [--threads N]
        [--out reports/benchmarks/operators.json]

Study-width networks, untrained (BN statistics randomised, as in `python -m benchmarks.inference`), batch 1,
eval mode, torch.inference_mode; one warm-up pass, then --runs profiled passes. Per case: the total
self CPU time per pass, each of the --top operators by self time (ms per pass, share, calls per
pass) and, for the convolutions, the GFLOP/s they ran at (the network's GFLOPs over their time:
the convolutions are all the counted FLOPs), beside this machine's 3x3-convolution throughput."""

from __future__ import annotations

import torch
from torch.profiler import ProfilerActivity, profile

from benchmarks.common import add_out_option, add_threads_option, argument_parser, machine, parse_sizes
from src.core.atomic import write_json
from src.core.config.evaluation import TIMED_PATHS
from src.core.config.models import MODEL_NAMES
from src.core.terrain_classes import NUM_TERRAIN_CLASSES
from src.inference.timing import (
    count_gflops,
    prepare_path,
    randomise_batchnorm,
    reference_throughput,
    torch_threads,
)
from src.models import build_model

CONVOLUTIONS = ("aten::mkldnn_convolution", "aten::convolution_overrideable", "aten::slow_conv_transpose2d",
                "aten::_slow_conv2d_forward", "aten::thnn_conv2d")


def profile_case(network: torch.nn.Module, x: torch.Tensor, runs: int, top: int) -> dict:
    """The operator table of `runs` passes of `network` on `x`, per pass."""
    with torch.inference_mode():
        network(x)
        with profile(activities=[ProfilerActivity.CPU]) as profiler:
            for _ in range(runs):
                network(x)
    events = sorted(profiler.key_averages(), key=lambda event: event.self_cpu_time_total, reverse=True)
    total_ms = sum(event.self_cpu_time_total for event in events) / 1e3 / runs
    operators = [{"operator": event.key, "ms": round(event.self_cpu_time_total / 1e3 / runs, 2),
                  "share": round(event.self_cpu_time_total / 1e3 / runs / total_ms, 4),
                  "calls": event.count // runs} for event in events[:top]]
    convolution_ms = sum(event.self_cpu_time_total for event in events if event.key in CONVOLUTIONS) / 1e3 / runs
    return {"self_cpu_ms": round(total_ms, 2), "convolution_ms": round(convolution_ms, 2),
            "convolution_share": round(convolution_ms / total_ms, 4), "operators": operators}


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argument_parser("operators", __doc__)
    parser.add_argument("--models", default="segnet,enet_roughness")
    parser.add_argument("--sizes", default="256x512,192x384")
    parser.add_argument("--paths", default="eager,folded_channels_last")
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--top", type=int, default=8)
    add_threads_option(parser)
    add_out_option(parser, "operators")
    args = parser.parse_args(argv)
    for key, known in (("models", MODEL_NAMES), ("paths", TIMED_PATHS)):
        unknown = [name for name in getattr(args, key).split(",") if name not in known]
        if unknown:
            raise SystemExit(f"unknown {key[:-1]} '{unknown[0]}': choose {', '.join(known)}")
    if args.runs < 1 or args.top < 1:
        raise SystemExit("--runs and --top must be >= 1")
    sizes = parse_sizes(args.sizes)
    records = []
    with torch_threads(args.threads) as threads:
        reference = reference_throughput(5, torch.device("cpu"))["conv3x3_gflops_per_s"]
        for name in args.models.split(","):
            base = randomise_batchnorm(build_model(name, NUM_TERRAIN_CLASSES).eval(), seed=0)
            for height, width in sizes:
                example = torch.randn(1, 3, height, width, generator=torch.Generator().manual_seed(1))
                gflops = count_gflops(base, example)
                for path in args.paths.split(","):
                    network, memory_format = prepare_path(base, path)
                    case = profile_case(network, example.contiguous(memory_format=memory_format), args.runs, args.top)
                    case["convolution_gflops_per_s"] = round(gflops / case["convolution_ms"] * 1e3, 1)
                    records.append({"model": name, "size": f"{height}x{width}", "path": path,
                                    "gflops": round(gflops, 2), **case, "conv3x3_reference_gflops_per_s": reference,
                                    **machine(threads)})
                    print_case(records[-1])
    write_json(args.out, records)
    print(f"wrote {args.out}")
    return records


def print_case(record: dict) -> None:
    print(f"{record['model']} {record['size']} {record['path']}: {record['self_cpu_ms']:.1f} ms per pass, "
          f"convolutions {record['convolution_share']:.0%} at {record['convolution_gflops_per_s']:.0f} GFLOP/s "
          f"(3x3 reference {record['conv3x3_reference_gflops_per_s']:.0f})")
    for operator in record["operators"]:
        print(f"    {operator['operator']:<34} {operator['ms']:>9.2f} ms {operator['share']:>7.1%} "
              f"{operator['calls']:>5} calls")


if __name__ == "__main__":
    main()
