"""Stage traverse: the synthetic drive, its ground truth, the stage on a tiny deployed model, the
metrics (which must be able to fail) and determinism."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from src.config import as_params, as_settings
from src.errors import ConfigError
from src.models import build_model
from src.models.deployed import deployed_metadata, save_deployed
from src.robot.drive import DriveSettings, build_drive, reference_states, score_drive, wrong_state
from src.robot.policy import CoMPolicy, Decision, policy_settings
from stages.traverse import traverse

SEGMENTS = [
    {"name": "approach", "terrain": "flat", "material": "asphalt", "length_m": 0.4, "height_std_cm": 0.05},
    {"name": "rough patch", "terrain": "rough", "material": "stone", "length_m": 0.4, "height_std_cm": 3.7},
    {"name": "after rough", "terrain": "flat", "material": "asphalt", "length_m": 0.5, "height_std_cm": 0.05},
    {"name": "grass", "terrain": "deformable", "material": "grass", "length_m": 0.3, "height_std_cm": 1.0},
    {"name": "exit", "terrain": "flat", "material": "asphalt", "length_m": 0.4, "height_std_cm": 0.05},
]


@pytest.fixture
def params(smoke_params) -> dict:
    """Smoke params with a short drive (2 m) and a 0.2 m hold (12 frames at 0.5 m/s, 30 Hz)."""
    chosen = copy.deepcopy(smoke_params)
    chosen["traverse"]["segments"] = copy.deepcopy(SEGMENTS)
    chosen["robot"]["hold_distance_m"] = 0.2
    return chosen


@pytest.fixture
def deployed(params, tmp_path):
    """An untrained deployed model at smoke width, as stage export_model writes it."""
    torch.manual_seed(3)
    model = build_model(f"{params['model']}_roughness", 6, **params["models"][params["model"]],
                        **params["roughness_branch"]).eval()
    path = tmp_path / "models/deployed/model.pt"
    save_deployed(path, model, deployed_metadata(as_params(params)))
    return path


def run(params, deployed, root, policy=None) -> tuple[list[dict], dict]:
    traverse(params, model_path=deployed, output=root / "traverse", metrics=root / "metrics/traverse.json",
             policy=policy)
    lines = (root / "traverse/decisions.jsonl").read_text().splitlines()
    return [json.loads(line) for line in lines], json.loads((root / "metrics/traverse.json").read_text())


def test_drive_frames_follow_the_segments_with_their_ground_truth(params):
    robot = policy_settings(params["robot"])
    settings = as_settings(DriveSettings, params["traverse"], "traverse")
    drive = build_drive(settings, robot, seed=0)
    height, width = settings.frame_size
    step_px = robot.speed_m_s / robot.frame_rate_hz * 1000 / settings.mm_per_pixel
    assert len(drive) == int((len(drive.ground) - height) // step_px) + 1
    assert len(drive.ground) == sum(round(s["length_m"] * 1000 / settings.mm_per_pixel) for s in SEGMENTS)
    assert np.all(np.diff(drive.positions) >= 2)
    frame = drive.frame(0)
    assert frame.shape == (height, width, 3) and frame.dtype == np.uint8
    assert np.array_equal(frame[-1], drive.ground[0])                  # nearest ground at the bottom
    truths = [drive.truth(i) for i in range(len(drive))]
    order = [t.segment for i, t in enumerate(truths) if i == 0 or t.segment != truths[i - 1].segment]
    assert order == [s["name"] for s in SEGMENTS]                      # every segment, in order, once
    assert truths[0].coverage == 1.0 and truths[0].terrain == "flat"
    rough = [t for t in truths if t.segment == "rough patch"]
    assert {t.terrain for t in rough} == {"rough"} and min(t.coverage for t in rough) < 1.0
    assert max(t.coverage for t in rough) == 1.0


def test_rough_segments_show_their_relief(params):
    robot = policy_settings(params["robot"])
    drive = build_drive(as_settings(DriveSettings, params["traverse"], "traverse"), robot, seed=0)
    rows = np.cumsum([round(s["length_m"] * 1000 / drive.settings.mm_per_pixel) for s in SEGMENTS])
    gray = drive.ground.astype(np.float64).mean(axis=2)
    detail = np.abs(np.diff(gray, axis=1))
    assert detail[rows[0]:rows[1]].mean() > 2 * detail[:rows[0]].mean()


def test_drive_is_deterministic_and_follows_the_seed(params):
    robot = policy_settings(params["robot"])
    settings = as_settings(DriveSettings, params["traverse"], "traverse")
    first, again, other = (build_drive(settings, robot, seed).ground for seed in (0, 0, 1))
    assert np.array_equal(first, again) and not np.array_equal(first, other)


@pytest.mark.parametrize(("key", "value", "named"), [
    ("frame_size", [4, 8], "traverse.frame_size"), ("mm_per_pixel", 0, "traverse.mm_per_pixel"),
    ("albedo_contrast", 1.5, "traverse.albedo_contrast"), ("light", [0, 0, -1], "traverse.light"),
    ("segments", [], "traverse.segments"),
    ("segments", [{**SEGMENTS[0], "terrain": "icy"}], r"traverse.segments\[0\].terrain"),
    ("segments", [{**SEGMENTS[0], "material": "lava"}], r"traverse.segments\[0\].material"),
    ("segments", [{**SEGMENTS[0], "length_m": -1}], r"traverse.segments\[0\].length_m"),
])
@pytest.mark.parametrize("form", [dict, OmegaConf.create], ids=["dict", "DictConfig"])
def test_bad_traverse_settings_name_the_key(params, key, value, named, form):
    params["traverse"][key] = value
    with pytest.raises(ConfigError, match=rf"^config key {named}\b") as raised:
        as_settings(DriveSettings, form(params["traverse"]), "traverse")
    assert "\n" not in str(raised.value)


def test_a_drive_shorter_than_a_frame_is_a_config_error(params):
    params["traverse"]["segments"] = [{**SEGMENTS[0], "length_m": 0.05}]
    with pytest.raises(ConfigError, match="traverse.segments"):
        build_drive(as_settings(DriveSettings, params["traverse"], "traverse"), policy_settings(params["robot"]), 0)


def test_stage_writes_one_line_per_frame_and_the_metrics(params, deployed, tmp_path):
    records, metrics = run(params, deployed, tmp_path)
    robot = policy_settings(params["robot"])
    drive = build_drive(as_settings(DriveSettings, params["traverse"], "traverse"), robot, 0)
    assert len(records) == len(drive) == metrics["frames"]
    assert [r["frame"] for r in records] == list(range(len(drive)))
    first = records[0]
    assert set(first) == {"frame", "segment", "truth", "truth_coverage", "observation", "decision", "expected_state"}
    assert set(first["observation"]) >= {"rough_fraction", "deformable_fraction", "mean_roughness_cm",
                                         "class_fractions", "roughness_cm_median"}
    assert set(first["decision"]) == {"state", "com_height_m", "support_polygon_m2", "terrain", "reason"}
    assert {r["truth"] for r in records} == {"flat", "rough", "deformable"}
    assert set(metrics) >= {"wrong_state_frames", "wrong_state", "toggles", "expected_toggles", "switches",
                            "missed_switches", "hold_frames", "roughness_threshold_cm", "roughness_by_terrain",
                            "terrain_accuracy", "frame_size", "roi"}
    assert metrics["hold_frames"] == 12 and metrics["frame_size"] == params["traverse"]["frame_size"]
    assert metrics["wrong_state_frames"] == sum(metrics["wrong_state"].values())
    assert [s["from"] + ">" + s["to"] for s in metrics["switches"]] == [
        "flat>rough", "rough>flat", "flat>deformable", "deformable>flat"]
    assert [s["expected_latency_frames"] for s in metrics["switches"]] == [2, 12, 2, 12]
    assert set(metrics["roughness_by_terrain"]) == {"flat", "rough", "deformable"}


class NeverSwitches(CoMPolicy):
    def step(self, observation):
        return Decision("stretched", 0.95, 0.36, "flat", "never switches")


def test_a_policy_that_never_switches_gets_wrong_state_frames(params, deployed, tmp_path):
    never = NeverSwitches(policy_settings(params["robot"]))
    records, metrics = run(params, deployed, tmp_path, policy=never)
    assert metrics["toggles"] == 0 and metrics["missed_switches"] == 2
    non_flat_after_confirm = sum(1 for r in records if r["expected_state"] == "bent")
    assert metrics["wrong_state_frames"] == non_flat_after_confirm > 30
    assert metrics["wrong_state"]["stretched_in_hold"] == 2 * 12


def test_scores_of_hand_made_runs(params):
    settings = policy_settings({**params["robot"], "confirm_frames": 2, "hold_distance_m": 0.1})  # hold 6
    truths = ["flat"] * 5 + ["rough"] * 5 + ["flat"] * 10
    expected = reference_states(truths, settings)
    assert expected == ["stretched"] * 6 + ["bent"] * 10 + ["stretched"] * 4

    def records(states):
        return [{"truth": t, "expected_state": e, "decision": {"state": s, "terrain": t},
                 "observation": {"roughness_cm_median": 0.0, "roughness_cm_p95": 0.0}}
                for t, e, s in zip(truths, expected, states, strict=True)]

    perfect = score_drive(records(expected), settings)
    assert perfect["wrong_state_frames"] == 0 and perfect["toggles"] == perfect["expected_toggles"] == 2
    assert [s["latency_frames"] for s in perfect["switches"]] == [1, 6]
    bent = score_drive(records(["bent"] * 20), settings)
    assert bent["wrong_state"] == {"stretched_on_rough": 0, "stretched_in_hold": 0, "bent_on_flat": 5 + 4}
    assert bent["missed_switches"] == 1
    early = score_drive(records(["stretched"] * 6 + ["bent"] * 5 + ["stretched"] * 9), settings)
    assert early["wrong_state"]["stretched_in_hold"] == 5 and early["wrong_state_frames"] == 5
    assert wrong_state("bent", "stretched", "rough") is None         # bending sooner than the confirm window


def test_stage_output_is_deterministic(params, deployed, tmp_path):
    run(params, deployed, tmp_path / "one")
    run(params, deployed, tmp_path / "two")
    for name in ("traverse/decisions.jsonl", "metrics/traverse.json"):
        assert (tmp_path / "one" / name).read_bytes() == (tmp_path / "two" / name).read_bytes()
