"""Why the roughness branch stops near 0.83 of the mean baseline: each suspected cause measured.

    python -m benchmarks.roughness_diagnosis [--data data/roughness] [--weights models/seg/segnet/model.pt]
                                             [--epochs 16] [--out reports/benchmarks/roughness_diagnosis.json]

docs/training.md, "The branch on the embedded data", has the details.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from pathlib import Path

import cv2
import numpy as np
import torch

from benchmarks.common import REPOSITORY, add_out_option, argument_parser, machine, shown
from src.core import paths
from src.core.atomic import write_json
from src.core.config import load_params
from src.data.datasets import RoughnessDataset
from src.evaluation.metrics import range_ratio, rmse
from src.models.layers import BranchTap
from src.models.terrain_model import TerrainModel
from src.models.trained import build_segmentation_network
from src.train.checkpoint import load_weights
from src.train.checkpoint_rule import checkpoint_rule
from src.train.loop import epoch_sampler
from src.train.losses import LOSS_FUNCTIONS
from src.train.optimizers import build_optimizer
from src.train.schedule import set_epoch_learning_rate

GROUPS = 8
BLURS = (3, 7, 15, 31)


@dataclass(frozen=True)
class Variant:
    """One training of the branch: the deployed settings with one thing changed."""

    name: str
    loss: str = "berhu"
    berhu_fraction: float | None = None       # None: roughness_training.berhu_fraction
    target_scale: float = 1.0                 # 10: the loss on mm
    clip: bool = True
    head_at_mean: bool = True
    epoch_factor: int = 1
    optimizer: str = "sgd"


VARIANTS = (
    Variant("deployed settings, no augmentation"),
    Variant("berHu, c = 0.2 of the largest error (the study's)", berhu_fraction=0.2),
    Variant("Euclidean loss", loss="euclidean"),
    Variant("loss on mm (10x the gradient)", target_scale=10.0),
    Variant("no gradient clipping", clip=False),
    Variant("random head (not at the mean)", head_at_mean=False),
    Variant("3x the epochs", epoch_factor=3),
    Variant("Adam, lr 1e-3, eps 1e-8", optimizer="adam"),
)


@dataclass
class Split:
    """A split's images, ground truth and the frozen network's tap, computed once."""

    images: torch.Tensor
    roughness: torch.Tensor
    valid: torch.Tensor
    features: torch.Tensor
    unpool_steps: list

    def tap(self, rows: torch.Tensor) -> BranchTap:
        return BranchTap(self.features[rows], [(None if pooled is None else pooled[rows], size)
                                                for pooled, size in self.unpool_steps])


def load_split(model: TerrainModel, root: Path, split: str) -> Split:
    data = RoughnessDataset(root, split)
    images, roughness, valid = (torch.stack(column) for column in zip(*(data[i] for i in range(len(data))),
                                                                       strict=True))
    with torch.no_grad():
        taps = [model.branch_tap(images[start:start + 50]) for start in range(0, len(images), 50)]
    steps = [(None if pooled is None else torch.cat([tap.unpool_steps[level][0] for tap in taps]), size)
             for level, (pooled, size) in enumerate(taps[0].unpool_steps)]
    return Split(images, roughness, valid, torch.cat([tap.features for tap in taps]), steps)


def detail_by_roughness(split: Split) -> list[dict]:
    """Measurement 1: mean roughness and mean image detail of each of GROUPS groups of patches."""
    means = np.array([float(r[v].mean()) for r, v in zip(split.roughness, split.valid, strict=True)])
    detail = np.array([_gradient(_grey(image)).mean() for image in split.images])
    groups = np.array_split(np.argsort(means, kind="stable"), GROUPS)
    return [{"roughness_cm": round(float(means[g].mean()), 4), "detail": round(float(detail[g].mean()), 1),
             "detail_std": round(float(detail[g].std()), 1)} for g in groups]


def _grey(image: torch.Tensor) -> np.ndarray:
    rgb = np.ascontiguousarray((image.permute(1, 2, 0).numpy() * 255.0).round().astype(np.uint8))
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float32)


def _gradient(grey: np.ndarray) -> np.ndarray:
    return np.hypot(cv2.Sobel(grey, cv2.CV_32F, 1, 0), cv2.Sobel(grey, cv2.CV_32F, 0, 1))


def local_statistics(split: Split) -> torch.Tensor:
    """(N, H, W, F) hand-made per-pixel statistics of each image, with their squares and a constant."""
    out = []
    for image in split.images:
        grey = _grey(image)
        gradient, laplacian = _gradient(grey), np.abs(cv2.Laplacian(grey, cv2.CV_32F))
        planes = []
        for k in BLURS:
            mean = cv2.blur(grey, (k, k))
            spread = np.sqrt(np.maximum(cv2.blur(grey * grey, (k, k)) - mean * mean, 0.0))
            planes += [np.log1p(cv2.blur(gradient, (k, k))), np.log1p(cv2.blur(laplacian, (k, k))), np.log1p(spread)]
        stack = np.stack(planes, -1)
        out.append(np.concatenate([stack, stack**2, np.ones_like(grey)[..., None]], -1))
    return torch.from_numpy(np.stack(out))


def tap_features(split: Split) -> torch.Tensor:
    """(N, H, W, F): the tap's features upsampled to the pixels, their patch means and a constant."""
    upsampled = torch.nn.functional.interpolate(split.features, size=split.roughness.shape[1:], mode="bilinear",
                                                align_corners=False)
    pooled = split.features.mean((2, 3), keepdim=True).expand_as(upsampled)
    return torch.cat([upsampled, pooled, torch.ones_like(upsampled[:, :1])], 1).permute(0, 2, 3, 1)


