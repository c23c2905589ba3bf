"""Stage traverse: the deployed model and the CoM policy over a synthetic drive (Sec. V-C, Figs. 9/10).

models/deployed/model.pt sees each frame's ROI (src/robot/drive.py renders flat -> rough -> flat, grass
and sand); src/robot/policy.py decides stretched or bent. Writes traverse/decisions.jsonl (one line per
frame) and metrics/traverse.json (wrong-state frames, switch latency, toggles, the roughness the model
predicted per ground-truth terrain). The timeline figure is the report's, made from the JSONL."""

from __future__ import annotations

import json
from pathlib import Path

from src.atomic import atomic_directory, write_json, write_text
from src.models.deployed import load_deployed
from src.robot.drive import DriveSettings, build_drive, run_drive, score_drive
from src.robot.policy import CoMPolicy, PolicySettings

MODEL = Path("models/deployed/model.pt")
OUTPUT = Path("traverse")
METRICS = Path("metrics/traverse.json")


def traverse(params: dict, model_path: Path = MODEL, output: Path = OUTPUT, metrics: Path = METRICS,
             policy: CoMPolicy | None = None) -> dict:
    import torch

    settings = PolicySettings.from_params(params["robot"])
    drive_settings = DriveSettings.from_params(params["traverse"])
    drive = build_drive(drive_settings, settings, int(params["seed"]))
    model, _ = load_deployed(model_path)
    torch.manual_seed(int(params["seed"]))
    records = run_drive(drive, model, policy or CoMPolicy(settings), params["inference"]["confidence_threshold"],
                        params["traverse"].get("batch_size", 16))
    lines = "".join(json.dumps(record, sort_keys=True, separators=(",", ":")) + "\n" for record in records)
    scores = score_drive(records, settings)
    scores["frame_size"], scores["roi"] = list(drive_settings.frame_size), list(drive.roi)
    with atomic_directory(output) as staging:
        write_text(staging / "decisions.jsonl", lines)
    write_json(metrics, scores)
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
