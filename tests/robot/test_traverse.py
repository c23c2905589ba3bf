"""Stage traverse: the synthetic courses, their ground truth, the stage on a tiny deployed model, the
threshold it applies, the metrics (which must be able to fail) and determinism."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from src.core.config import as_params, as_settings
from src.core.config.robot import Course, Segment
from src.core.errors import ConfigError, DataError
from src.deploy.deployed import deployed_metadata, save_deployed
from src.models import build_model
from src.robot.drive import DriveSettings, build_drive
from src.robot.policy import CoMPolicy, Decision, PolicySettings
from src.robot.scoring import frame_causes, reference_states, score_course, wrong_state
from stages.traverse import traverse

SEGMENTS = [
    {"name": "approach", "terrain": "flat", "material": "asphalt", "length_m": 0.4, "height_std_cm": 0.05},
    {"name": "rough patch", "terrain": "rough", "material": "stone", "length_m": 0.4, "height_std_cm": 3.7},
    {"name": "after rough", "terrain": "flat", "material": "asphalt", "length_m": 0.5, "height_std_cm": 0.05},
    {"name": "grass", "terrain": "deformable", "material": "grass", "length_m": 0.3, "height_std_cm": 1.0},
    {"name": "exit", "terrain": "flat", "material": "asphalt", "length_m": 0.4, "height_std_cm": 0.05},
]


def course(segments: list[dict], name: str = "short", seed: int = 0, **changes) -> dict:
    return {"name": name, "seed": seed, "light": [0.4, -0.5, 1.0], "exposure": 1.0,
            "segments": copy.deepcopy(segments), **changes}


@pytest.fixture
def params(smoke_params) -> dict:
    """Smoke params with a short drive (2 m), a 0.2 m hold (12 frames at 0.5 m/s, 30 Hz) and the
    study's threshold set by hand (the deployed fixture holds no calibration)."""
    chosen = copy.deepcopy(smoke_params)
    chosen["traverse"]["courses"] = [course(SEGMENTS)]
    chosen["robot"]["hold_distance_m"] = 0.2
    chosen["robot"]["roughness_threshold_cm"] = 0.3
    return chosen


def drive_of(params, index: int = 0):
    settings = as_settings(DriveSettings, params["traverse"], "traverse")
    return build_drive(settings, settings.courses[index], as_settings(PolicySettings, params["robot"], "robot"))


def save_model(params, path, **extra):
    """An untrained deployed model at smoke width, as stage export_model writes it (`extra` metadata)."""
    torch.manual_seed(3)
    model = build_model(f"{params['model']}_roughness", 6, **params["models"][params["model"]],
                        **params["roughness_branch"]).eval()
    save_deployed(path, model, {**deployed_metadata(as_params(params)), **extra})
    return path


@pytest.fixture
def deployed(params, tmp_path):
    return save_model(params, tmp_path / "models/deployed/model.pt")


def run(params, deployed, root, policy=CoMPolicy, course_name="short") -> tuple[list[dict], dict]:
    traverse(params, model_path=deployed, output=root / "traverse", metrics=root / "metrics/traverse.json",
             policy=policy)
    lines = (root / f"traverse/{course_name}.jsonl").read_text().splitlines()
    return [json.loads(line) for line in lines], json.loads((root / "metrics/traverse.json").read_text())


def test_drive_frames_follow_the_segments_with_their_ground_truth(params):
    robot = as_settings(PolicySettings, params["robot"], "robot")
    settings = as_settings(DriveSettings, params["traverse"], "traverse")
    drive = drive_of(params)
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
    drive = drive_of(params)
    rows = np.cumsum([round(s["length_m"] * 1000 / drive.settings.mm_per_pixel) for s in SEGMENTS])
    gray = drive.ground.astype(np.float64).mean(axis=2)
    detail = np.abs(np.diff(gray, axis=1))
    assert detail[rows[0]:rows[1]].mean() > 2 * detail[:rows[0]].mean()


