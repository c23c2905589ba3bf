"""The CoM policy (Sec. V-C): the majority rule, the deformable classes, hysteresis and the hold time."""

from __future__ import annotations

import copy
from dataclasses import replace

import numpy as np
import pytest
import yaml
from omegaconf import OmegaConf

from src.core.config import PARAMS_FILE, as_settings
from src.core.errors import ConfigError, DataError
from src.data.labels import TERRAIN_LABELS
from src.robot.policy import CoMPolicy, PolicySettings, com_decision, observe, roi_box, with_threshold

ROAD, GRASS, SAND, UNLABELLED = (TERRAIN_LABELS.index(n) for n in ("road_sidewalk", "grass", "sand", "unlabelled"))


@pytest.fixture
def robot(smoke_params) -> dict:
    """The smoke profile's policy at the study's threshold (null there: the deployed model's own)."""
    return {**copy.deepcopy(smoke_params["robot"]), "roughness_threshold_cm": 0.3}


@pytest.fixture
def settings(smoke_settings) -> PolicySettings:
    """The same policy, typed."""
    return replace(smoke_settings.robot, roughness_threshold_cm=0.3)


def frame(rough_share: float, settings: PolicySettings, label: int = ROAD, size: int = 20):
    """A 20x20 ROI with `rough_share` of its pixels just above the threshold, the rest flat."""
    roughness = np.full((size, size), 0.0, np.float32)
    count = round(rough_share * size * size)
    roughness.ravel()[:count] = settings.roughness_threshold_cm + 0.01
    return observe(roughness, np.full((size, size), label, np.uint8), settings)


def states(policy: CoMPolicy, observations) -> list[str]:
    return [policy.step(observation).state for observation in observations]


def test_flat_ground_stays_stretched(settings):
    decisions = [CoMPolicy(settings).step(frame(0.0, settings)) for _ in range(10)]
    assert {d.state for d in decisions} == {"stretched"} and {d.terrain for d in decisions} == {"flat"}
    assert decisions[0].com_height_m == 0.95 and decisions[0].support_polygon_m2 == 0.36


def test_rough_ground_bends_after_confirm_frames(settings):
    policy = CoMPolicy(settings)
    decisions = [policy.step(frame(1.0, settings)) for _ in range(settings.confirm_frames + 2)]
    confirm = settings.confirm_frames
    assert [d.state for d in decisions] == ["stretched"] * (confirm - 1) + ["bent"] * 3
    assert decisions[-1].com_height_m == 0.75 and decisions[-1].support_polygon_m2 == 0.63
    assert all(d.terrain == "rough" for d in decisions) and "lower the CoM" in decisions[confirm - 1].reason


def test_majority_means_strictly_more_than_the_fraction(settings):
    assert settings.majority_fraction == 0.5
    at, above = frame(0.5, settings), frame(0.5 + 1 / 400, settings)
    assert at.rough_fraction == 0.5 and above.rough_fraction > 0.5
    assert set(states(CoMPolicy(settings), [at] * 5)) == {"stretched"}
    assert states(CoMPolicy(settings), [above] * 5)[-1] == "bent"


def test_threshold_is_strict_and_invalid_pixels_do_not_count(settings):
    roughness = np.full((4, 4), settings.roughness_threshold_cm, np.float32)   # at the threshold: not rough
    roughness[0, :3] = np.nan
    observation = observe(roughness, np.full((4, 4), ROAD), settings)
    assert observation.rough_fraction == 0.0
    assert observation.mean_roughness_cm == pytest.approx(settings.roughness_threshold_cm)
    roughness[1:, :] = 1.0                                                        # 12 of 13 valid pixels
    assert observe(roughness, np.full((4, 4), ROAD), settings).rough_fraction == pytest.approx(12 / 13)


def test_a_single_noisy_frame_does_not_toggle(settings):
    policy = CoMPolicy(settings)
    sequence = [frame(0.0, settings)] * 5 + [frame(1.0, settings)] + [frame(0.0, settings)] * 5
    sequence += [frame(1.0, settings)] * (settings.confirm_frames - 1) + [frame(0.0, settings)] * 3
    assert set(states(policy, sequence)) == {"stretched"}


def test_hold_keeps_bent_for_distance_over_speed_frames(settings):
    settings = replace(settings, hold_distance_m=0.2, speed_m_s=0.5, frame_rate_hz=30.0, confirm_frames=2)
    assert settings.hold_frames == 12                          # 0.2 m / 0.5 m/s = 0.4 s = 12 frames at 30 Hz
    policy = CoMPolicy(settings)
    assert states(policy, [frame(1.0, settings)] * 4)[-1] == "bent"
    after = states(policy, [frame(0.0, settings)] * 20)
    assert after == ["bent"] * 12 + ["stretched"] * 8


