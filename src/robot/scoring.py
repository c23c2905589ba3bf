"""How a drive went (Sec. V-C): the reference states, each frame's account of a wrong state, and
one course's metrics against the application's targets.

The reference is the same policy fed the ground truth, so a wrong state always traces back to a
frame seen wrong: at that frame (the segmentation or the roughness), or earlier, carried by the
policy's confirm window or hold (docs/robot.md, "The targets, and why a frame is wrong")."""

from __future__ import annotations

import numpy as np

from src.robot.policy import TERRAINS, CoMPolicy, Observation, PolicySettings
from src.robot.records import CAUSES

# The application's targets on every course (docs/robot.md).
TARGET_WRONG_SHARE = 0.02          # wrong-state frames, of all frames
TARGET_LATENCY_FRAMES = 3          # a switch into bent at most this many frames after the reference's
TARGET_DEFORMABLE_SEEN = 0.90      # deformable frames seen as deformable


def rounded(value: float, digits: int = 6) -> float:
    """A float cut to `digits` significant digits: stable, short JSON."""
    return float(f"{value:.{digits}g}")


def oracle_observation(terrain: str) -> Observation:
    """What a perfect model would report for ground-truth `terrain` (the reference run)."""
    return Observation(rough_fraction=1.0 if terrain == "rough" else 0.0,
                       deformable_fraction=1.0 if terrain == "deformable" else 0.0,
                       mean_roughness_cm=0.0, class_fractions={})


def reference_states(truths: list[str], settings: PolicySettings) -> list[str]:
    """The states of the policy fed the ground truth: what the robot should do, hysteresis and hold included."""
    policy = CoMPolicy(settings)
    return [policy.step(oracle_observation(terrain)).state for terrain in truths]


def wrong_state(state: str, expected: str, truth: str) -> str | None:
    """Why `state` is wrong at a frame ("stretched_on_rough", "stretched_in_hold", "bent_on_flat"), or None.

    Expected is the reference run's state. Bent on rough or deformable ground is never wrong (sooner
    than the reference's confirm window is safe); stretched there after the window is unsafe,
    stretched on flat ground inside the hold leaves the wheels on the patch (Sec. V-C), bent on flat
    ground outside the hold costs energy (Fig. 10)."""
    if state == expected or (state == "bent" and truth != "flat"):
        return None
    if state == "stretched":
        return "stretched_on_rough" if truth != "flat" else "stretched_in_hold"
    return "bent_on_flat"


def frame_causes(records: list[dict]) -> list[str | None]:
    """Each frame's cause of a wrong state (None where the state is right), from its own account:

    - "segmentation": the frame was seen wrong and sand/grass is on one side (the classes decide there);
    - "roughness_threshold": rough seen as flat or the reverse, although the frame's ROI median lies
      beyond every median of the other terrain's whole frames (ROI on one segment) on this drive: a
      threshold between them exists;
    - "roughness_branch": the same, where the medians of the two terrains overlap there;
    - "policy_carry": the frame was seen right as far as the policy tells (flat or not flat); its
      state follows an earlier frame through the confirm window or the hold.

    At the default majority share (0.5) the ROI median stands for the frame: more than half of its
    pixels above the threshold puts the median above it."""
    medians = {terrain: [r["observation"]["roughness_cm_median"] for r in records
                         if r["truth"] == terrain and r["truth_coverage"] == 1.0] for terrain in ("flat", "rough")}
    causes = []
    for record in records:
        truth, seen = record["truth"], record["decision"]["terrain"]
        if wrong_state(record["decision"]["state"], record["expected_state"], truth) is None:
            causes.append(None)
        elif (seen == "flat") == (truth == "flat"):
            causes.append("policy_carry")
        elif "deformable" in (seen, truth):
            causes.append("segmentation")
        else:
            median = record["observation"]["roughness_cm_median"]
            others = medians["flat" if truth == "rough" else "rough"]
            beyond = median > max(others, default=-np.inf) if truth == "rough" else median < min(others, default=np.inf)
            causes.append("roughness_threshold" if beyond else "roughness_branch")
    return causes


