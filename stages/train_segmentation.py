"""Stage train_segmentation (foreach network): data/terrain -> models/seg/<network>/."""

from __future__ import annotations

import argparse

from src.core import paths
from src.core.config import Params
from src.core.config.models import TRAINED_NETWORKS
from src.core.stage import run_stage
from src.train import distributed
from src.train.jobs import segmentation_job


def make_stage(network: str):
    def stage(params: Params) -> None:
        output = paths.segmentation_model(network)
        last = segmentation_job(network, params, paths.TERRAIN, output, paths.training_checkpoint(output))
        if distributed.is_main_process():
            print(f"train_segmentation: wrote {output}/model.pt, history.tsv, summary.json; val mIoU "
                  f"{last['val_mean_iou']:.4f}, class-average accuracy {last['val_class_average_accuracy']:.4f}")
    return stage


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--network", required=True, choices=TRAINED_NETWORKS)
    network = parser.parse_args().network
    run_stage(f"train_segmentation {network}", make_stage(network))