def test_drive_is_deterministic_and_follows_the_seed_light_and_exposure(params):
    params["traverse"]["courses"] = [course(SEGMENTS, "a"), course(SEGMENTS, "b"), course(SEGMENTS, "c", seed=1),
                                     course(SEGMENTS, "d", light=[-0.4, 0.5, 1.0]), course(SEGMENTS, "e", exposure=0.5)]
    first, again, seeded, lit, darker = (drive_of(params, index).ground for index in range(5))
    assert np.array_equal(first, again)
    assert not np.array_equal(first, seeded) and not np.array_equal(first, lit)
    assert darker.mean() < 0.6 * first.mean()


@pytest.mark.parametrize(("key", "value", "named"), [
    ("frame_size", [4, 8], "traverse.frame_size"), ("mm_per_pixel", 0, "traverse.mm_per_pixel"),
    ("albedo_contrast", 1.5, "traverse.albedo_contrast"), ("courses", [], "traverse.courses"),
    ("courses", [course(SEGMENTS, light=[0, 0, -1])], r"traverse.courses\[0\].light"),
    ("courses", [course(SEGMENTS, exposure=9.0)], r"traverse.courses\[0\].exposure"),
    ("courses", [course([])], r"traverse.courses\[0\].segments"),
    ("courses", [course([{**SEGMENTS[0], "terrain": "icy"}])], r"traverse.courses\[0\].segments\[0\].terrain"),
    ("courses", [course([{**SEGMENTS[0], "material": "lava"}])], r"traverse.courses\[0\].segments\[0\].material"),
    ("courses", [course([{**SEGMENTS[0], "length_m": -1}])], r"traverse.courses\[0\].segments\[0\].length_m"),
    ("courses", [course(SEGMENTS), course(SEGMENTS)], r"traverse.courses\[1\].name"),
])
@pytest.mark.parametrize("form", [dict, OmegaConf.create], ids=["dict", "DictConfig"])
def test_bad_traverse_settings_name_the_key(params, key, value, named, form):
    params["traverse"][key] = value
    with pytest.raises(ConfigError, match=rf"^config key {named}\b") as raised:
        as_settings(DriveSettings, form(params["traverse"]), "traverse")
    assert "\n" not in str(raised.value)


def test_a_segment_no_frame_can_see_is_refused_when_the_params_are_composed(params):
    params["traverse"]["courses"] = [course(SEGMENTS), course([*SEGMENTS[:2], {**SEGMENTS[2], "length_m": 0.09}], "b")]
    with pytest.raises(ConfigError, match=r"^config key traverse.courses\[1\].segments\[2\].length_m: 0.09 m is "
                                          r"not more than half the ground under the ROI \(0.099 m of 33 rows"):
        as_params(params)


def test_a_drive_shorter_than_a_frame_is_a_config_error(params):
    settings = as_settings(DriveSettings, params["traverse"], "traverse")
    short = Course(**{**course([]), "segments": [Segment(**{**SEGMENTS[0], "length_m": 0.1})]})
    with pytest.raises(ConfigError, match="traverse.courses.short.segments: the drive .* is shorter than one frame"):
        build_drive(settings, short, as_settings(PolicySettings, params["robot"], "robot"))


def test_stage_writes_one_line_per_frame_and_the_metrics(params, deployed, tmp_path):
    params["traverse"]["courses"].append(course(SEGMENTS[::-1], "reversed", seed=5))
    records, metrics = run(params, deployed, tmp_path)
    drive = drive_of(params)
    assert metrics["course_order"] == ["short", "reversed"] and set(metrics["courses"]) == {"short", "reversed"}
    assert (tmp_path / "traverse/reversed.jsonl").is_file()
    assert metrics["courses"]["reversed"]["seed"] == 5
    assert metrics["roughness_threshold"] == {"cm": 0.3, "source": "robot.roughness_threshold_cm"}
    metrics = {**metrics, **metrics["courses"]["short"]}
    assert len(records) == len(drive) == metrics["frames"]
    assert [r["frame"] for r in records] == list(range(len(drive)))
    first = records[0]
    assert set(first) == {"frame", "segment", "truth", "truth_coverage", "observation", "decision", "expected_state",
                          "cause"}
    assert set(first["observation"]) >= {"rough_fraction", "deformable_fraction", "mean_roughness_cm",
                                         "class_fractions", "roughness_cm_median"}
    assert set(first["decision"]) == {"state", "com_height_m", "support_polygon_m2", "terrain", "reason"}
    assert {r["truth"] for r in records} == {"flat", "rough", "deformable"}
    assert set(metrics) >= {"wrong_state_frames", "wrong_state", "causes", "toggles", "expected_toggles", "switches",
                            "missed_switches", "hold_frames", "roughness_threshold", "roughness_by_terrain",
                            "terrain_accuracy", "frame_size", "roi", "targets"}
    assert sum(metrics["causes"].values()) == metrics["wrong_state_frames"] == sum(r["cause"] is not None
                                                                                  for r in records)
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
    records, metrics = run(params, deployed, tmp_path, policy=NeverSwitches)
    metrics = metrics["courses"]["short"]
    assert metrics["toggles"] == 0 and metrics["missed_switches"] == 2
    assert not metrics["targets"]["wrong_state_share"] and not metrics["targets"]["no_missed_switch"]
    non_flat_after_confirm = sum(1 for r in records if r["expected_state"] == "bent")
    assert metrics["wrong_state_frames"] == non_flat_after_confirm > 30
    assert metrics["wrong_state"]["stretched_in_hold"] == 2 * 12


