"""Stage train_segmentation (foreach network): data/terrain -> models/seg/<network>/."""

from __future__ import annotations

import argparse
from pathlib import Path

from src.atomic import atomic_directory, write_json, write_text
from src.stage import run_stage
from src.train import distributed
from src.train.checkpoint import save_weights
from src.train.history import history_tsv
from src.train.segmentation import train_segmentation

TERRAIN = Path("data/terrain")


def make_stage(network: str):
    def stage(params: dict) -> None:
        output, checkpoint = Path("models/seg") / network, Path("checkpoints/seg") / network / "last.pt"
        model, history = train_segmentation(network, params, TERRAIN, checkpoint)
        if not distributed.is_main_process():
            return
        with atomic_directory(output) as staging:
            save_weights(staging / "model.pt", model, network=network, num_classes=model.num_classes,
                         model_settings=params["models"][network])
            write_text(staging / "history.tsv", history_tsv(history))
            write_json(staging / "summary.json", {"network": network, **history[-1]})
        last = history[-1]
        print(f"train_segmentation: wrote {output}/model.pt, history.tsv, summary.json; val mIoU "
              f"{last['val_mean_iou']:.4f}, class-average accuracy {last['val_class_average_accuracy']:.4f}")
    return stage


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--network", required=True, choices=["segnet", "enet"])
    network = parser.parse_args().network
    distributed.start()
    run_stage(f"train_segmentation {network}", make_stage(network))