def switches(truths: list[str], states: list[str], expected: list[str]) -> list[dict]:
    """Each ground-truth change of flat vs not flat, with the frames until ours and the reference follow."""
    changes = [i for i in range(1, len(truths)) if (truths[i] == "flat") != (truths[i - 1] == "flat")]
    found = []
    for number, change in enumerate(changes):
        end = changes[number + 1] if number + 1 < len(changes) else len(truths)
        target = "stretched" if truths[change] == "flat" else "bent"

        def first(sequence: list[str], change: int = change, end: int = end, target: str = target) -> int | None:
            return next((i - change for i in range(change, end) if sequence[i] == target), None)

        found.append({"frame": change, "from": truths[change - 1], "to": truths[change], "target_state": target,
                      "latency_frames": first(states), "expected_latency_frames": first(expected)})
    return found


def roughness_by_terrain(records: list[dict]) -> dict:
    """The ROI roughness the model predicted on each ground-truth terrain, and what it was seen as."""
    by_terrain = {}
    for terrain in TERRAINS:
        medians = [r["observation"]["roughness_cm_median"] for r in records if r["truth"] == terrain]
        p95 = [r["observation"]["roughness_cm_p95"] for r in records if r["truth"] == terrain]
        observed = [r["decision"]["terrain"] for r in records if r["truth"] == terrain]
        if medians:
            by_terrain[terrain] = {
                "frames": len(medians),
                "median_cm": {"min": rounded(min(medians)), "median": rounded(float(np.median(medians))),
                              "max": rounded(max(medians))},
                "p95_cm_median": rounded(float(np.median(p95))),
                "seen_as": {name: observed.count(name) for name in TERRAINS}}
    return by_terrain


def score_course(records: list[dict], seed: int) -> dict:
    """One course of metrics/traverse.json (src/robot/records.py, CourseMetrics). `records` carry their
    "cause" (frame_causes)."""
    states = [record["decision"]["state"] for record in records]
    expected = [record["expected_state"] for record in records]
    truths = [record["truth"] for record in records]
    kinds = {"stretched_on_rough": 0, "stretched_in_hold": 0, "bent_on_flat": 0}
    for state, want, truth in zip(states, expected, truths, strict=True):
        reason = wrong_state(state, want, truth)
        if reason:
            kinds[reason] += 1
    causes = {name: sum(record["cause"] == name for record in records) for name in CAUSES}
    changes = switches(truths, states, expected)
    missed = sum(s["latency_frames"] is None and s["expected_latency_frames"] is not None for s in changes)
    excess = [s["latency_frames"] - s["expected_latency_frames"] for s in changes if s["target_state"] == "bent"
              and s["latency_frames"] is not None and s["expected_latency_frames"] is not None]
    deformable = [r["decision"]["terrain"] == "deformable" for r in records if r["truth"] == "deformable"]
    frames, wrong = len(records), sum(kinds.values())
    worst = max(max(excess), 0) if excess else None
    seen_share = rounded(sum(deformable) / len(deformable)) if deformable else None
    return {"seed": seed, "frames": frames, "wrong_state_frames": wrong,
            "wrong_state_share": rounded(wrong / frames) if frames else 0.0, "wrong_state": kinds, "causes": causes,
            "toggles": sum(a != b for a, b in zip(states, states[1:], strict=False)),
            "expected_toggles": sum(a != b for a, b in zip(expected, expected[1:], strict=False)),
            "missed_switches": missed, "switches": changes, "bent_latency_excess_frames": worst,
            "terrain_accuracy": rounded(sum(r["decision"]["terrain"] == r["truth"] for r in records) / frames)
            if frames else 0.0,
            "deformable_seen_share": seen_share, "roughness_by_terrain": roughness_by_terrain(records),
            "targets": {"wrong_state_share": frames > 0 and wrong <= TARGET_WRONG_SHARE * frames,
                        "no_missed_switch": missed == 0,
                        "bent_latency": worst is None or worst <= TARGET_LATENCY_FRAMES,
                        "deformable_seen": seen_share is None or seen_share >= TARGET_DEFORMABLE_SEEN}}
