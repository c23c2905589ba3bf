"""Stage train_roughness (matrix optimizer x loss): data/roughness + models/seg/<network> ->
models/rough/<optimizer>-<loss>/."""

from __future__ import annotations

import argparse
from pathlib import Path

from src.stage import run_stage
from src.train import distributed
from src.train.outputs import write_training_outputs
from src.train.roughness import train_roughness

ROUGHNESS = Path("data/roughness")


def make_stage(optimizer: str, loss: str):
    def stage(params: dict) -> None:
        name = f"{optimizer}-{loss}"
        output, checkpoint = Path("models/rough") / name, Path("checkpoints/rough") / name / "last.pt"
        weights = Path("models/seg") / params["roughness_training"]["network"] / "model.pt"
        model, history, baseline = train_roughness(optimizer, loss, params, ROUGHNESS, weights, checkpoint)
        if not distributed.is_main_process():
            return
        write_training_outputs(output, model, history,
                               {"network": params["roughness_training"]["network"], "optimizer": optimizer,
                                "loss": loss, "branch": params["roughness_branch"]}, {"mean_baseline": baseline})
        last = history[-1]
        print(f"train_roughness: wrote {output}/model.pt, history.tsv, summary.json; "
              f"val RMSE {last['val_rmse']:.4f} cm (mean baseline {baseline['val_rmse']:.4f}), "
              f"RMSLE {last['val_rmsle']:.4f}")
    return stage


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--optimizer", required=True, choices=["sgd", "adam", "rmsprop"])
    parser.add_argument("--loss", required=True, choices=["berhu", "euclidean"])
    arguments = parser.parse_args()
    name = f"{arguments.optimizer}-{arguments.loss}"
    run_stage(f"train_roughness {name}", make_stage(arguments.optimizer, arguments.loss))