def linear_readout(design, train: Split, val: Split, baseline: float) -> float:
    """Measurement 2: val RMSE / baseline of the least-squares per-pixel fit on `design`'s columns."""
    x, y = design(train)[train.valid].double(), train.roughness[train.valid].double()
    weights = torch.linalg.lstsq(x, y).solution
    predicted = design(val)[val.valid].double() @ weights
    return float(((predicted - val.roughness[val.valid].double()) ** 2).mean().sqrt()) / baseline


def train_branch(variant: Variant, build_model, train: Split, val: Split, params, seed: int) -> dict:
    """Measurement 3: one training of the branch on the features computed once; the scores of the
    epoch roughness_training.checkpoint_rule keeps."""
    settings = params.roughness_training
    model = build_model(seed)
    branch = model.roughness
    mean_cm = float(train.roughness[train.valid].mean())
    if variant.head_at_mean:
        branch.start_from_constant(mean_cm)
    optimizer_settings = getattr(params.optimizers, variant.optimizer)
    if variant.optimizer == "adam":
        optimizer_settings = replace(optimizer_settings, learning_rate=1e-3, eps=1e-8)
    optimizer = build_optimizer(branch.parameters(), optimizer_settings)
    loss = LOSS_FUNCTIONS[variant.loss]
    fraction = settings.berhu_fraction if variant.berhu_fraction is None else variant.berhu_fraction
    epochs = settings.epochs * variant.epoch_factor
    history = []
    for epoch in range(epochs):
        set_epoch_learning_rate(optimizer, settings.lr_schedule, epoch, epochs)
        branch.train()
        permutation = torch.tensor(list(epoch_sampler(range(len(train.features)), seed, epoch)))
        for start in range(0, len(permutation), settings.batch_size):
            rows = permutation[start:start + settings.batch_size]
            predicted = branch(train.tap(rows)) * variant.target_scale
            target = train.roughness[rows] * variant.target_scale
            keywords = {"fraction": fraction} if variant.loss == "berhu" else {}
            value = loss(predicted, target, train.valid[rows], **keywords)
            optimizer.zero_grad()
            value.backward()
            if variant.clip and settings.clip_grad_norm:
                torch.nn.utils.clip_grad_norm_(branch.parameters(), settings.clip_grad_norm)
            optimizer.step()
        history.append({**_scores(branch, val), "epoch": epoch + 1, "train_rmse_cm": _scores(branch, train)["rmse_cm"]})
    rule = checkpoint_rule("roughness", settings.checkpoint_rule)
    return history[rule.selected([{"val_rmse": record["rmse_cm"]} for record in history])]


