"""Stage train_roughness (matrix optimizer x loss): data/roughness + models/seg/<network> ->
models/rough/<optimizer>-<loss>/."""

from __future__ import annotations

import argparse

from src.core import paths
from src.core.config import Params
from src.core.config.training import LOSSES, OPTIMIZERS
from src.core.stage import run_stage
from src.train import distributed
from src.train.jobs import roughness_job


def make_stage(optimizer: str, loss: str):
    def stage(params: Params) -> None:
        output = paths.roughness_model(optimizer, loss)
        weights = paths.segmentation_model(params.roughness_training.network) / "model.pt"
        last, baseline = roughness_job(optimizer, loss, params, paths.ROUGHNESS, weights, output,
                                       paths.training_checkpoint(output))
        if distributed.is_main_process():
            print(f"train_roughness: wrote {output}/model.pt, history.tsv, summary.json; "
                  f"val RMSE {last['val_rmse']:.4f} cm (mean baseline {baseline['val_rmse']:.4f}), "
                  f"RMSLE {last['val_rmsle']:.4f}")
    return stage


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--optimizer", required=True, choices=OPTIMIZERS)
    parser.add_argument("--loss", required=True, choices=LOSSES)
    arguments = parser.parse_args()
    name = f"{arguments.optimizer}-{arguments.loss}"
    run_stage(f"train_roughness {name}", make_stage(arguments.optimizer, arguments.loss))