def test_scores_of_hand_made_runs(params):
    settings = as_settings(PolicySettings, {**params["robot"], "confirm_frames": 2, "hold_distance_m": 0.1},
                           "robot")  # hold 6
    truths = ["flat"] * 5 + ["rough"] * 5 + ["flat"] * 10
    expected = reference_states(truths, settings)
    assert expected == ["stretched"] * 6 + ["bent"] * 10 + ["stretched"] * 4

    def records(states):
        made = [{"truth": t, "truth_coverage": 1.0, "expected_state": e, "decision": {"state": s, "terrain": t},
                 "observation": {"roughness_cm_median": 0.0, "roughness_cm_p95": 0.0}}
                for t, e, s in zip(truths, expected, states, strict=True)]
        return [{**record, "cause": cause} for record, cause in zip(made, frame_causes(made), strict=True)]

    perfect = score_course(records(expected), seed=0)
    assert perfect["wrong_state_frames"] == 0 and perfect["toggles"] == perfect["expected_toggles"] == 2
    assert [s["latency_frames"] for s in perfect["switches"]] == [1, 6]
    bent = score_course(records(["bent"] * 20), seed=0)
    assert bent["wrong_state"] == {"stretched_on_rough": 0, "stretched_in_hold": 0, "bent_on_flat": 5 + 4}
    assert bent["missed_switches"] == 1
    early = score_course(records(["stretched"] * 6 + ["bent"] * 5 + ["stretched"] * 9), seed=0)
    assert early["wrong_state"]["stretched_in_hold"] == 5 and early["wrong_state_frames"] == 5
    assert wrong_state("bent", "stretched", "rough") is None         # bending sooner than the confirm window


def test_stage_output_is_deterministic(params, deployed, tmp_path):
    run(params, deployed, tmp_path / "one")
    run(params, deployed, tmp_path / "two")
    for name in ("traverse/short.jsonl", "metrics/traverse.json"):
        assert (tmp_path / "one" / name).read_bytes() == (tmp_path / "two" / name).read_bytes()


def test_a_null_threshold_runs_at_the_models_calibrated_one(params, tmp_path):
    params["robot"]["roughness_threshold_cm"] = None
    calibration = {"rule": "Youden", "cut_cm": 0.3, "threshold_cm": 0.0815, "true_positive_rate": 0.9,
                   "false_positive_rate": 0.2, "pixels": 100, "pixels_above_cut": 10,
                   "predicted_median_cm": {"above_cut": 0.2, "below_cut": 0.03}}
    model = save_model(params, tmp_path / "calibrated.pt", roughness_threshold=calibration)
    _, metrics = run(params, model, tmp_path)
    source = f"calibrated on the val split ({model.as_posix()})"
    assert metrics["roughness_threshold"] == {"cm": 0.0815, "source": source, "calibration": calibration}


def test_a_null_threshold_and_a_model_without_one_writes_nothing(params, deployed, tmp_path):
    params["robot"]["roughness_threshold_cm"] = None
    with pytest.raises(DataError, match=r"model.pt: holds no calibrated roughness threshold"):
        run(params, deployed, tmp_path)
    assert not (tmp_path / "traverse").exists() and not (tmp_path / "metrics").exists()