def test_rough_again_during_the_hold_restarts_it(settings):
    settings = replace(settings, hold_distance_m=0.1, speed_m_s=0.5, frame_rate_hz=30.0, confirm_frames=1)  # 6 frames
    policy = CoMPolicy(settings)
    flat, rough = frame(0.0, settings), frame(1.0, settings)
    got = states(policy, [rough, flat, flat, flat, rough] + [flat] * 8)
    assert got == ["bent"] * 11 + ["stretched"] * 2


def test_zero_hold_stretches_on_the_first_flat_frame(settings):
    settings = replace(settings, hold_distance_m=0.0, confirm_frames=1)
    assert states(CoMPolicy(settings), [frame(1.0, settings), frame(0.0, settings)]) == ["bent", "stretched"]


def test_deformable_classes_bend_whatever_the_roughness(settings):
    """Sand and grass: the class decides (Sec. V), and the decision is the conservative bent."""
    labels = np.full((10, 10), ROAD, np.uint8)
    labels[:6] = GRASS
    labels[6:, :5] = SAND                                           # 80 % deformable
    observation = observe(np.zeros((10, 10), np.float32), labels, settings)
    assert observation.deformable_fraction == pytest.approx(0.8) and observation.rough_fraction == 0.0
    assert observation.class_fractions["grass"] == pytest.approx(0.6)
    assert sum(observation.class_fractions.values()) == pytest.approx(1.0)
    policy = CoMPolicy(settings)
    decisions = [policy.step(observation) for _ in range(settings.confirm_frames)]
    assert decisions[-1].state == "bent" and decisions[-1].terrain == "deformable"
    half = np.full((10, 10), ROAD, np.uint8)
    half[:5] = SAND                                                  # exactly 50 %: not deformable
    assert com_decision(np.zeros((10, 10)), half, settings)["terrain"] == "flat"
    # On grass even a "rough" roughness map is classed deformable: the class decides.
    assert com_decision(np.ones((10, 10)), labels, settings)["terrain"] == "deformable"


def test_unlabelled_pixels_count_in_the_class_shares(settings):
    labels = np.full((2, 2), UNLABELLED)
    assert observe(np.zeros((2, 2)), labels, settings).class_fractions["unlabelled"] == 1.0


def test_com_decision_is_the_one_frame_rule(robot):
    decision = com_decision(np.ones((4, 4)), np.full((4, 4), ROAD), robot)
    assert decision["state"] == "bent" and decision["rough_fraction"] == 1.0 and decision["com_height_m"] == 0.75


def test_reset_goes_back_to_stretched(settings):
    policy = CoMPolicy(settings)
    states(policy, [frame(1.0, settings)] * 5)
    policy.reset()
    assert policy.step(frame(0.0, settings)).state == "stretched"


def test_roi_box_is_the_reference_scaled(settings):
    assert roi_box((256, 512), settings) == (64, 64, 192, 384)
    assert roi_box((128, 256), settings) == (32, 32, 96, 192)
    assert roi_box((512, 1024), settings) == (128, 128, 384, 768)
    top, left, height, width = roi_box((44, 88), settings)
    assert (top + height, left + width) == (44, 77) and (height, width) == (33, 66)
    for shape in ((43, 85), (7, 13), (1, 1), (301, 97)):
        top, left, height, width = roi_box(shape, settings)
        assert height >= 1 and width >= 1 and top + height <= shape[0] and left + width <= shape[1]
        assert top + height == shape[0]                           # the bottom crop stays at the bottom


@pytest.mark.parametrize("form", [dict, OmegaConf.create], ids=["dict", "DictConfig"])
@pytest.mark.parametrize(("key", "value"), [
    ("roughness_threshold_cm", -0.1), ("roughness_threshold_cm", "high"), ("majority_fraction", 1.0),
    ("majority_fraction", -0.5), ("deformable_fraction", 2), ("deformable_classes", ["mud"]),
    ("confirm_frames", 0), ("confirm_frames", 2.5), ("hold_distance_m", -1), ("speed_m_s", 0),
    ("frame_rate_hz", 0), ("reference_frame", [256]), ("roi", {"top": 200, "left": 0, "height": 192, "width": 10}),
    ("roi", {"top": 0, "left": 0}), ("states", {"stretched": {"com_height_m": 0.9, "support_polygon_m2": 0.3}}),
])
def test_bad_settings_name_the_key(robot, key, value, form):
    robot[key] = value
    with pytest.raises(ConfigError, match=rf"^config key robot\.{key}\b") as raised:
        as_settings(PolicySettings, form(robot), "robot")
    assert "\n" not in str(raised.value)


