"""Stage train_segmentation (foreach network): data/terrain -> models/seg/<network>/."""

from __future__ import annotations

import argparse
from pathlib import Path

from src.stage import run_stage
from src.train import distributed
from src.train.outputs import write_training_outputs
from src.train.segmentation import train_segmentation

TERRAIN = Path("data/terrain")


def make_stage(network: str):
    def stage(params: dict) -> None:
        output, checkpoint = Path("models/seg") / network, Path("checkpoints/seg") / network / "last.pt"
        model, history = train_segmentation(network, params, TERRAIN, checkpoint)
        if not distributed.is_main_process():
            return
        write_training_outputs(output, model, history, {"network": network, "num_classes": model.num_classes,
                                                        "model_settings": params["models"][network]})
        last = history[-1]
        print(f"train_segmentation: wrote {output}/model.pt, history.tsv, summary.json; val mIoU "
              f"{last['val_mean_iou']:.4f}, class-average accuracy {last['val_class_average_accuracy']:.4f}")
    return stage


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--network", required=True, choices=["segnet", "enet"])
    network = parser.parse_args().network
    run_stage(f"train_segmentation {network}", make_stage(network))
