"""How much of the roughness ground truth an image can explain: the bar the roughness branch is
measured against, beside the mean baseline (docs/data.md, "The embedded GeoMat patches").

    python -m benchmarks.roughness_signal [--data data/roughness] [--out reports/benchmarks/roughness_signal.json]

Per-pixel val RMSE (cm) of three predictors, each constant within a patch: the training mean (the
baseline), a least-squares fit of the patch mean on three image statistics of the patch (log of mean
|Laplacian|, mean gradient magnitude and std of the grey image, with their squares), and the
patch's own true mean (an oracle: no per-patch constant does better)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from benchmarks.common import REPOSITORY, add_out_option, argument_parser
from src.core import paths
from src.core.atomic import write_json


def image_statistics(image: np.ndarray) -> np.ndarray:
    grey = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.float32)
    gradient = np.hypot(cv2.Sobel(grey, cv2.CV_32F, 1, 0), cv2.Sobel(grey, cv2.CV_32F, 0, 1))
    features = np.log1p([np.abs(cv2.Laplacian(grey, cv2.CV_32F)).mean(), gradient.mean(), grey.std()])
    return np.concatenate([features, features**2, [1.0]])


def load(folder: Path) -> list[tuple[np.ndarray, np.ndarray]]:
    """(image statistics, valid roughness values) per patch."""
    patches = []
    for path in sorted(folder.glob("*.npz")):
        with np.load(path) as patch:
            patches.append((image_statistics(patch["image"]), patch["roughness"][patch["valid"]]))
    return patches


def per_pixel_rmse(patches: list[tuple[np.ndarray, np.ndarray]], constants: np.ndarray) -> float:
    errors = np.concatenate([values - constant for (_, values), constant in zip(patches, constants, strict=True)])
    return float(np.sqrt(np.mean(errors**2)))


def main(argv: list[str] | None = None) -> dict:
    parser = argument_parser("roughness_signal", __doc__)
    parser.add_argument("--data", type=Path, default=REPOSITORY / paths.ROUGHNESS)
    add_out_option(parser, "roughness_signal")
    args = parser.parse_args(argv)
    train, val = load(args.data / "train"), load(args.data / "val")
    train_mean = float(np.concatenate([values for _, values in train]).mean())
    weights = np.linalg.lstsq(np.stack([x for x, _ in train]), np.array([v.mean() for _, v in train]), rcond=None)[0]
    baseline = per_pixel_rmse(val, np.full(len(val), train_mean))
    result = {"val_patches": len(val), "baseline_rmse_cm": round(baseline, 4)}
    for name, constants in (("image_statistics", np.stack([x for x, _ in val]) @ weights),
                            ("patch_mean_oracle", np.array([v.mean() for _, v in val]))):
        rmse = per_pixel_rmse(val, constants)
        result[f"{name}_rmse_cm"] = round(rmse, 4)
        result[f"{name}_vs_baseline"] = round(rmse / baseline, 3)
    print("| predictor (constant per patch) | val RMSE (cm) | / baseline |\n|---|---|---|")
    print(f"| training mean (baseline) | {baseline:.4f} | 1.000 |")
    for name in ("image_statistics", "patch_mean_oracle"):
        print(f"| {name.replace('_', ' ')} | {result[name + '_rmse_cm']:.4f} | {result[name + '_vs_baseline']:.3f} |")
    write_json(args.out, result)
    return result


if __name__ == "__main__":
    main()