@pytest.mark.parametrize("form", [dict, OmegaConf.create], ids=["dict", "DictConfig"])
def test_missing_key_and_inverted_states_are_config_errors(robot, form):
    broken = {k: v for k, v in robot.items() if k != "speed_m_s"}
    with pytest.raises(ConfigError, match=r"^config key robot\.speed_m_s: (missing|is not set)"):
        as_settings(PolicySettings, form(broken), "robot")
    robot["states"] = {"stretched": {"com_height_m": 0.7, "support_polygon_m2": 0.36},
                       "bent": {"com_height_m": 0.75, "support_polygon_m2": 0.63}}
    with pytest.raises(ConfigError, match=r"^config key robot\.states\.bent"):
        as_settings(PolicySettings, form(robot), "robot")


@pytest.mark.parametrize(("change", "key", "problem"), [
    (lambda robot: robot["roi"].update(extra=1), "robot.roi.extra", "unknown key"),
    (lambda robot: robot.update(extra=1), "robot.extra", "unknown key"),
    (lambda robot: robot["states"]["bent"].update(extra=1), "robot.states.bent.extra", "unknown key"),
    (lambda robot: robot.update(confirm_frames="many"), "robot.confirm_frames", "'many'"),
    (lambda robot: robot["roi"].update(top="high"), "robot.roi.top", "'high'"),
    (lambda robot: robot["states"]["bent"].update(com_height_m=-0.1), "robot.states.bent.com_height_m",
     "must be > 0.0"),
])
@pytest.mark.parametrize("form", [dict, OmegaConf.create], ids=["dict", "DictConfig"])
def test_unknown_keys_and_wrong_types_are_one_error_naming_the_full_path(robot, change, key, problem, form):
    change(robot)
    with pytest.raises(ConfigError) as raised:
        as_settings(PolicySettings, form(robot), "robot")
    assert raised.value.key == key and str(raised.value).startswith(f"config key {key}: ")
    assert problem in raised.value.problem and "\n" not in str(raised.value)
    with pytest.raises(ConfigError) as again:                    # the public com_decision makes the same check
        com_decision(np.zeros((4, 4)), np.zeros((4, 4), np.uint8), form(robot))
    assert str(again.value) == str(raised.value)


def test_com_decision_takes_a_dict_config_a_dict_or_the_settings():
    """The committed params.yaml's `robot` (its threshold set) as OmegaConf loads it, as yaml loads it,
    and as PolicySettings."""
    config = OmegaConf.load(PARAMS_FILE).robot
    plain = yaml.safe_load(PARAMS_FILE.read_text(encoding="utf-8"))["robot"]
    config.roughness_threshold_cm = plain["roughness_threshold_cm"] = 0.3
    typed = as_settings(PolicySettings, plain, "robot")
    assert isinstance(typed, PolicySettings) and as_settings(PolicySettings, typed, "robot") is typed
    assert as_settings(PolicySettings, config, "robot") == typed
    rng, seen = np.random.default_rng(3), set()
    for _ in range(5):                             # near the majority rule, so that both states come out
        roughness = rng.uniform(0.0, 2.0 * typed.roughness_threshold_cm, (48, 96)).astype(np.float32)
        labels = rng.integers(0, len(TERRAIN_LABELS), (48, 96)).astype(np.uint8)
        expected = com_decision(roughness, labels, typed)
        assert com_decision(roughness, labels, config) == expected
        assert com_decision(roughness, labels, plain) == expected
        seen.add(expected["state"])
    assert seen == {"stretched", "bent"}
    assert OmegaConf.to_container(config) == plain                # nothing was changed in place


def test_a_null_threshold_takes_the_models_calibrated_one(settings):
    unset = replace(settings, roughness_threshold_cm=None)
    calibration = {"threshold_cm": 0.0815, "cut_cm": 0.3, "rule": "Youden"}
    settings, threshold = with_threshold(unset, {"roughness_threshold": calibration}, "models/deployed/model.pt")
    assert settings.roughness_threshold_cm == 0.0815
    assert threshold == {"cm": 0.0815, "source": "calibrated on the val split (models/deployed/model.pt)",
                         "calibration": calibration}
    by_hand, threshold = with_threshold(replace(unset, roughness_threshold_cm=0.2),
                                        {"roughness_threshold": calibration}, "model.pt")
    assert by_hand.roughness_threshold_cm == 0.2 and threshold == {"cm": 0.2, "source": "robot.roughness_threshold_cm"}


@pytest.mark.parametrize("metadata", [{}, {"roughness_threshold": {"threshold_cm": "high"}},
                                      {"roughness_threshold": {"threshold_cm": float("nan")}}])
def test_a_null_threshold_without_a_calibrated_model_is_one_line_naming_the_model(robot, settings, metadata):
    robot["roughness_threshold_cm"] = None
    with pytest.raises(DataError, match=r"^old/model.pt: holds no calibrated roughness threshold .* set "
                                        r"robot.roughness_threshold_cm$"):
        with_threshold(replace(settings, roughness_threshold_cm=None), metadata, "old/model.pt")
    with pytest.raises(ConfigError, match="^config key robot.roughness_threshold_cm: is null"):
        com_decision(np.zeros((4, 4)), np.zeros((4, 4), np.uint8), robot)
