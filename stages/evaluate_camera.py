"""Stage evaluate_camera: models/seg/{segnet,enet} on the held-out camera split (data.camera_root) ->
metrics/camera.json (src/evaluation/camera.py; its shape: src/core/outputs.py CameraMetrics)."""

from __future__ import annotations

from src.core import outputs, paths
from src.core.config import Params
from src.core.stage import run_stage
from src.evaluation.camera import camera_split, evaluate_camera
from src.evaluation.files import rounded


def stage(params: Params) -> None:
    split = camera_split(params)
    metrics = evaluate_camera(params, paths.MODELS, split)
    outputs.write_output(paths.CAMERA_METRICS, outputs.CameraMetrics, rounded(metrics))
    for line in split.describe():
        print(f"evaluate_camera: read {line}")
    print(f"evaluate_camera: wrote {paths.CAMERA_METRICS}")
    for network, modes in metrics["models"].items():
        print(f"evaluate_camera: {network:8s} mIoU {modes['without_threshold']['mean_iou']:.4f} "
              f"(with the threshold {modes['with_threshold']['mean_iou']:.4f}), class-average accuracy "
              f"{modes['without_threshold']['class_average_accuracy']:.4f}")


if __name__ == "__main__":
    run_stage("evaluate_camera", stage)
