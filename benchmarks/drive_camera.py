"""Whether the top-down drive stands for the robot's camera: every course, top-down and seen ahead-down.

    python -m benchmarks.drive_camera [--model models/deployed/model.pt] [--near-width 0.625]
                                      [--far-row 0.15] [--depth 2] [--out reports/benchmarks/drive_camera.json]

Stage traverse renders each course top-down, at the roughness patches' scale. The robot's camera
(Sec. V-B) looks ahead and down: the near ground magnified, the far ground foreshortened. This runs
each course of params.yaml both ways through the deployed model and the same policy (the threshold
it carries, robot.roughness_threshold_cm when set) and scores both as stage traverse does
(src/robot/scoring.py). The camera is src/robot/camera.py, the held-out camera split's map with one
fixed pose (the middle of camera_split.near_width and far_row by default). The segmentation and the
branch are the deployed ones, trained on neither view's drives. Where the two views' scores agree,
the top-down drive stands for the camera; where they do not, the drive must be rendered as the
camera sees it."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import torch

from benchmarks.common import REPOSITORY, add_out_option, argument_parser, machine, one_line, shown
from src.core import paths
from src.core.atomic import write_json
from src.core.config import load_params
from src.deploy.deployed import load_deployed
from src.robot.camera import GroundCamera, PerspectiveDrive
from src.robot.drive import build_drive, run_and_score
from src.robot.policy import CoMPolicy, with_threshold

KEPT = ("frames", "wrong_state_frames", "wrong_state_share", "causes", "missed_switches",
        "bent_latency_excess_frames", "deformable_seen_share", "terrain_accuracy", "targets")


def main(argv: list[str] | None = None) -> dict:
    parser = argument_parser("drive_camera", __doc__)
    parser.add_argument("--model", type=Path, default=REPOSITORY / paths.DEPLOYED / "model.pt")
    camera_defaults = GroundCamera()
    parser.add_argument("--near-width", type=float, default=camera_defaults.near_width)
    parser.add_argument("--far-row", type=float, default=camera_defaults.far_row)
    parser.add_argument("--depth", type=float, default=camera_defaults.depth)
    parser.add_argument("--params", type=Path, default=REPOSITORY / "params.yaml")
    add_out_option(parser, "drive_camera")
    args = parser.parse_args(argv)
    try:
        camera = GroundCamera(args.near_width, args.far_row, args.depth)
    except ValueError as error:
        parser.error(str(error))
    params = load_params(args.params)
    model, metadata = load_deployed(args.model)
    settings, threshold = with_threshold(params.robot, metadata, str(args.model))
    result = {**machine(torch.get_num_threads()), "model": shown(args.model), "threshold_cm": threshold["cm"],
              "camera": asdict(camera), "courses": []}
    print("| course | view | frames | wrong-state frames | missed switches | worst switch into bent | "
          "deformable seen so | terrain seen right |\n|---|---|---|---|---|---|---|---|")
    for course in params.traverse.courses:
        top_down = build_drive(params.traverse, course, settings)
        for view, drive in (("top-down", top_down), ("camera", PerspectiveDrive(top_down, camera))):
            torch.manual_seed(params.seed)
            _, scores = run_and_score(drive, model, CoMPolicy(settings), params.inference.confidence_threshold,
                                      params.traverse.batch_size)      # scored as stage traverse scores it
            scores = {key: scores[key] for key in KEPT}
            result["courses"].append({"course": course.name, "view": view, **scores})
            seen = scores["deformable_seen_share"]
            print(f"| {course.name} | {view} | {scores['frames']} | {scores['wrong_state_frames']} "
                  f"({100 * scores['wrong_state_share']:.1f} %) | {scores['missed_switches']} | "
                  f"{scores['bent_latency_excess_frames']} | {'-' if seen is None else f'{100 * seen:.1f} %'} | "
                  f"{100 * scores['terrain_accuracy']:.1f} % |", flush=True)
    write_json(args.out, result)
    return result


if __name__ == "__main__":
    with one_line("drive_camera"):
        main()
