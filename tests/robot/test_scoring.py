"""The per-frame account of a drive (src/robot/scoring.py) on hand-built drives whose answers are worked
out by hand: which frames are in the wrong state, why, and the course's switches and targets."""

from __future__ import annotations

from dataclasses import replace

import pytest

from src.robot.scoring import frame_causes, reference_states, score_course

TRUTHS = ["flat"] * 4 + ["rough"] * 5 + ["flat"] * 6 + ["deformable"] * 4 + ["flat"] * 6


@pytest.fixture
def settings(smoke_settings):
    """Confirm 2 frames, hold 3 (0.05 m at 0.5 m/s and 30 Hz)."""
    return replace(smoke_settings.robot, roughness_threshold_cm=0.1, confirm_frames=2, hold_distance_m=0.05,
                   speed_m_s=0.5, frame_rate_hz=30.0)


def drive(settings, seen: dict[int, str], medians: dict[int, float]) -> list[dict]:
    """Records of a drive over TRUTHS where the model saw `seen` at some frames (else the truth) and
    predicted `medians` (else 0.3 cm on rough ground, 0.02 elsewhere); our states are the policy's on
    what was seen, the expected ones the policy's on the truth."""
    terrains = [seen.get(index, truth) for index, truth in enumerate(TRUTHS)]
    ours, expected = reference_states(terrains, settings), reference_states(TRUTHS, settings)
    records = [{"frame": index, "truth": truth, "truth_coverage": 1.0, "expected_state": expected[index],
                "decision": {"state": ours[index], "terrain": terrains[index]},
                "observation": {"roughness_cm_median": medians.get(index, 0.3 if truth == "rough" else 0.02),
                                "roughness_cm_p95": 0.5}}
               for index, truth in enumerate(TRUTHS)]
    return [{**record, "cause": cause} for record, cause in zip(records, frame_causes(records), strict=True)]


def test_a_threshold_too_high_a_weak_branch_and_a_missed_class_are_told_apart(settings):
    # rough frames 4, 6, 7 seen flat: 4 is inside the confirm window anyway, 6 predicted 0.08 cm (above every flat
    # frame's median, 0.04 at most: a lower threshold would have caught it), 7 predicted 0.03 (below a flat frame's);
    # sand/grass frame 16 seen flat.
    records = drive(settings, {4: "flat", 6: "flat", 7: "flat", 16: "flat"}, {2: 0.04, 4: 0.03, 6: 0.08, 7: 0.03})
    causes = {record["frame"]: record["cause"] for record in records if record["cause"]}
    assert causes == {5: "policy_carry", 6: "roughness_threshold", 7: "roughness_branch", 8: "policy_carry",
                      9: "policy_carry", 10: "policy_carry", 11: "policy_carry", 16: "segmentation",
                      17: "policy_carry"}
    metrics = score_course(records, seed=7)
    assert metrics["seed"] == 7 and metrics["frames"] == 25 and metrics["wrong_state_frames"] == 9
    assert metrics["wrong_state"] == {"stretched_on_rough": 6, "stretched_in_hold": 3, "bent_on_flat": 0}
    assert metrics["causes"] == {"segmentation": 1, "roughness_threshold": 1, "roughness_branch": 1,
                                 "policy_carry": 6}
    assert [(s["frame"], s["latency_frames"], s["expected_latency_frames"]) for s in metrics["switches"]] == [
        (4, None, 1), (9, 0, 3), (15, 3, 1), (19, 3, 3)]
    assert metrics["missed_switches"] == 1 and metrics["bent_latency_excess_frames"] == 2
    assert metrics["deformable_seen_share"] == 0.75 and metrics["wrong_state_share"] == 0.36
    assert metrics["targets"] == {"wrong_state_share": False, "no_missed_switch": False, "bent_latency": True,
                                  "deformable_seen": False}


@pytest.mark.parametrize(("rough_median", "cause"), [(0.3, "roughness_threshold"), (0.1, "roughness_branch")])
def test_flat_ground_seen_rough_is_the_thresholds_where_every_rough_frame_predicts_more(settings, rough_median,
                                                                                         cause):
    # flat frames 23 and 24 predicted 0.12 cm and seen rough: the robot bends at 24 (confirm 2)
    records = drive(settings, {23: "rough", 24: "rough"}, {23: 0.12, 24: 0.12, 6: rough_median})
    assert [(record["frame"], record["cause"]) for record in records if record["cause"]] == [(24, cause)]
    metrics = score_course(records, seed=0)
    assert metrics["wrong_state"] == {"stretched_on_rough": 0, "stretched_in_hold": 0, "bent_on_flat": 1}
    assert metrics["missed_switches"] == 0 and metrics["bent_latency_excess_frames"] == 0


def test_a_change_while_the_hold_runs_is_no_missed_switch(settings):
    """rough -> 2 flat frames (shorter than the hold of 3) -> sand: the reference never stretches in the
    gap, so ours staying bent there is right and not a missed switch."""
    truths = ["flat"] * 3 + ["rough"] * 4 + ["flat"] * 2 + ["deformable"] * 4 + ["flat"] * 5
    expected = reference_states(truths, settings)
    records = [{"frame": i, "truth": t, "truth_coverage": 1.0, "expected_state": e,
                "decision": {"state": e, "terrain": t},
                "observation": {"roughness_cm_median": 0.0, "roughness_cm_p95": 0.0}, "cause": None}
               for i, (t, e) in enumerate(zip(truths, expected, strict=True))]
    metrics = score_course(records, seed=0)
    gap = metrics["switches"][1]
    assert (gap["from"], gap["to"], gap["latency_frames"], gap["expected_latency_frames"]) == ("rough", "flat", None,
                                                                                              None)
    assert metrics["switches"][2]["expected_latency_frames"] == 0            # still bent when the sand starts
    assert metrics["missed_switches"] == 0 and metrics["wrong_state_frames"] == 0
    assert all(metrics["targets"].values())


def test_rough_seen_as_sand_is_no_segmentation_error_for_the_policy(settings):
    """The policy tells flat from not flat only: rough ground seen as sand/grass bends the robot as well,
    so a frame inside that confirm window is carried, not the segmentation's."""
    records = drive(settings, {4: "deformable"}, {})
    assert [(record["frame"], record["cause"]) for record in records if record["cause"]] == []
    records = drive(settings, {5: "flat", 6: "deformable"}, {5: 0.25})
    assert {record["frame"]: record["cause"] for record in records if record["cause"]} == {
        5: "roughness_threshold", 6: "policy_carry"}


@pytest.mark.parametrize(("coverage", "cause"), [(1.0, "roughness_branch"), (0.6, "roughness_threshold")])
def test_edge_frames_do_not_decide_between_the_threshold_and_the_branch(settings, coverage, cause):
    """Flat frame 3 predicts 0.2 cm, above rough frames 5 and 6 (seen flat at 0.08 cm): on flat ground
    no threshold separates them (the branch), but half on the stone it is left out (the threshold)."""
    records = drive(settings, {5: "flat", 6: "flat"}, {5: 0.08, 6: 0.08, 3: 0.2})
    records[3]["truth_coverage"] = coverage
    causes = frame_causes(records)
    assert (causes[5], causes[6], causes[7]) == (cause, cause, "policy_carry")
