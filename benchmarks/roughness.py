"""Time the roughness ground truth (src/data/roughness.py) on synthetic depth patches.

    python -m benchmarks.roughness [--patches 2255] [--size 100] [--k 9]
                                   [--out reports/benchmarks/roughness.json]

The patches imitate the GeoMat crops resized to 100x100 (thesis Sec. IV-A.2):
a smooth random surface 1-2 m away, millimetre noise and ~2 % invalid pixels,
seen through intrinsics of a 100x100 crop.  Project target: 2,255 patches of
100x100 in <= 30 s.  A second pass splits the time into k-NN search and plane
fit (same work, timed through the module's private steps).
"""

from __future__ import annotations

import os
import platform
import time

import numpy as np
import open3d as o3d

from benchmarks.common import add_out_option, argument_parser
from src.core.outputs import write_output
from src.data.roughness import _knn_indices, _plane_distances, back_project, roughness_map
from src.report.hand_run_files import BENCHMARK_SCHEMAS

TARGET_S = 30.0
TARGET_PATCHES = 2255


def make_patches(n: int, size: int, seed: int = 0) -> np.ndarray:
    """n smooth random surfaces (sums of random low-frequency waves) plus noise and holes."""
    rng = np.random.default_rng(seed)
    v, u = np.indices((size, size), dtype=np.float64) / size
    patches = np.empty((n, size, size))
    for i in range(n):
        base = rng.uniform(1.0, 2.0) + rng.uniform(-0.2, 0.2) * u + rng.uniform(-0.2, 0.2) * v
        for _ in range(4):
            fu, fv, phase = rng.uniform(0.5, 4.0), rng.uniform(0.5, 4.0), rng.uniform(0, 2 * np.pi)
            base = base + rng.uniform(0.002, 0.02) * np.sin(2 * np.pi * (fu * u + fv * v) + phase)
        patch = base + rng.uniform(0.0005, 0.005) * rng.standard_normal((size, size))
        patch[rng.random((size, size)) < 0.02] = 0.0
        patches[i] = patch
    return patches


def crop_intrinsics(size: int) -> np.ndarray:
    f, c = float(size), (size - 1) / 2
    return np.array([[f, 0.0, c], [0.0, f, c], [0.0, 0.0, 1.0]])


def main(argv: list[str] | None = None) -> dict:
    ap = argument_parser("roughness", __doc__)
    ap.add_argument("--patches", type=int, default=TARGET_PATCHES)
    ap.add_argument("--size", type=int, default=100)
    ap.add_argument("--k", type=int, default=9)
    add_out_option(ap, "roughness")
    args = ap.parse_args(argv)

    patches = make_patches(args.patches, args.size)
    K = crop_intrinsics(args.size)
    roughness_map(patches[0], K, k=args.k)  # warm-up (imports, thread pool)

    t0 = time.perf_counter()
    n_points = 0
    for depth in patches:
        out = roughness_map(depth, K, k=args.k)
        n_points += int(np.isfinite(out).sum())
    total = time.perf_counter() - t0

    knn_s = fit_s = 0.0
    for depth in patches:
        cloud = back_project(depth, K)
        points = cloud[~np.isnan(cloud[..., 2])]
        t1 = time.perf_counter()
        idx = _knn_indices(points, args.k)
        t2 = time.perf_counter()
        _plane_distances(points, idx)
        knn_s += t2 - t1
        fit_s += time.perf_counter() - t2

    report = {
        "patches": args.patches,
        "size": args.size,
        "k": args.k,
        "points": n_points,
        "seconds": round(total, 3),
        "points_per_s": round(n_points / total),
        "ms_per_patch": round(1000 * total / args.patches, 3),
        "knn_seconds": round(knn_s, 3),
        "plane_fit_seconds": round(fit_s, 3),
        "open3d_threads": o3d.utility.get_max_threads(),
        "cpu_count": os.cpu_count(),
        "open3d": o3d.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
        # Scaled to 2,255 patches of the same size: the project target is <= 30 s.
        "projected_2255_s": round(total * TARGET_PATCHES / args.patches, 3),
        "target_s": TARGET_S,
        "meets_target": bool(total * TARGET_PATCHES / args.patches <= TARGET_S) if args.size == 100 else None,
    }
    width = max(map(len, report))
    for key, value in report.items():
        print(f"{key:<{width}}  {value}")

    write_output(args.out, BENCHMARK_SCHEMAS["roughness"], report)
    return report


if __name__ == "__main__":
    main()
