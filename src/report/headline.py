"""The study's headline numbers in one small file, metrics/headline.json, the one file dvc.yaml declares as
metrics (so that `dvc metrics show` and `dvc metrics diff` read at a glance): each network's val mean IoU
and class-average accuracy (App. D.3, with the confidence rule) and its mean IoU on the held-out camera
split, the deployed roughness branch's val RMSE against the mean baseline (Table B.4), each course's share
of frames in the wrong state and the missed switches (Sec. V-C), and each network with its branch at its
best frame rate at the robot's crop (Sec. V-B). Everything else stays in the detailed files the report reads."""

from __future__ import annotations

from pathlib import Path

from typing_extensions import TypedDict

from src.core import outputs, paths
from src.core.config import Params
from src.core.config.models import TRAINED_NETWORKS
from src.robot.records import TraverseMetrics
from src.sizes import size_text


@outputs.output
class NetworkHeadline(TypedDict):
    mean_iou: float
    class_average_accuracy: float
    camera_mean_iou: float


@outputs.output
class RoughnessHeadline(TypedDict):
    rmse_cm: float
    baseline_rmse_cm: float
    rmse_over_baseline: float


@outputs.output
class RobotHeadline(TypedDict):
    wrong_state_share: dict[str, float]        # course -> share of its frames
    missed_switches: outputs.Count             # over every course


@outputs.output
class Headline(TypedDict):
    segnet: NetworkHeadline
    enet: NetworkHeadline
    roughness: RoughnessHeadline
    robot: RobotHeadline
    fps: dict[str, float | None]               # each timed network with its branch -> best fps at the robot's crop
                                               # (None: not timed at that size)


def headline(root: Path, params: Params) -> dict:
    """The headline of the metrics files under `root` (a workspace after evaluate, evaluate_camera, benchmark
    and traverse); the robot's crop is robot.roi's size."""
    segmentation = outputs.read_output(root, paths.SEGMENTATION_METRICS.as_posix(), outputs.SegmentationMetrics)
    camera = outputs.read_output(root, paths.CAMERA_METRICS.as_posix(), outputs.CameraMetrics)
    roughness = outputs.read_output(root, paths.ROUGHNESS_METRICS.as_posix(), outputs.RoughnessMetrics)
    timing = outputs.read_output(root, paths.TIMING.as_posix(), outputs.Timing)
    traverse = outputs.read_output(root, paths.TRAVERSE_METRICS.as_posix(), TraverseMetrics)
    networks = {network: {"mean_iou": scores["with_threshold"]["mean_iou"],
                          "class_average_accuracy": scores["with_threshold"]["class_average_accuracy"],
                          "camera_mean_iou": camera["models"][network]["with_threshold"]["mean_iou"]}
                for network, scores in segmentation["models"].items()}
    branch, baseline = roughness["models"][roughness["selected"]]["rmse"], roughness["baseline"]["rmse"]
    crop = size_text((params.robot.roi.height, params.robot.roi.width))
    fps: dict[str, float | None] = {}
    for record in (record for record in timing["records"] if record["model"].endswith("_roughness")):
        fps.setdefault(record["model"], None)
        if record["size"] == crop:
            fps[record["model"]] = max(fps[record["model"]] or 0.0, record["fps"])
    courses = traverse["courses"]
    robot = {"wrong_state_share": {name: courses[name]["wrong_state_share"] for name in traverse["course_order"]},
             "missed_switches": sum(course["missed_switches"] for course in courses.values())}
    return {**{network: networks[network] for network in TRAINED_NETWORKS},
            "roughness": {"rmse_cm": branch, "baseline_rmse_cm": baseline,
                          "rmse_over_baseline": round(branch / baseline, 4)},
            "robot": robot, "fps": fps}