@torch.no_grad()
def _scores(branch: torch.nn.Module, split: Split) -> dict:
    branch.eval()
    predicted = torch.cat([branch(split.tap(torch.arange(start, min(start + 50, len(split.features)))))
                           for start in range(0, len(split.features), 50)]).numpy()
    truth, valid = split.roughness.numpy(), split.valid.numpy()
    return {"rmse_cm": rmse(predicted, truth, valid), "range_ratio": range_ratio(predicted, truth, valid)}


def main(argv: list[str] | None = None) -> dict:
    parser = argument_parser("roughness_diagnosis", __doc__)
    parser.add_argument("--data", type=Path, default=REPOSITORY / paths.ROUGHNESS)
    parser.add_argument("--weights", type=Path, default=None,
                        help="the frozen network (default: models/seg/<roughness_training.network>/model.pt)")
    parser.add_argument("--epochs", type=int, default=None, help="roughness_training.epochs unless given")
    parser.add_argument("--seed", type=int, default=0)
    add_out_option(parser, "roughness_diagnosis")
    args = parser.parse_args(argv)
    params = load_params(REPOSITORY / "params.yaml")
    if args.epochs:
        params = replace(params, roughness_training=replace(params.roughness_training, epochs=args.epochs))
    network = params.roughness_training.network
    weights = args.weights or REPOSITORY / paths.segmentation_model(network) / "model.pt"

    def build_model(seed: int) -> TerrainModel:
        torch.manual_seed(seed)
        segmentation = build_segmentation_network(network, params.models)
        load_weights(weights, segmentation, f"{network} network")
        model = TerrainModel(segmentation, **asdict(params.roughness_branch))
        model.freeze_segmentation()
        return model

    frozen = build_model(args.seed)
    train, val = load_split(frozen, args.data, "train"), load_split(frozen, args.data, "val")
    mean_cm = float(train.roughness[train.valid].mean())
    baseline = rmse(np.full(val.roughness.shape, mean_cm, np.float32), val.roughness.numpy(), val.valid.numpy())
    train_spread = float(train.roughness[train.valid].std())
    result = {**machine(torch.get_num_threads()), "weights": shown(weights), "seed": args.seed,
              "baseline_rmse_cm": round(baseline, 4), "detail_by_roughness": detail_by_roughness(val),
              "linear_readout_vs_baseline": {
                  "tap_features": round(linear_readout(tap_features, train, val, baseline), 3),
                  "local_image_statistics": round(linear_readout(local_statistics, train, val, baseline), 3)},
              "branch": []}
    print("| val patches by roughness (cm) | image detail (mean gradient, ± std) |\n|---|---|")
    for group in result["detail_by_roughness"]:
        print(f"| {group['roughness_cm']:.4f} | {group['detail']:.1f} ± {group['detail_std']:.1f} |")
    print("\n| linear per-pixel read-out | val RMSE / baseline |\n|---|---|")
    for name, ratio in result["linear_readout_vs_baseline"].items():
        print(f"| {name.replace('_', ' ')} | {ratio:.3f} |")
    print("\n| branch | val RMSE / baseline | range ratio | best epoch | train RMSE / train std |\n"
          "|---|---|---|---|---|")
    for variant in VARIANTS:
        best = train_branch(variant, build_model, train, val, params, args.seed)
        row = {**asdict(variant),
               "val_vs_baseline": round(best["rmse_cm"] / baseline, 3),
               "range_ratio": round(best["range_ratio"], 3), "best_epoch": best["epoch"],
               "train_vs_spread": round(best["train_rmse_cm"] / train_spread, 3)}
        result["branch"].append(row)
        print(f"| {variant.name} | {row['val_vs_baseline']:.3f} | {row['range_ratio']:.2f} | {row['best_epoch']} | "
              f"{row['train_vs_spread']:.3f} |", flush=True)
    write_json(args.out, result)
    return result


if __name__ == "__main__":
    main()
