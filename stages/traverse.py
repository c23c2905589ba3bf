"""Stage traverse: the deployed model and the CoM policy over a synthetic drive (Sec. V-C, Figs. 9/10).

models/deployed/model.pt sees each frame's ROI (src/robot/drive.py renders flat -> rough -> flat, grass
and sand); src/robot/policy.py decides stretched or bent. Writes traverse/decisions.jsonl (one line per
frame) and metrics/traverse.json (wrong-state frames, switch latency, toggles, the roughness the model
predicted per ground-truth terrain). The timeline figure is the report's, made from the JSONL."""

from __future__ import annotations

from pathlib import Path

from src import paths
from src.atomic import atomic_directory
from src.config import Params, as_params
from src.models.deployed import load_deployed
from src.outputs import FrameRecord, TraverseMetrics, write_lines, write_output
from src.robot.drive import build_drive, run_drive, score_drive
from src.robot.policy import CoMPolicy

MODEL = paths.DEPLOYED / "model.pt"


def traverse(params: Params | dict, model_path: Path = MODEL, output: Path = paths.TRAVERSE,
             metrics: Path = paths.TRAVERSE_METRICS, policy: CoMPolicy | None = None) -> dict:
    import torch

    params = as_params(params)
    settings, drive_settings = params.robot, params.traverse
    drive = build_drive(drive_settings, settings, params.seed)
    model, _ = load_deployed(model_path)
    torch.manual_seed(params.seed)
    records = run_drive(drive, model, policy or CoMPolicy(settings), params.inference.confidence_threshold,
                        drive_settings.batch_size)
    scores = score_drive(records, settings)
    scores["frame_size"], scores["roi"] = list(drive_settings.frame_size), list(drive.roi)
    with atomic_directory(output) as staging:
        write_lines(staging / "decisions.jsonl", FrameRecord, records)
    write_output(metrics, TraverseMetrics, scores)
    flat = scores["roughness_by_terrain"].get("flat", {}).get("median_cm", {})
    rough = scores["roughness_by_terrain"].get("rough", {}).get("median_cm", {})
    print(f"traverse: {len(records)} frames of {drive_settings.frame_size[0]}x{drive_settings.frame_size[1]} "
          f"(ROI {drive.roi[2]}x{drive.roi[3]}); wrong-state frames {scores['wrong_state_frames']}, toggles "
          f"{scores['toggles']} (reference {scores['expected_toggles']}), missed switches {scores['missed_switches']}; "
          f"ROI median roughness flat {flat.get('median')} cm, rough {rough.get('median')} cm vs threshold "
          f"{settings.roughness_threshold_cm} cm")
    return scores


if __name__ == "__main__":
    from src.stage import run_stage

    run_stage("traverse", traverse)
