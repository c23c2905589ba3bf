"""metrics/headline.json: the few numbers `dvc metrics show` prints, each equal to the detailed file's."""

from __future__ import annotations

from src.core import outputs
from src.core.config import as_params
from src.report.headline import Headline, headline
from tests.report.test_report import write_report_inputs


def test_each_headline_number_is_the_one_in_its_detailed_file(tmp_path):
    payloads = write_report_inputs(tmp_path)
    params = as_params(payloads["params"])
    numbers = headline(tmp_path, params)
    outputs.check(Headline, numbers, "metrics/headline.json")
    segmentation, camera = payloads["metrics/segmentation.json"], payloads["metrics/camera.json"]
    for network in ("segnet", "enet"):
        scores = segmentation["models"][network]["with_threshold"]
        assert numbers[network] == {"mean_iou": scores["mean_iou"],
                                    "class_average_accuracy": scores["class_average_accuracy"],
                                    "camera_mean_iou": camera["models"][network]["with_threshold"]["mean_iou"]}
    roughness = payloads["metrics/roughness.json"]
    branch = roughness["models"][roughness["selected"]]["rmse"]
    assert numbers["roughness"]["rmse_cm"] == branch
    assert numbers["roughness"]["rmse_over_baseline"] == round(branch / roughness["baseline"]["rmse"], 4)
    crop = f"{params.robot.roi.height}x{params.robot.roi.width}"
    records = [r for r in payloads["metrics/timing.json"]["records"] if r["model"].endswith("_roughness")]
    assert numbers["fps"] == {model: max((r["fps"] for r in records if r["model"] == model and r["size"] == crop),
                                         default=None) for model in {r["model"] for r in records}}
    courses = payloads["metrics/traverse.json"]["courses"]
    assert numbers["robot"]["missed_switches"] == sum(course["missed_switches"] for course in courses.values())
    assert list(numbers["robot"]["wrong_state_share"]) == payloads["metrics/traverse.json"]["course_order"]
