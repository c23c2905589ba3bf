"""Training the roughness module (Sec. III-B, App. B.2.3): the segmentation network's weights are
loaded and frozen, only the branch on its early features learns (or, for Fig. 6, the branch and the
layers under it learn from scratch, without the appearance features), with berHu or Euclidean loss over
the valid pixels and SGD, Adam or RMSProp (Table B.4). Validation RMSE / RMSLE after every epoch,
beside the predict-the-training-mean baseline; checkpoints and resume as for segmentation."""

from __future__ import annotations

import functools
import hashlib
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

import torch

from src.core.config import Params, as_params
from src.data.datasets import RoughnessDataset
from src.evaluation.baseline import mean_baseline
from src.evaluation.metrics import range_ratio, rmse, rmsle
from src.evaluation.predictions import roughness_predictions
from src.models.terrain_model import RoughnessPath, TerrainModel
from src.models.trained import build_segmentation_network
from src.train import distributed
from src.train.checkpoint import fingerprint, load_weights
from src.train.checkpoint_rule import checkpoint_rule
from src.train.loop import Run, train_epochs
from src.train.losses import LOSS_FUNCTIONS
from src.train.optimizers import build_optimizer
from src.train.tap_cache import SamplesWithVariant, TapCache


def roughness_fingerprint(optimizer_name: str, loss_name: str, params: Params, roughness_dir: Path,
                          segmentation_weights: Path) -> str:
    """What decides the bytes of training the branch: its settings, the frozen network's weights (by
    sha256), the seed, the device, the data and the code."""
    optimizer = getattr(params.optimizers, optimizer_name, None)     # unknown: build_optimizer says so
    return fingerprint({"optimizer": asdict(optimizer) if optimizer is not None else optimizer_name,
                        "loss": loss_name, "training": asdict(params.roughness_training),
                        "branch": asdict(params.roughness_branch), "seed": params.seed, "device": params.device,
                        "segmentation": hashlib.sha256(Path(segmentation_weights).read_bytes()).hexdigest(),
                        "data": (roughness_dir / "stats.json").read_text(encoding="utf-8")})


def roughness_run(optimizer_name: str, loss_name: str, params: Params, roughness_dir: Path,
                  segmentation_weights: Path, checkpoint_path: Path
                  ) -> tuple[Run, Callable[[torch.nn.Module, tuple], torch.Tensor], Callable[[], dict], dict]:
    """What training the branch with `optimizer_name` x `loss_name` steps through: the run (combined
    model, optimizer, augmented train split, checkpoint), the batch loss, the validation pass and the
    mean baseline the head starts at."""
    settings, seed = params.roughness_training, params.seed
    network = settings.network
    device = distributed.training_device(params.device)
    distributed.start(device)
    torch.manual_seed(seed)
    segmentation = build_segmentation_network(network, params.models)
    branch = params.roughness_branch
    model = TerrainModel(segmentation, **asdict(branch))
    scratch = settings.features == "scratch"
    if not scratch:                                # the study: the branch on the trained network's features
        load_weights(segmentation_weights, segmentation, f"{network} network")
        model.freeze_segmentation()
        trained = model.roughness
    else:                                          # Fig. 6: from scratch, without appearance features
        model.train_tap_from_scratch()
        trained = RoughnessPath(model)
    optimizer_settings = getattr(params.optimizers, optimizer_name, None)
    optimizer = build_optimizer(optimizer_name, [p for p in model.parameters() if p.requires_grad], optimizer_settings)
    loss_function = LOSS_FUNCTIONS[loss_name]
    if loss_name == "berhu":
        loss_function = functools.partial(loss_function, fraction=settings.berhu_fraction)
    train_set = RoughnessDataset(roughness_dir, "train", settings.augmentation, seed=seed)
    val_set = RoughnessDataset(roughness_dir, "val")
    taps, val_taps = (None, None) if scratch else (TapCache(model.branch_tap), TapCache(model.branch_tap))
    baseline = mean_baseline(RoughnessDataset(roughness_dir, "train"), val_set)
    model.roughness.start_from_constant(baseline["mean_cm"])   # a fresh run starts at the baseline
    run = roughness_fingerprint(optimizer_name, loss_name, params, roughness_dir, segmentation_weights)

    def batch_loss(learning: torch.nn.Module, batch: tuple) -> torch.Tensor:
        if scratch:                                    # the layers under the tap learn too
            images, roughness, valid = batch
            return loss_function(learning(images), roughness, valid)
        images, roughness, valid, indices, variants = batch
        return loss_function(learning(taps(images, indices, variants)), roughness, valid)   # only the branch learns

    def validate() -> dict:
        predicted, truth, valid = roughness_predictions(model, val_set, taps=val_taps)
        return {"val_rmse": rmse(predicted, truth, valid), "val_rmsle": rmsle(predicted, truth, valid),
                "val_range_ratio": range_ratio(predicted, truth, valid)}

    return (Run(f"{optimizer_name}-{loss_name}", model, trained, optimizer,
                train_set if scratch else SamplesWithVariant(train_set), settings.epochs,
                settings.batch_size, seed, checkpoint_path, run, checkpoint_rule("roughness", settings.checkpoint_rule),
                settings.clip_grad_norm, device, settings.lr_schedule),
            batch_loss, validate, baseline)


def train_roughness(optimizer_name: str, loss_name: str, params: Params | dict, roughness_dir: Path,
                    segmentation_weights: Path, checkpoint_path: Path, progress: bool = True
                    ) -> tuple[TerrainModel, list[dict], dict]:
    """Train the branch with `optimizer_name` x `loss_name`; returns the combined model, the
    per-epoch history and the mean baseline."""
    run, batch_loss, validate, baseline = roughness_run(optimizer_name, loss_name, as_params(params), roughness_dir,
                                                        segmentation_weights, checkpoint_path)
    history = train_epochs(
        run, batch_loss=batch_loss, validate=validate,
        describe=lambda r: (f"val RMSE {r['val_rmse']:.4f} cm (mean baseline {baseline['val_rmse']:.4f}), "
                            f"RMSLE {r['val_rmsle']:.4f}"),
        progress=progress)
    return run.model, history, baseline
