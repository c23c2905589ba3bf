"""Stage pretrain (foreach task and network): data/raw -> models/pretrained/<task>/<network>/, the
stand-in initial weights of App. C.1 (src/train/pretraining.py)."""

from __future__ import annotations

import argparse

from src.core import paths
from src.core.config import Params
from src.core.config.models import TRAINED_NETWORKS
from src.core.stage import run_stage
from src.data.source_tasks import SOURCE_TASKS
from src.train.pretraining import pretrain


def make_stage(task: str, network: str):
    def stage(params: Params) -> None:
        output = paths.pretrained_model(task, network)
        summary = pretrain(network, task, params, paths.TERRAIN / "val" / "index.csv", output,
                           paths.CHECKPOINTS / "pretrained" / task / network / "last.pt")
        images = summary["images"]
        print(f"pretrain: wrote {output}/model.pt, history.tsv, summary.json; {network} on {task} "
              f"({summary['num_classes']} classes, {images['train']} train / {images['val']} val photos, "
              f"{images['terrain_val_left_out']} of the terrain val split left out): epoch {summary['epoch']} kept, "
              f"val mIoU {summary['val_mean_iou']:.4f}, pixel accuracy {summary['val_pixel_accuracy']:.4f}")
    return stage


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--task", required=True, choices=SOURCE_TASKS)
    parser.add_argument("--network", required=True, choices=TRAINED_NETWORKS)
    arguments = parser.parse_args()
    run_stage(f"pretrain {arguments.task} {arguments.network}", make_stage(arguments.task, arguments.network))
