"""Stage traverse: the deployed model and the CoM policy over every course (Sec. V-C, Figs. 9/10).

models/deployed/model.pt sees each frame's ROI (src/robot/drive.py renders each course of
traverse.courses); src/robot/policy.py decides stretched or bent, at robot.roughness_threshold_cm or,
when that is null, the threshold export_model calibrated on the val split. Writes
traverse/<course>.jsonl (one line per frame, with why its state is wrong) and metrics/traverse.json
(per course: wrong-state frames by kind and cause, switch latency, toggles, the roughness the model
predicted per ground-truth terrain, the targets met). The report draws the first course's timeline."""

from __future__ import annotations

from pathlib import Path

from src.core import paths
from src.core.atomic import atomic_directory
from src.core.config import Params, as_params
from src.core.outputs import write_lines, write_output
from src.deploy.deployed import load_deployed
from src.robot.drive import build_drive, run_and_score
from src.robot.policy import CoMPolicy, roi_box, with_threshold
from src.robot.records import FrameRecord, TraverseMetrics, course_decisions

MODEL = paths.DEPLOYED / "model.pt"


def traverse(params: Params | dict, model_path: Path = MODEL, output: Path = paths.TRAVERSE,
             metrics: Path = paths.TRAVERSE_METRICS, policy: type[CoMPolicy] = CoMPolicy) -> dict:
    """Every course through the model and a fresh `policy`; returns metrics/traverse.json's payload."""
    import torch

    params = as_params(params)
    drive_settings = params.traverse
    model, metadata = load_deployed(model_path)
    settings, threshold = with_threshold(params.robot, metadata, Path(model_path).as_posix())
    scores = {"roughness_threshold": threshold, "majority_fraction": settings.majority_fraction,
              "deformable_fraction": settings.deformable_fraction, "confirm_frames": settings.confirm_frames,
              "hold_frames": settings.hold_frames, "hold_distance_m": settings.hold_distance_m,
              "speed_m_s": settings.speed_m_s, "frame_rate_hz": settings.frame_rate_hz,
              "states": {name: {"com_height_m": posture.com_height_m, "support_polygon_m2": posture.support_polygon_m2}
                         for name, posture in settings.states.items()},
              "frame_size": list(drive_settings.frame_size),
              "roi": list(roi_box(drive_settings.frame_size, settings)),
              "course_order": [course.name for course in drive_settings.courses], "courses": {}}
    with atomic_directory(output) as staging:
        for course in drive_settings.courses:
            drive = build_drive(drive_settings, course, settings)
            torch.manual_seed(params.seed)
            records, scores["courses"][course.name] = run_and_score(
                drive, model, policy(settings), params.inference.confidence_threshold, drive_settings.batch_size)
            write_lines(course_decisions(course.name, staging), FrameRecord, records)
    write_output(metrics, TraverseMetrics, scores)
    print(f"traverse: threshold {threshold['cm']:g} cm ({threshold['source']}); ROI {scores['roi'][2]}x"
          f"{scores['roi'][3]} of {drive_settings.frame_size[0]}x{drive_settings.frame_size[1]} frames")
    for name in scores["course_order"]:
        course = scores["courses"][name]
        missed = [key for key, ok in course["targets"].items() if not ok]
        print(f"traverse: {name}: {course['frames']} frames, wrong-state {course['wrong_state_frames']} "
              f"({100 * course['wrong_state_share']:.1f} %: {course['causes']}), missed switches "
              f"{course['missed_switches']}, toggles {course['toggles']} (reference {course['expected_toggles']}); "
              f"targets {'met' if not missed else 'missed: ' + ', '.join(missed)}")
    return scores


if __name__ == "__main__":
    from src.core.stage import run_stage

    run_stage("traverse", traverse)
