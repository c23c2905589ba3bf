"""A course through a camera looking ahead and down (src/robot/camera.py) and the benchmark that sets
it beside the top-down drive (benchmarks/drive_camera.py)."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
import torch
import yaml

from src.core.config import as_params, as_settings
from src.deploy.deployed import deployed_metadata, save_deployed
from src.models import build_model
from src.robot.camera import GroundCamera, PerspectiveDrive
from src.robot.drive import DriveSettings, build_drive
from src.robot.policy import PolicySettings

SEGMENTS = [
    {"name": "approach", "terrain": "flat", "material": "asphalt", "length_m": 0.6, "height_std_cm": 0.05},
    {"name": "stones", "terrain": "rough", "material": "stone", "length_m": 0.6, "height_std_cm": 5.0},
    {"name": "exit", "terrain": "flat", "material": "asphalt", "length_m": 0.6, "height_std_cm": 0.05},
]


@pytest.fixture
def params(smoke_params) -> dict:
    chosen = copy.deepcopy(smoke_params)
    chosen["traverse"]["courses"] = [{"name": "short", "seed": 0, "light": [0.4, -0.5, 1.0], "exposure": 1.0,
                                      "segments": SEGMENTS}]
    chosen["robot"]["roughness_threshold_cm"] = 0.3
    return chosen


@pytest.fixture
def top_down(params):
    settings = as_settings(DriveSettings, params["traverse"], "traverse")
    return build_drive(settings, settings.courses[0], as_settings(PolicySettings, params["robot"], "robot"))


def test_a_camera_looking_straight_down_over_one_frame_is_the_top_down_drive(top_down):
    straight = PerspectiveDrive(top_down, GroundCamera(near_width=1.0, far_row=0.0, depth=1.0))
    assert len(straight) == len(top_down)
    for index in range(0, len(top_down), 7):
        assert np.array_equal(straight.frame(index), top_down.frame(index))
        assert straight.truth(index) == top_down.truth(index)


def test_the_camera_sees_further_ahead_and_magnifies_the_near_ground(top_down):
    camera = PerspectiveDrive(top_down, GroundCamera())
    assert len(camera) < len(top_down)                 # the last positions' windows run past the strip
    frame = camera.frame(3)
    assert frame.shape == top_down.frame(3).shape and frame.dtype == np.uint8
    assert np.array_equal(frame, camera.frame(3))
    first_rough = [next(i for i in range(len(drive)) if drive.truth(i).terrain == "rough")
                   for drive in (top_down, camera)]
    assert first_rough[1] < first_rough[0]             # the ROI reaches the stones earlier
    near, far = camera.sx[-1], camera.sx[0]            # the bottom row sees about the middle near_width of it
    assert near[-1] - near[0] == pytest.approx(GroundCamera().near_width * (len(near) - 1), rel=0.01)
    assert far[-1] - far[0] > 0.95 * (len(far) - 1)


@pytest.mark.parametrize("camera", [{"near_width": 0.0}, {"far_row": 1.0}, {"depth": 0.5}])
def test_a_camera_outside_its_range_is_refused(camera):
    with pytest.raises(ValueError, match="near_width in"):
        GroundCamera(**camera)


def test_the_benchmark_scores_both_views_of_every_course(params, tmp_path, capsys):
    from benchmarks.drive_camera import main

    torch.manual_seed(3)
    model = build_model(f"{params['model']}_roughness", 6, **params["models"][params["model"]],
                        **params["roughness_branch"]).eval()
    save_deployed(tmp_path / "model.pt", model, deployed_metadata(as_params(params)))
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))
    result = main(["--model", str(tmp_path / "model.pt"), "--params", str(tmp_path / "params.yaml"),
                   "--out", str(tmp_path / "camera.json")])
    assert json.loads((tmp_path / "camera.json").read_text()) == result
    assert [(row["course"], row["view"]) for row in result["courses"]] == [("short", "top-down"), ("short", "camera")]
    assert result["threshold_cm"] == 0.3 and result["camera"] == {"near_width": 0.625, "far_row": 0.15, "depth": 2.0}
    for row in result["courses"]:
        assert row["frames"] > 0 and sum(row["causes"].values()) == row["wrong_state_frames"]
    assert "| short | camera |" in capsys.readouterr().out
