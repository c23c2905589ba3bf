"""Training the roughness module (Sec. III-B, App. B.2.3): the segmentation network's weights are
loaded and frozen, only the branch on its early features learns (or, for Fig. 6, the branch and the
layers under it learn from scratch, without the appearance features), with berHu or Euclidean loss over
the valid pixels and SGD, Adam or RMSProp (Table B.4). Validation RMSE / RMSLE after every epoch,
beside the predict-the-training-mean baseline; checkpoints and resume as for segmentation."""

from __future__ import annotations

import functools
import hashlib
from dataclasses import asdict
from pathlib import Path

import torch

from src.core.config import Params
from src.data.datasets import RoughnessDataset
from src.evaluation.baseline import mean_baseline
from src.evaluation.metrics import range_ratio, rmse, rmsle
from src.evaluation.predictions import roughness_predictions
from src.models.terrain_model import RoughnessPath, TerrainModel
from src.models.trained import build_segmentation_network
from src.train import distributed
from src.train.checkpoint import fingerprint, load_weights
from src.train.checkpoint_rule import checkpoint_rule
from src.train.loop import Run, Task
from src.train.losses import LOSS_FUNCTIONS
from src.train.optimizers import build_optimizer
from src.train.tap_cache import SamplesWithVariant, TapCache


def roughness_fingerprint(optimizer_name: str, loss_name: str, params: Params, roughness_dir: Path,
                          segmentation_weights: Path) -> str:
    """What decides the bytes of training the branch: its settings, the frozen network's weights (by
    sha256), the seed, the device, the data and the code."""
    return fingerprint({"optimizer": asdict(getattr(params.optimizers, optimizer_name)),
                        "loss": loss_name, "training": asdict(params.roughness_training),
                        "branch": asdict(params.roughness_branch), "seed": params.seed, "device": params.device,
                        "segmentation": hashlib.sha256(Path(segmentation_weights).read_bytes()).hexdigest(),
                        "data": (roughness_dir / "stats.json").read_text(encoding="utf-8")})


class RoughnessTask(Task):
    """Training the branch with `optimizer_name` x `loss_name`: the combined model with the frozen
    network at segmentation_weights (or, for Fig. 6, its layers under the tap learning from scratch),
    the optimizer, the augmented train split and the checkpoint; the loss over the valid pixels per
    batch, and the val RMSE / RMSLE per epoch. `baseline`: the predict-the-training-mean baseline,
    where the head starts."""

    def __init__(self, optimizer_name: str, loss_name: str, params: Params, roughness_dir: Path,
                 segmentation_weights: Path, checkpoint_path: Path):
        settings, seed = params.roughness_training, params.seed
        network = settings.network
        device = distributed.training_device(params.device)
        distributed.start(device)
        torch.manual_seed(seed)
        segmentation = build_segmentation_network(network, params.models)
        self.model = TerrainModel(segmentation, **asdict(params.roughness_branch))
        self.scratch = settings.features == "scratch"
        if not self.scratch:                       # the study: the branch on the trained network's features
            load_weights(segmentation_weights, segmentation, f"{network} network")
            self.model.freeze_segmentation()
            trained = self.model.roughness
        else:                                      # Fig. 6: from scratch, without appearance features
            self.model.train_tap_from_scratch()
            trained = RoughnessPath(self.model)
        optimizer = build_optimizer([p for p in self.model.parameters() if p.requires_grad],
                                    getattr(params.optimizers, optimizer_name))
        self.loss_function = LOSS_FUNCTIONS[loss_name]
        if loss_name == "berhu":
            self.loss_function = functools.partial(self.loss_function, fraction=settings.berhu_fraction)
        train_set = RoughnessDataset(roughness_dir, "train", settings.augmentation, seed=seed)
        self.val_set = RoughnessDataset(roughness_dir, "val")
        self.taps, self.val_taps = ((None, None) if self.scratch
                                    else (TapCache(self.model.branch_tap), TapCache(self.model.branch_tap)))
        self.baseline = mean_baseline(RoughnessDataset(roughness_dir, "train"), self.val_set)
        self.model.roughness.start_from_constant(self.baseline["mean_cm"])   # a fresh run starts at the baseline
        self.run = Run(f"{optimizer_name}-{loss_name}", self.model, trained, optimizer,
                       train_set if self.scratch else SamplesWithVariant(train_set), settings.epochs,
                       settings.batch_size, seed, checkpoint_path,
                       roughness_fingerprint(optimizer_name, loss_name, params, roughness_dir, segmentation_weights),
                       checkpoint_rule("roughness", settings.checkpoint_rule), settings.clip_grad_norm, device,
                       settings.lr_schedule)

    def batch_loss(self, trained: torch.nn.Module, batch: list[torch.Tensor]) -> torch.Tensor:
        if self.scratch:                           # the layers under the tap learn too
            images, roughness, valid = batch
            return self.loss_function(trained(images), roughness, valid)
        images, roughness, valid, indices, variants = batch
        return self.loss_function(trained(self.taps(images, indices, variants)), roughness, valid)   # only the branch

    def validate(self) -> dict:
        predicted, truth, valid = roughness_predictions(self.model, self.val_set, taps=self.val_taps)
        return {"val_rmse": rmse(predicted, truth, valid), "val_rmsle": rmsle(predicted, truth, valid),
                "val_range_ratio": range_ratio(predicted, truth, valid)}

    def describe(self, record: dict) -> str:
        return (f"val RMSE {record['val_rmse']:.4f} cm (mean baseline {self.baseline['val_rmse']:.4f}), "
                f"RMSLE {record['val_rmsle']:.4f}")
