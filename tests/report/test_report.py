"""The report stage (reports/index.html): every study table beside the thesis's values, numbers equal
to the metrics JSON, undefined IoU shown as n/a, dataset strings escaped, no external URL, one-line
errors for bad inputs, atomic output. Inputs are fixtures in the exact schemas the stages write."""

from __future__ import annotations

import copy
import csv
import hashlib
import json
import math
import re
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from src.core import outputs
from src.core.config import as_params
from src.core.errors import DataError
from src.params import compose_params
from src.report import build_report, thesis
from src.report.cells import at
from src.report.formatting import format_number
from src.robot import records as robot_records

CLASSES = ["sand", "wood", "stone", "metal", "road_sidewalk", "grass"]
NETWORKS = ["segnet", "enet"]
GRID = [f"{optimizer}-{loss}" for optimizer in ("sgd", "adam", "rmsprop") for loss in ("berhu", "euclidean")]
ABSENT = "metal"
ABSENT_NOTE = "absent from the validation ground truth: IoU and accuracy undefined (null), left out of the means"
GENERATED_AT = "2024-01-02 03:04:05 UTC"
SKIPPED_NAME = "data/raw/ade20k/images/training/<script>alert('x')</script>.jpg"
SAMPLE_NAME = "<img src=x onerror=alert(1)>.png"
SIZES = ("256x512", "192x384")
TIMED = ("fcn8s", "segnet", "enet", "segnet_roughness", "enet_roughness")
SELECTION = {"images": 40, "balance": "uniform", "sources": {"ade20k": CLASSES, "opensurfaces": ["wood", "metal"]},
             "by_source": {"ade20k": {"candidates": 34, "selected": 28},
                           "opensurfaces": {"candidates": 12, "selected": 12}},
             "class_shares": {"candidates": dict(zip(CLASSES, (0.3, 0.25, 0.05, 0.05, 0.2, 0.15), strict=True)),
                              "selected": dict(zip(CLASSES, (0.2, 0.2, 0.1, 0.1, 0.2, 0.2), strict=True))},
             "imbalance": {"candidates": 0.0583, "selected": 0.0133}}


# ------------------------------------------------------------------------------------ fixture writer

def write_json(path: Path, payload: object) -> None:
    """A file as it is, schema or not (for the tests of bad inputs)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(payload, indent=2, sort_keys=True) + "\n", encoding="utf-8")


def write(path: Path, schema: object, payload: object) -> None:
    """A fixture file through the stages' own writer: checked against its schema in src/core/outputs.py."""
    path.parent.mkdir(parents=True, exist_ok=True)
    outputs.write_output(path, schema, payload)


def write_tsv(path: Path, rows: list[dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]), delimiter="\t", lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)


def segmentation_scores(rng: np.random.Generator) -> dict:
    iou = {name: None if name == ABSENT else round(float(rng.uniform(0.1, 0.8)), 6) for name in CLASSES}
    accuracy = {name: None if name == ABSENT else round(float(rng.uniform(0.2, 0.9)), 6) for name in CLASSES}
    defined = [value for value in iou.values() if value is not None]
    return {"mean_iou": round(sum(defined) / len(defined), 6),
            "class_average_accuracy": round(float(np.mean([v for v in accuracy.values() if v is not None])), 6),
            "pixel_accuracy": round(float(rng.uniform(0.3, 0.9)), 6), "iou": iou, "class_accuracy": accuracy}


SEGNET_CURVE = (0.1, 0.3, 0.2)          # val mean IoU per epoch: the best is epoch 2
SGD_BERHU_CURVE = (0.3, 0.1, 0.2)       # val RMSE per epoch: the lowest is epoch 2
CAFFE_SOURCES = [{"file": "segnet_cityscapes.prototxt", "sha256": "1" * 64},
                 {"file": "segnet_cityscapes.caffemodel", "sha256": "2" * 64}]
INIT_FILES = {"cityscapes": {"file": "cityscapes.pt", "sha256": "a" * 64, "converted_from": CAFFE_SOURCES},
              "sun_rgbd": {"file": "sun_rgbd.pt", "sha256": "b" * 64, "converted_from": []}}


def kept(rows: list[dict], training: str, rule: str) -> dict:
    """The epoch record a training of `rule` keeps (src/train/checkpoint_rule.py), as its summary.json holds it."""
    from src.train.checkpoint_rule import checkpoint_rule

    record = rows[checkpoint_rule(training, rule).selected(rows)]
    return {key: value for key, value in record.items() if key != "seconds"}   # seconds: TSV only


def write_segmentation_run(directory: Path, network: str, pretrained: dict | None, rows: list[dict],
                           rule: str = "best_val") -> dict:
    """history.tsv and summary.json of a segmentation training (train_segmentation, compare_init): the
    summary holds the epoch `rule` kept."""
    write_tsv(directory / "history.tsv", rows)
    summary = {"network": network, "num_classes": 6, "model_settings": {}, "pretrained": pretrained,
               "checkpoint_rule": rule, "lr_schedule": "constant", **kept(rows, "segmentation", rule)}
    write(directory / "summary.json", outputs.SegmentationSummary, summary)
    return summary


# The experiments stage experiment@<name> wrote (experiments/<name>/): name -> (figure, metric, the
# reference setting, setting -> the metric per seed); a setting is its overrides.
SIZES_OF_POINTS = ["segmentation_training.epochs=4"]
EXPERIMENT_RUNS = {
    "networks": ("Fig. 2", "val_mean_iou", "model=segnet",
                 {"model=segnet": [0.30, 0.31, 0.32], "model=enet": [0.35, 0.36, 0.37]}),
    "augmentation": ("Fig. 4", "val_mean_iou", "segmentation_training.augmentation.photometric_probability=0.25",
                     {"segmentation_training.augmentation.photometric_probability=0.25": [0.3, 0.4, 0.5],
                      "segmentation_training.augmentation.photometric_probability=0.0": [0.35, 0.45, 0.55]}),
    "segmentation_lr": ("Fig. B.4", "val_mean_iou", "segmentation_training.learning_rate=1e-3",
                        {"segmentation_training.learning_rate=0.01": [0.3, 0.3, 0.3],
                         "segmentation_training.learning_rate=0.001": [0.1, 0.1, 0.1]}),
    "freeze": ("Fig. C.3", "val_mean_iou", "segmentation_training.freeze_first_convs=1",
               {"segmentation_training.freeze_first_convs=0": [0.40, 0.42, 0.44],
                "segmentation_training.freeze_first_convs=1": [0.50, 0.52, 0.54],
                "segmentation_training.freeze_first_convs=2": [0.49, 0.53, 0.57]}),
    "roughness_grid": ("Table B.4", "val_rmse", "optimizer=sgd loss=berhu",
                       {f"optimizer={name.split('-')[0]} loss={name.split('-')[1]}": [0.12 + 0.01 * i, 0.13 + 0.01 * i]
                        for i, name in enumerate(GRID)}),
    "skip": ("Fig. B.6", "val_rmse", "roughness_branch.skip=true",
             {"roughness_branch.skip=True": [0.12, 0.13], "roughness_branch.skip=False": [0.125, 0.125]}),
    "kernel_lr": ("Fig. B.7", "val_rmse", "roughness_branch.main_kernel=5 optimizers.sgd.learning_rate=5e-4",
                  {f"roughness_branch.main_kernel={k} optimizers.sgd.learning_rate={lr}": [0.12, 0.14]
                   for k in (5, 3) for lr in ("0.0005", "0.005")}),
    "features": ("Fig. 6", "val_range_ratio", "roughness_training.features=segmentation",
                 {"roughness_training.features=segmentation": [0.30, 0.32, 0.31],
                  "roughness_training.features=scratch": [0.10, 0.11, 0.12]}),
    "tap": ("Sec. III-B", "val_rmse", "roughness_branch.tap=pool2",
            {"roughness_branch.tap=pool2": [0.12, 0.13, 0.125], "roughness_branch.tap=pool3": [0.121, 0.129, 0.126]}),
}
# Experiments run by hand (python -m src.sweep +experiment=<name>, reports/sweeps/<name>/): `block` is no
# pipeline experiment; this `freeze` is not shown under Fig. C.3, the pipeline's is.
HAND_EXPERIMENTS = {
    "block": ("App. B.2.2", "val_rmse", "roughness_branch.block=thesis",
              {"roughness_branch.block=thesis": [0.128, 0.131], "roughness_branch.block=fcrn": [0.132, 0.14]}),
    "freeze": ("Fig. C.3", "val_mean_iou", "segmentation_training.freeze_first_convs=1",
               {"segmentation_training.freeze_first_convs=1": [0.9, 0.9]}),
}


def write_experiment(table_dir: Path, name: str, run: tuple, pipeline: bool) -> None:
    """The tables of an experiment through src.sweep's own writer (results, summary, sweep.json): as
    stage experiment@<name> writes them (`pipeline`, with curves.csv: three epochs a job, the last at
    its score), or as a sweep by hand."""
    from src.train.sweep import write_table

    figure, metric, reference, values = run
    rows = []
    for setting, scores in values.items():
        for seed, score in enumerate(scores):
            metrics = dict.fromkeys(outputs.SWEEP_METRICS)
            metrics.update({metric: score, "val_class_average_accuracy": score + 0.1, "camera_mean_iou": score - 0.2}
                           if metric == "val_mean_iou" else {metric: score})
            rows.append({"job": len(rows), "overrides": [*(SIZES_OF_POINTS if pipeline else []), *setting.split(),
                                                         f"seed={seed}"],
                         "metrics": metrics, "seconds": 2.0, "error": None, "sweep_id": None, "dir": str(len(rows))})
    info = {"name": name, "figure": figure, "reference": dict(item.split("=") for item in reference.split())}
    curves = None
    if pipeline:
        info.update(stage=f"experiment@{name}", sizes=SIZES_OF_POINTS, seeds=3)
        part, sign = ("segmentation", -1) if metric == "val_mean_iou" else ("roughness", 1)
        curves = pd.DataFrame([{"job": row["job"], "part": part, "epoch": epoch, "train_loss": 1.0 / epoch,
                                metric: row["metrics"][metric] + sign * 0.01 * (3 - epoch)}
                               for row in rows for epoch in (1, 2, 3)])
    write_table(rows, table_dir, info, curves)


def write_report_inputs(root: Path, sweeps: bool = True, data_source: str = "synthetic", init: bool = True) -> dict:
    """Every input of the report under `root`, in the stages' schemas; returns the JSON payloads.
    `init`: the comparison of initial weights (Fig. C.2) ran, from two files."""
    rng = np.random.default_rng(7)   # fixed: the same call gives the same payloads
    root.mkdir(parents=True, exist_ok=True)
    params = yaml.safe_load(compose_params(["profile=smoke", f"data.source={data_source}", "models.segnet.width=0.25",
                                            "optimizers.sgd.learning_rate=0.025"]))
    (root / "params.yaml").write_text(yaml.safe_dump(params), encoding="utf-8")

    stats = {"class_weights": {name: round(float(rng.uniform(0.5, 3)), 6) for name in CLASSES},
             "images": {"train": 26, "val": 14}, "labels": [*CLASSES, "unlabelled"],
             "pixel_counts": {split: {name: int(rng.integers(1000, 90000)) for name in [*CLASSES, "unlabelled"]}
                              for split in ("train", "val")},
             "size": {"height": 24, "width": 48}, "path_class": "unlabelled", "min_terrain_fraction": 0.05,
             "mapped_names_at_several_values": {"ade20k": {}, "opensurfaces": {}},
             "images_by_source": {"ade20k": {"found": 36, "kept": 28}, "opensurfaces": {"found": 12, "kept": 12}},
             "skipped": {"by_reason": {"too little terrain": 2, "not selected": 6}, "total": 8,
                         "files": [{"file": SKIPPED_NAME, "reason": "too little terrain", "detail": "0.000"},
                                   {"file": "data/raw/b.jpg", "reason": "too little terrain", "detail": "0.051"}]},
             "selection": SELECTION}
    write(root / "data/terrain/stats.json", outputs.TerrainStats, stats)

    segmentation = {"threshold": 0.4, "val_images": 14, "labelled_pixels": 9000,
                    "models": {network: {variant: segmentation_scores(rng)
                                         for variant in ("with_threshold", "without_threshold")}
                               for network in NETWORKS},
                    "absent_classes": {"count": 1, "names": ABSENT, "note": ABSENT_NOTE}}
    write(root / "metrics/segmentation.json", outputs.SegmentationMetrics, segmentation)
    camera = {"root": "data/camera", "photos": 12, "left_out_files": 1, "threshold": 0.4, "labelled_pixels": 7000,
              "models": {network: {variant: segmentation_scores(rng)
                                   for variant in ("with_threshold", "without_threshold")} for network in NETWORKS},
              "absent_classes": {"count": 0, "names": "", "note": "every class occurs"}}
    write(root / "metrics/camera.json", outputs.CameraMetrics, camera)

    roughness = {"val_patches": 30, "valid_pixels": 290000, "ground_truth_range_cm": {"min": 0.0, "max": 3.512},
                 "baseline": {"mean_cm": 0.1243, "rmse": 0.131377, "rmsle": 0.107347}, "selected": "sgd-berhu",
                 "models": {name: {"optimizer": name.split("-")[0], "loss": name.split("-")[1],
                                   "rmse": round(float(rng.uniform(0.1, 0.3)), 6),
                                   "rmsle": round(float(rng.uniform(0.05, 0.2)), 6),
                                   "predicted_range_cm": {"min": 0.011, "max": round(float(rng.uniform(0.5, 2)), 6)}}
                            for name in GRID}}
    write(root / "metrics/roughness.json", outputs.RoughnessMetrics, roughness)

    confusion = {"classes": CLASSES, "columns": [*CLASSES, "unlabelled"],
                 "models": {network: {variant: [[0 if name == ABSENT else int(rng.integers(0, 500)) for _ in range(7)]
                                                for name in CLASSES] for variant in ("with_threshold",
                                                                                     "without_threshold")}
                            for network in NETWORKS}}
    write(root / "evaluation/confusion_matrices.json", outputs.ConfusionMatrices, confusion)

    records = []
    for model in TIMED:
        for size in SIZES:
            for path in ("eager", "folded"):
                median = round(float(rng.uniform(50, 900)), 2)
                record = {"model": model, "size": size, "path": path, "ms_median": median, "ms_min": median - 5,
                          "ms_max": median + 9, "fps": round(1000 / median, 2), "gflops": 12.5, "params": 29446470}
                if path == "folded":
                    record["max_abs_diff_vs_eager"] = 3.1e-6
                    record["speedup_vs_eager"] = round(float(rng.uniform(0.97, 1.3)), 3)
                records.append(record)
    timing = {"device": "x86_64 CPU (2 cores)", "threads": 2, "torch": "2.13.0+cpu", "warmup": 1, "runs": 3,
              "width": 1.0, "note": "batch 1, median of the runs", "records": records}
    write(root / "metrics/timing.json", outputs.Timing, timing)

    count = 2
    names = np.array([SAMPLE_NAME, "ADE_val_00000002.png"])
    truth = rng.integers(0, 7, size=(count, 24, 48)).astype(np.uint8)
    np.savez(root / "evaluation/segmentation_samples.npz", names=names,
             images=rng.integers(0, 256, size=(count, 24, 48, 3)).astype(np.uint8), truth=truth,
             **{f"predicted_{network}": rng.integers(0, 7, size=(count, 24, 48)).astype(np.uint8)
                for network in NETWORKS})
    rough_truth = rng.uniform(0, 3.5, size=(count, 100, 100)).astype(np.float32)
    valid = rng.uniform(size=(count, 100, 100)) > 0.1
    np.savez(root / "evaluation/roughness_samples.npz", names=np.array(["g_0001_400x400.mat", "g_0002_800x800.mat"]),
             images=rng.integers(0, 256, size=(count, 100, 100, 3)).astype(np.uint8), truth=rough_truth, valid=valid,
             **{f"predicted_{name}": rng.uniform(0, 1.4, size=(count, 100, 100)).astype(np.float32) for name in GRID})

    for index, network in enumerate(NETWORKS):   # SegNet's best val epoch is its second of 3, ENet's its last
        rows = [{"epoch": epoch, "train_loss": 2 / epoch, "val_mean_iou": SEGNET_CURVE[epoch - 1] if index == 0
                 else 0.1 * epoch,
                 "val_class_average_accuracy": 0.12 * epoch, "val_mean_iou_thresholded": 0.09 * epoch,
                 **({"seconds": 1.5} if index == 0 else {})} for epoch in range(1, 4)]
        write_segmentation_run(root / f"models/seg/{network}", network,
                               INIT_FILES["cityscapes"] if network == "segnet" else None, rows)
    given = list(INIT_FILES) if init else ["cityscapes"]
    comparison = {"network": "segnet", "given": given, "not_given": [name for name in INIT_FILES if name not in given],
                  "trained": given if init else [],
                  "results": {name: [{"seed": seed, "val_mean_iou": 0.4 - 0.1 * number + 0.01 * seed,
                                      "val_class_average_accuracy": 0.6} for seed in range(3)]
                              for number, name in enumerate(given if init else [])}}
    write(root / "models/init/comparison.json", outputs.InitComparison, comparison)
    init_summaries = {}
    for number, name in enumerate(comparison["trained"]):
        rows = [{"epoch": epoch, "train_loss": 1 / epoch, "val_mean_iou": (0.3, 0.5, 0.4)[epoch - 1] - 0.1 * number,
                 "val_class_average_accuracy": 0.2 * epoch, "val_mean_iou_thresholded": 0.08 * epoch}
                for epoch in range(1, 4)]
        init_summaries[f"models/init/{name}/summary.json"] = write_segmentation_run(
            root / f"models/init/{name}", "segnet", INIT_FILES[name], rows)
    if comparison["trained"]:      # every seed's curve: seed 0's above, each next one 0.01 higher
        seeds = [{"name": name, "seed": seed, "epoch": epoch, "train_loss": 1 / epoch,
                  "val_mean_iou": (0.3, 0.5, 0.4)[epoch - 1] - 0.1 * number + 0.01 * seed}
                 for number, name in enumerate(comparison["trained"]) for seed in range(3) for epoch in range(1, 4)]
        (root / "models/init/curves.csv").write_text(pd.DataFrame(seeds).to_csv(index=False), encoding="utf-8")
    for name in GRID:   # sgd-berhu's lowest val RMSE is its second epoch of 3, the others' their last
        rows = [{"epoch": epoch, "train_loss": 0.2 / epoch,
                 "val_rmse": SGD_BERHU_CURVE[epoch - 1] if name == "sgd-berhu" else 0.3 / epoch,
                 "val_rmsle": 0.2 / epoch, "val_range_ratio": 0.1 * epoch} for epoch in range(1, 4)]
        write_tsv(root / f"models/rough/{name}/history.tsv", rows)
        write(root / f"models/rough/{name}/summary.json", outputs.RoughnessSummary,
              {"network": "segnet", "optimizer": name.split("-")[0], "loss": name.split("-")[1],
               "branch": {"main_kernel": 5, "skip": True, "block": "thesis"}, "checkpoint_rule": "best_val",
               "lr_schedule": "constant",
               **kept(rows, "roughness", "best_val"),
               "mean_baseline": {"mean_cm": 0.1243, "val_rmse": 0.131377, "val_rmsle": 0.107347}})

    traverse, decisions = traverse_outputs()
    write(root / "metrics/traverse.json", robot_records.TraverseMetrics, traverse)
    (root / "traverse").mkdir(parents=True, exist_ok=True)
    for course, lines in decisions.items():
        outputs.write_lines(root / f"traverse/{course}.jsonl", robot_records.FrameRecord, lines)

    if sweeps:
        table = root / "reports/sweeps/optimizer=sgd,adam"
        table.mkdir(parents=True, exist_ok=True)
        (table / "results.csv").write_text(
            "job,optimizer,val_mean_iou,val_class_average_accuracy,val_rmse,val_rmsle,baseline_val_rmse,seconds,"
            "error,overrides\n"
            "0,sgd,0.41,0.5,0.21,0.11,0.13,12.5,,optimizer=sgd\n"
            "1,adam,0.45,0.52,0.19,0.1,0.13,13.1,,optimizer=adam\n"
            "2,rmsprop,,,,,,1.0,ValueError: boom,optimizer=rmsprop\n", encoding="utf-8")
        (table / "results.html").write_text("<table></table>\n", encoding="utf-8")
        for name, run in HAND_EXPERIMENTS.items():
            write_experiment(root / "reports/sweeps" / name, name, run, pipeline=False)
    for name, run in EXPERIMENT_RUNS.items():
        write_experiment(root / "experiments" / name, name, run, pipeline=True)
    return {"data/terrain/stats.json": stats, "metrics/segmentation.json": segmentation,
            "metrics/camera.json": camera, "metrics/roughness.json": roughness, "metrics/timing.json": timing,
            "metrics/traverse.json": traverse,
            "params": params, **init_summaries}


TRAVERSE_TRUTH = ["flat"] * 8 + ["rough"] * 6 + ["flat"] * 8 + ["deformable"] * 4 + ["flat"] * 4
TRAVERSE_STATES = (["stretched"] * 10 + ["bent"] * 4 + ["bent"] * 5 + ["stretched"] * 5 + ["bent"] * 3
                   + ["stretched"] * 3)


CALIBRATION = {"rule": "Youden's J on the val split", "cut_cm": 0.3, "threshold_cm": 0.1, "true_positive_rate": 0.81,
               "false_positive_rate": 0.12, "pixels": 5000, "pixels_above_cut": 400,
               "predicted_median_cm": {"above_cut": 0.16, "below_cut": 0.03}}


def traverse_outputs() -> tuple[dict, dict[str, list[dict]]]:
    """metrics/traverse.json and traverse/<course>.jsonl of two 30-frame courses (the default drive first,
    the second ending with a missed target), in stage traverse's schema."""
    heights = {"stretched": 0.95, "bent": 0.75}
    decisions = []
    for frame, (truth, state) in enumerate(zip(TRAVERSE_TRUTH, TRAVERSE_STATES, strict=True)):
        rough = truth == "rough"
        decisions.append({
            "frame": frame, "segment": {"flat": "road", "rough": "rough patch", "deformable": "grass"}[truth],
            "truth": truth, "truth_coverage": 1.0,
            "observation": {"rough_fraction": 0.9 if rough else 0.05, "deformable_fraction": 0.8 if truth ==
                            "deformable" else 0.0, "mean_roughness_cm": 0.2 if rough else 0.04,
                            "roughness_cm_p05": 0.1 if rough else 0.02, "roughness_cm_median": 0.2 if rough else 0.04,
                            "roughness_cm_p95": 0.3 if rough else 0.07, "class_fractions": {"road_sidewalk": 1.0}},
            "decision": {"state": state, "com_height_m": heights[state], "support_polygon_m2": 0.36,
                         "terrain": truth, "reason": "fixture"},
            "expected_state": state, "cause": "policy_carry" if frame in (8, 9, 10) else None})
    course = {"seed": 0, "frames": len(decisions), "wrong_state_frames": 3, "wrong_state_share": 0.1,
              "wrong_state": {"stretched_on_rough": 1, "stretched_in_hold": 0, "bent_on_flat": 2},
              "causes": {"segmentation": 0, "roughness_threshold": 1, "roughness_branch": 0, "policy_carry": 2},
              "toggles": 4, "expected_toggles": 4, "missed_switches": 1, "terrain_accuracy": 0.9667,
              "bent_latency_excess_frames": 0, "deformable_seen_share": 1.0,
              "targets": {"wrong_state_share": False, "no_missed_switch": False, "bent_latency": True,
                          "deformable_seen": True},
              "switches": [{"frame": 8, "from": "flat", "to": "rough", "target_state": "bent", "latency_frames": 2,
                            "expected_latency_frames": 2},
                           {"frame": 14, "from": "rough", "to": "flat", "target_state": "stretched",
                            "latency_frames": 5, "expected_latency_frames": 5},
                           {"frame": 22, "from": "flat", "to": "deformable", "target_state": "bent",
                            "latency_frames": None, "expected_latency_frames": 2}],
              "roughness_by_terrain": {terrain: {"frames": TRAVERSE_TRUTH.count(terrain),
                                                 "median_cm": {"min": 0.031, "median": 0.04 + index / 10,
                                                               "max": 0.25},
                                                 "p95_cm_median": 0.07, "seen_as": {"flat": 3, "rough": 1,
                                                                                    "deformable": 0}}
                                       for index, terrain in enumerate(("flat", "rough", "deformable"))}}
    metrics = {"roughness_threshold": {"cm": 0.1, "source": "calibrated on the val split (models/deployed/model.pt)",
                                       "calibration": CALIBRATION},
               "majority_fraction": 0.5, "deformable_fraction": 0.5, "confirm_frames": 3, "hold_frames": 5,
               "hold_distance_m": 0.083, "speed_m_s": 0.5, "frame_rate_hz": 30.0,
               "states": {"stretched": {"com_height_m": 0.95, "support_polygon_m2": 0.36},
                          "bent": {"com_height_m": 0.75, "support_polygon_m2": 0.63}},
               "frame_size": [128, 256], "roi": [32, 32, 96, 192], "course_order": ["default", "hilly"],
               "courses": {"default": course, "hilly": {**copy.deepcopy(course), "seed": 11}}}
    return metrics, {"default": decisions, "hilly": copy.deepcopy(decisions)}


def render(root: Path, **kwargs) -> str:
    params = yaml.safe_load((root / "params.yaml").read_text(encoding="utf-8"))
    return build_report(root, as_params(params), root / "params.yaml",
                        generated_at=kwargs.pop("generated_at", GENERATED_AT), **kwargs)


# ---------------------------------------------------------------------------------- reading the HTML

class TableCells(HTMLParser):
    """The cells of every <table data-table=...>: {table: [row: [{attrs..., "text", "value_text"}]]}."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.tables: dict[str, list[list[dict]]] = {}
        self.table: str | None = None
        self.cell: dict | None = None
        self.in_value = False
        self.urls: list[str] = []

    def handle_starttag(self, tag, attrs):
        attributes = dict(attrs)
        self.urls += [value for key, value in attrs if key in ("src", "href", "action", "srcset") and value]
        if tag == "table" and "data-table" in attributes:
            self.table = attributes["data-table"]
            self.tables[self.table] = []
        elif tag == "tr" and self.table:
            self.tables[self.table].append([])   # the header row stays empty (th, not td); dropped below
        elif tag == "td" and self.table:
            self.cell = {**attributes, "text": "", "value_text": ""}
            self.tables[self.table][-1].append(self.cell)
        elif tag in ("span", "a") and self.cell is not None and (attributes.get("class") == "value" or tag == "a"):
            self.in_value = True

    def handle_endtag(self, tag):
        if tag == "table":
            self.table = None
        elif tag == "td":
            self.cell = None
        elif tag in ("span", "a"):
            self.in_value = False

    def handle_data(self, data):
        if self.cell is not None:
            self.cell["text"] += data
            if self.in_value:
                self.cell["value_text"] += data


def parse(html: str) -> TableCells:
    parser = TableCells()
    parser.feed(html)
    parser.tables = {key: [row for row in rows if row] for key, rows in parser.tables.items()}
    return parser


def cells_by_source(parsed: TableCells) -> dict[str, list[dict]]:
    found: dict[str, list[dict]] = {}
    for rows in parsed.tables.values():
        for row in rows:
            for cell in row:
                if "data-source" in cell:
                    found.setdefault(cell["data-source"], []).append(cell)
    return found


@pytest.fixture
def report_root(tmp_path) -> Path:
    """Inputs a test may change."""
    root = tmp_path / "repo"
    write_report_inputs(root)
    return root


@pytest.fixture(scope="module")
def rendered(tmp_path_factory) -> tuple[Path, dict, str]:
    """(root, payloads, html) of one report, rendered once for the tests that only read it."""
    root = tmp_path_factory.mktemp("report") / "repo"
    payloads = write_report_inputs(root)
    return root, payloads, render(root)


@pytest.fixture(scope="module")
def fixture_figures(rendered) -> dict:
    from src.report.figures import all_figures
    from src.report.inputs import load_inputs

    root, payloads, _ = rendered
    return all_figures(load_inputs(root, as_params(payloads["params"]), root / "params.yaml"))


@pytest.fixture
def figures_drawn_once(monkeypatch, fixture_figures) -> None:
    """The figures of the fixture inputs, drawn once: for tests about the tables and the header (the
    experiments' curves are left out)."""
    from src.report import render as render_module

    monkeypatch.setattr(render_module, "all_figures", lambda _inputs: fixture_figures)
    monkeypatch.setattr(render_module, "experiment_curve_figures", lambda _inputs: {})


# ------------------------------------------------------------------------------------------ tables

def test_the_report_holds_every_study_table_with_its_thesis_reference(rendered):
    _, _, html = rendered
    parsed = parse(html)
    for key in ("figure-2", "table-b3", "camera-split", "table-b4", "table-i", "table-b1", "table-a1", "section-vb",
                "sweeps", "roughness-range", "datasets", "timing-records", "table-b2", "section-vc",
                "traverse-switches", "traverse-roughness"):
        assert parsed.tables.get(key), f"table {key} missing or empty"
    for reference in ("thesis: Fig. 2", "thesis: Table B.3", "thesis: Table B.4", "thesis: Table I",
                      "thesis: Table B.1", "thesis: Table A.1", "thesis: Sec. V-B", "thesis: Sec. IV-B.2",
                      "thesis: Sec. V-C"):
        assert reference in html
    for figure in ("figure-d1", "figure-3", "figure-5", "curves-networks", "curves-roughness-grid", "confusion-segnet",
                   "confusion-enet", "figure-9"):
        assert re.search(rf'<figure id="{figure}">\s*<img src="data:image/png;base64,', html), figure
    # each table says where its numbers come from
    assert html.count('<p class="source">Our numbers: stage ') >= 10
    assert "quoted, not rerun" in html and "x86_64 CPU (2 cores)" in html


def test_every_number_of_ours_equals_the_metrics_json(rendered):
    _, payloads, html = rendered
    parsed = parse(html)
    by_source = cells_by_source(parsed)
    checked = {file: 0 for file in ("metrics/segmentation.json", "metrics/camera.json", "metrics/roughness.json",
                                    "metrics/timing.json",
                                    "data/terrain/stats.json", "metrics/traverse.json",
                                    "models/init/cityscapes/summary.json", "models/init/sun_rgbd/summary.json")}
    for source, cells in by_source.items():
        file, _, key = source.partition("#")
        if file not in payloads:
            continue
        value = at(payloads[file], key)
        for cell in cells:
            if value is None:
                assert cell["value_text"] == "n/a" and "data-value" not in cell, source
                continue
            digits, scientific = int(cell["data-digits"]), cell.get("data-format") == "e"
            assert cell["value_text"] == format_number(value, digits, scientific=scientific), source
            assert math.isclose(float(cell["data-value"]), value, rel_tol=0, abs_tol=1e-12), source
            assert math.isclose(float(cell["value_text"]), value, rel_tol=1e-2 if scientific else 0,
                                abs_tol=0 if scientific else 0.5 * 10 ** -digits + 1e-12), source
        checked[file] += 1
    assert all(count >= (2 if file.startswith("models/init/") else 5) for file, count in checked.items()), checked
    # every mean / per-class IoU, each B.4 error and each B.1 / A.1 time shown is one of these cells
    for network in NETWORKS:
        for name in CLASSES:
            assert f"metrics/segmentation.json#models.{network}.without_threshold.iou.{name}" in by_source
    for name in GRID:
        for key in ("rmse", "rmsle"):
            assert f"metrics/roughness.json#models.{name}.{key}" in by_source
    assert "metrics/roughness.json#baseline.rmse" in by_source
    # on the synthetic data, no difference to the thesis's real-data numbers
    sand = [row for row in parsed.tables["table-b3"] if row[0]["value_text"] == "sand"][0]
    assert sand[1]["value_text"] == "0.4203" and sand[1]["class"] == "thesis"
    assert sand[3]["value_text"] == "—" and "not comparable" in sand[3]["title"]
    for key in ("figure-2", "table-b3", "table-b4", "roughness-range"):
        differences = [cell for row in parsed.tables[key] for cell in row if cell.get("class") == "difference"]
        assert differences and all(cell["value_text"] == "—" for cell in differences), key
    assert "ours − thesis is left out (—)" in html


def test_on_real_data_the_difference_to_the_thesis_is_shown(tmp_path, figures_drawn_once):
    payloads = write_report_inputs(tmp_path, data_source="real")
    parsed = parse(render(tmp_path))
    sand = [row for row in parsed.tables["table-b3"] if row[0]["value_text"] == "sand"][0]
    ours_sand = payloads["metrics/segmentation.json"]["models"]["segnet"]["without_threshold"]["iou"]["sand"]
    assert sand[3]["value_text"] == format_number(ours_sand - 0.4203, 4, signed=True)   # from the unrounded value
    rmse = [row for row in parsed.tables["table-b4"] if row[0]["value_text"] == "SGD"]
    assert any(row[4]["value_text"] != "—" for row in rmse)


def test_the_selection_table_sets_the_thesis_sizes_beside_the_shares_before_and_after(rendered):
    _, payloads, html = rendered
    rows = {row[0]["value_text"]: row for row in parse(html).tables["terrain-selection"]}
    total, train, val = rows["images, in all"], rows["images, train"], rows["images, val"]
    assert [total[1]["value_text"], train[1]["value_text"], val[1]["value_text"]] == ["1380", "897", "483"]
    assert all(row[1]["class"] == "thesis" for row in (total, train, val))
    assert total[2]["value_text"] == "46" and total[3]["value_text"] == "40"    # summed over the sources
    assert train[3]["data-source"] == "data/terrain/stats.json#images.train"
    for name, title in (("sand", "sand"), ("road_sidewalk", "road/sidewalk")):
        shares = rows[f"share of terrain pixels: {title}"]
        assert [cell["data-source"] for cell in shares[2:]] == [
            f"data/terrain/stats.json#selection.class_shares.{column}.{name}" for column in ("candidates", "selected")]
    assert rows["images, opensurfaces"][3]["data-source"] == (
        "data/terrain/stats.json#selection.by_source.opensurfaces.selected")
    assert "opensurfaces: wood, metal" in html and "rule uniform" in html


def test_the_report_says_how_ade_path_was_labelled_here_and_in_the_study(rendered):
    _, payloads, html = rendered
    path = [row for row in parse(html).tables["datasets"] if row[0]["value_text"] == 'ADE20K "path" labelled as'][0]
    assert path[1]["class"] == "thesis" and "not stated" in path[1]["value_text"]
    assert path[2]["value_text"] == payloads["data/terrain/stats.json"]["path_class"] == "unlabelled"


def test_candidates_not_selected_are_counted_but_not_listed(rendered):
    html = rendered[2]
    assert "not selected: 6" in html and "too little terrain: 2" in html
    assert "<summary>2 file(s)</summary>" in html


def test_thesis_values_are_quoted_from_the_study(rendered):
    parsed = parse(rendered[2])
    thesis_texts = {cell["value_text"] for rows in parsed.tables.values() for row in rows for cell in row
                    if cell.get("class") in ("thesis", "quoted")}
    for quoted in ("0.4203", "0.5966", "0.3627", "0.5797", "0.6650", "0.4350", "0.1540", "6.4219", "5.9741", "71.4011",
                   "18.54", "10.25", "97.56", "23.4988", "30.59", "0.05", "1.4", "3.7", "0.5718", "880", "0.3",
                   "0.95", "0.36", "0.75", "0.63"):
        assert quoted in thesis_texts, quoted
    assert thesis.MEAN_IOU["segnet"].value == pytest.approx(np.mean([0.4203, 0.6218, 0.5146, 0.4369, 0.2165, 0.5966]),
                                                            abs=5e-5)


def test_an_undefined_iou_is_n_a_with_the_note_and_not_counted(rendered):
    _, payloads, html = rendered
    parsed = parse(html)
    metal = [row for row in parsed.tables["table-b3"] if row[0]["value_text"] == "metal"][0]
    for network_cell in (metal[2], metal[5]):
        assert network_cell["value_text"] == "n/a"
        assert ABSENT_NOTE in network_cell["text"]
        assert "0.0000" not in network_cell["text"]
    assert metal[3]["value_text"] == metal[6]["value_text"] == "—"     # no difference to an undefined value
    mean = [row for row in parsed.tables["table-b3"] if row[0]["value_text"].startswith("mean IoU")][0]
    scores = payloads["metrics/segmentation.json"]["models"]["segnet"]["without_threshold"]
    defined = [value for value in scores["iou"].values() if value is not None]
    assert mean[2]["value_text"] == format_number(sum(defined) / len(defined))   # the null one left out


def test_strings_from_the_datasets_are_escaped(rendered):
    html = rendered[2]
    assert "<script" not in html.lower()
    assert "&lt;script&gt;alert(&#39;x&#39;)&lt;/script&gt;.jpg" in html
    assert "<img src=x" not in html and "&lt;img src=x onerror=alert(1)&gt;.png" in html


def test_no_external_url_anywhere(rendered):
    html = rendered[2]
    assert "http://" not in html and "https://" not in html and "//" not in re.sub(r"data:[^\"']+", "", html)
    parsed = parse(html)
    assert parsed.urls
    for url in parsed.urls:
        assert url.startswith(("data:image/png;base64,", "#")) or not re.match(r"^[a-z][a-z0-9+.-]*:", url), url
    assert "Content-Security-Policy" in html


def test_the_header_says_where_the_report_comes_from(rendered):
    root, _, html = rendered
    digest = hashlib.sha256((root / "params.yaml").read_bytes()).hexdigest()
    assert digest in html
    assert "synthetic (the embedded default" in html and "<dd>smoke</dd>" in html
    assert "<code>make repro</code>" in html and "<code>dvc repro report</code>" in html
    assert "<code>unknown</code>" in html and "(no git work tree)" in html    # tmp_path is outside git
    assert html.count(GENERATED_AT) == 1                                    # the only date of the page


def test_real_data_roots_are_named(tmp_path, figures_drawn_once):
    write_report_inputs(tmp_path, data_source="real")
    html = render(tmp_path)
    assert "real datasets" in html and "data.geomat_root" in html and "data/raw/geomat" in html


def test_the_commit_and_a_dirty_tree_are_reported(report_root, figures_drawn_once):
    environment = {"GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@e", "GIT_COMMITTER_NAME": "t",
                   "GIT_COMMITTER_EMAIL": "t@e", "PATH": "/usr/bin:/bin"}
    for command in (["git", "init", "-q"], ["git", "add", "params.yaml"], ["git", "-c", "commit.gpgsign=false",
                                                                           "commit", "-q", "-m", "fixture"]):
        subprocess.run(command, cwd=report_root, check=True, env=environment)
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=report_root, check=True, capture_output=True,
                            text=True).stdout.strip()
    html = render(report_root)
    assert f"<code>{commit}</code>" in html and "(clean tree)" in html
    with (report_root / "params.yaml").open("a") as handle:
        handle.write("# edited\n")
    assert "dirty tree" in render(report_root)


def test_the_report_is_deterministic_apart_from_the_date(rendered):
    root, _, first = rendered
    other = render(root, generated_at="2030-01-01 00:00:00 UTC")
    assert other.replace("2030-01-01 00:00:00 UTC", GENERATED_AT) == first


def test_sweeps_are_summarised_and_linked(rendered):
    parsed = parse(rendered[2])
    rows = parsed.tables["sweeps"]
    assert {row[0]["value_text"] for row in rows} == {"optimizer=sgd,adam", *HAND_EXPERIMENTS}
    by_metric = {row[3]["value_text"]: row for row in rows if row[0]["value_text"] == "optimizer=sgd,adam"}
    assert set(by_metric) == {"val_mean_iou (max)", "val_rmse (min)"}
    iou = by_metric["val_mean_iou (max)"]
    assert iou[1]["value_text"] == "3" and iou[2]["value_text"] == "1"     # 3 jobs, 1 failed
    assert iou[4]["value_text"] == "0.4500" and iou[5]["value_text"] == "1" and iou[6]["value_text"] == "optimizer=adam"
    assert by_metric["val_rmse (min)"][4]["value_text"] == "0.1900"
    assert "sweeps/optimizer=sgd,adam/results.html" in parsed.urls


def test_each_experiment_shows_mean_and_std_over_its_seeds_against_the_reference(rendered):
    _, _, html = rendered
    tables = parse(html).tables
    rows = {row[0]["value_text"]: [cell["value_text"] for cell in row] for row in tables["experiment-freeze"]}
    assert list(rows) == ["0", "1", "2"]                       # the pipeline's, not the sweep by hand
    # seeds, failed, then mean IoU: ours, − reference, p of the paired t-test against the reference
    assert rows["0"][1:6] == ["3", "0", "0.4200 ± 0.0200", "-0.1000", "< 0.0001"]      # -0.1 at every seed
    assert rows["1"][1:6] == ["3", "0", "0.5200 ± 0.0200", "—", "—"]
    assert rows["2"][1:6] == ["3", "0", "0.5300 ± 0.0400", "+0.0100", "0.4778"]        # -0.01, 0.01, 0.03
    networks = {row[0]["value_text"]: [cell["value_text"] for cell in row] for row in tables["experiment-networks"]}
    assert networks["segnet"][3] == thesis.MEAN_IOU["segnet"].printed == "0.4678"       # the thesis beside ours
    assert networks["segnet"][4] == "0.3100 ± 0.0100"
    assert "thesis: Fig. C.3" in html and "dvc repro experiment@freeze (segmentation_training.epochs=4)" in html
    assert "Every point trained at segmentation_training.epochs=4" in html and "9 jobs in 18 s" in html
    assert tables["experiment-block"]                          # by hand, under its own name


def test_each_curve_experiment_draws_its_seed_bands_under_its_table_and_its_claims_link_there(rendered):
    _, _, html = rendered
    for name in ("networks", "segmentation_lr", "skip", "roughness_grid"):
        table, figure = html.index(f'id="experiment-{name}"'), html.index(f'<figure id="seed-curves-{name}">')
        assert table < figure < html.index('<section class="table"', table + 1)      # right under its table
    assert '<figure id="seed-curves-freeze">' not in html                          # Fig. C.3 is no curve
    caption = html[html.index('<figure id="seed-curves-skip">'):].split("</figure>")[0]
    assert "falls faster" in caption and "True 0.1250 ± 0.0071 (2 seeds); False 0.1250 ± 0.0000 (2 seeds)" in caption
    conclusions = parse(html)
    assert "#seed-curves-skip" in conclusions.urls and "#experiment-freeze" in conclusions.urls


def test_the_headline_tables_show_the_seed_statistics_beside_the_single_run(rendered):
    tables = parse(rendered[2]).tables
    figure = {(row[0]["value_text"], row[1]["value_text"]): row[-1]["value_text"] for row in tables["figure-2"]}
    assert figure[("SegNet", "mean IoU")] == "0.3100 ± 0.0100"
    assert figure[("ENet", "class-average accuracy")] == "0.4600 ± 0.0100"
    assert figure[("SegNet", "pixel accuracy")] == "—"
    grid = {(row[0]["value_text"], row[1]["value_text"]): [cell["value_text"] for cell in row]
            for row in tables["table-b4"]}
    index = GRID.index("sgd-berhu")
    assert grid[("SGD", "berHu")][5] == f"{0.125 + 0.01 * index:.4f} ± 0.0071"    # its two seeds' mean, sample std
    assert grid[("mean baseline", "predict 0.1243 cm")][5] == "—"


def test_the_study_conclusions_are_decided_by_paired_t_tests_holm_adjusted(rendered):
    _, _, html = rendered
    rows = {(row[0]["value_text"], row[1]["value_text"]): [cell["value_text"] for cell in row]
            for row in parse(html).tables["study-conclusions"]}
    verdicts = {key: row[-1] for key, row in rows.items()}
    undecided = "not decided: Holm-adjusted p ≥ 0.05"
    # a constant per-seed difference of 0.1 in the thesis's direction: supported
    assert verdicts[("freeze", "freezing the first convolution beats fine-tuning every layer")] == "supports"
    # 0.50 - 0.49, 0.52 - 0.53, 0.54 - 0.57: mean -0.01, sd 0.02, t = -0.866 on 2 df, p = 0.4778
    underfits = rows[("freeze", "freezing the second convolution too underfits")]
    assert underfits[-1] == undecided and underfits[6] == "0.4778"
    assert underfits[5].startswith("-0.0100 [") and underfits[8] != "—"        # the interval, the detectable size
    assert verdicts[("networks", "SegNet segments better than ENet (mean IoU)")] == "contradicts"
    assert verdicts[("networks", "SegNet segments better than ENet (class-average accuracy)")] == "contradicts"
    assert verdicts[("skip", "the shortcut branch lowers the roughness error (faster convergence)")] == undecided
    # 0.20, 0.21, 0.19 over the seeds: t = 34.64 on 2 df, p = 0.0008, still below 0.05 after Holm
    features = rows[("features", "the appearance features lessen the under-estimation of roughness (the predicted "
                                 "range shrinks less than from scratch)")]
    assert features[-1] == "supports" and features[6] == "0.0008"
    assert verdicts[("segmentation_lr", "lr 1e-3 reaches a higher mean IoU than 1e-2")] == "contradicts"
    assert verdicts[("kernel_lr", "1e-6 (5e-3 here) has a lower RMSE than 1e-7 (5e-4 here)")] == undecided
    assert verdicts[("init_comparison", "the Cityscapes weights initialise SegNet better than SUN RGB-D's")] == \
        "supports"
    tap = [key for key in rows if key[0] == "tap"]
    assert len(tap) == 1 and verdicts[tap[0]] == undecided
    # on the camera split, 0.2 below val in every point: the same verdicts as on val
    augmentation = ("augmentation", "the photometric augmentation improves the segmentation")
    assert verdicts[("augmentation", "the photometric augmentation makes the segmentation generalise to another "
                     "camera (mean IoU on the held-out camera split)")] == verdicts[augmentation] == "contradicts"
    assert verdicts[("freeze", "fine-tuning every layer overfits: a frozen first layer generalises better to another "
                     "camera (mean IoU on the held-out camera split)")] == "supports"
    assert "trained their points at the profile&#39;s smaller sizes" in html


def test_a_claim_whose_experiment_did_not_run_says_how_to_run_it():
    from src.report.experiments import decision

    assert decision(thesis.CLAIMS[0], (None, None), None, None) == \
        "not run: python -m src.sweep +experiment=networks (or dvc repro experiment@networks)"


def test_a_generalisation_claim_of_points_not_scored_on_the_camera_split_says_so():
    from src.report.cells import Cell
    from src.report.experiments import decision

    claim = next(claim for claim in thesis.CLAIMS if claim.metric == "camera_mean_iou")
    unscored = ({}, Cell("n/a"))
    assert decision(claim, (unscored, unscored), None, None) == (
        f"not measured: no camera_mean_iou in experiment {claim.experiment}'s table (its points were not scored on "
        "the camera split: sweep.camera_dir)")


def test_a_table_written_before_the_camera_columns_existed_gives_not_measured(tmp_path):
    from src.report.experiments import claim_comparisons, decision
    from src.report.inputs import load_inputs

    write_report_inputs(tmp_path)
    for table in ("results.csv", "summary.csv"):
        path = tmp_path / "experiments" / "freeze" / table
        frame = pd.read_csv(path)
        frame.drop(columns=[column for column in frame if column.startswith("camera_")]).to_csv(path, index=False)
    params = yaml.safe_load((tmp_path / "params.yaml").read_text(encoding="utf-8"))
    inputs = load_inputs(tmp_path, as_params(params), tmp_path / "params.yaml")
    found = {claim.statement: decision(claim, arms, comparison, None)
             for claim, arms, comparison in claim_comparisons(inputs)
             if claim.experiment == "freeze"}
    assert found["fine-tuning every layer overfits: a frozen first layer generalises better to another camera "
                 "(mean IoU on the held-out camera split)"].startswith("not measured: no camera_mean_iou")
    assert not found["freezing the second convolution too underfits"].startswith("not measured")


def test_no_sweeps_is_said_so(tmp_path, figures_drawn_once):
    write_report_inputs(tmp_path, sweeps=False)
    html = render(tmp_path)
    assert "no sweeps run" in html


def test_each_trained_network_names_the_weights_file_it_started_from(rendered):
    _, _, html = rendered
    rows = {row[0]["value_text"]: [cell["value_text"] for cell in row[1:]]
            for row in parse(html).tables["initial-weights"]}
    assert rows["SegNet"] == ["cityscapes.pt", "a" * 64, f"segnet_cityscapes.prototxt (sha256 {'1' * 64}); "
                              f"segnet_cityscapes.caffemodel (sha256 {'2' * 64})", "—", "—", "—"]
    assert rows["ENet"] == ["none: from scratch", "—", "—", "—", "—", "—"]     # no source task: not a stand-in


def test_the_init_comparison_shows_each_file_with_its_kept_and_best_epoch(rendered):
    _, payloads, html = rendered
    rows = {row[0]["value_text"]: row for row in parse(html).tables["figure-c2"]}
    assert list(rows) == ["cityscapes", "sun_rgbd"]
    for number, name in enumerate(rows):
        cells = rows[name]
        summary = payloads[f"models/init/{name}/summary.json"]
        assert [cell["value_text"] for cell in cells[1:3]] == [INIT_FILES[name]["file"], INIT_FILES[name]["sha256"]]
        assert cells[4]["data-source"] == f"models/init/{name}/summary.json#val_mean_iou"
        assert cells[4]["value_text"] == format_number(summary["val_mean_iou"])        # the kept (best val) epoch: 2
        assert cells[5]["value_text"] == format_number(0.5 - 0.1 * number)            # the best: epoch 2
        assert "epoch 2 of" in cells[5]["title"]
        assert cells[7]["value_text"] == f"{0.41 - 0.1 * number:.4f} ± 0.0100"         # seeds 0.4 - 0.1 n + 0.01 k
    assert "Cityscapes initialises SegNet better" in html
    # 0.1 at every seed: a paired t-test's p is ~0
    assert "cityscapes − sun_rgbd = +0.1000 mean IoU, paired t p &lt; 0.0001 (unadjusted" in html
    assert re.search(r'<figure id="figure-c2">\s*<img src="data:image/png;base64,', html)
    caption = html[html.index('<figure id="figure-c2">'):].split("</figure>")[0]
    assert "from cityscapes 0.4100 ± 0.0100 (3 seeds); from sun_rgbd 0.3100 ± 0.0100 (3 seeds)" in caption


def test_without_two_weights_files_the_init_comparison_says_what_it_needs(tmp_path, figures_drawn_once):
    write_report_inputs(tmp_path, init=False)
    html = render(tmp_path)
    assert parse(html).tables.get("figure-c2", []) == []
    assert "Not run: it needs two or more weights files (given: cityscapes)" in html
    assert "init_comparison.weights.sun_rgbd=PATH" in html


# ------------------------------------------------------------------------------------------- errors

@pytest.mark.parametrize("relative", ["data/terrain/stats.json", "metrics/segmentation.json", "metrics/roughness.json",
                                      "metrics/camera.json", "metrics/timing.json",
                                      "evaluation/confusion_matrices.json",
                                      "evaluation/segmentation_samples.npz", "evaluation/roughness_samples.npz",
                                      "models/seg/enet/history.tsv", "models/rough/adam-euclidean/history.tsv",
                                      "models/rough/sgd-berhu/summary.json", "metrics/traverse.json",
                                      "models/seg/segnet/summary.json", "models/init/comparison.json",
                                      "models/init/sun_rgbd/history.tsv", "models/init/curves.csv",
                                      "traverse/default.jsonl", "traverse/hilly.jsonl"])
def test_a_missing_input_is_one_line_naming_it(report_root, relative):
    (report_root / relative).unlink()
    with pytest.raises(DataError) as raised:
        render(report_root)
    message = str(raised.value)
    assert message.startswith(f"{relative}: missing") and "\n" not in message


@pytest.mark.parametrize(("relative", "edit", "expected"), [
    ("metrics/segmentation.json", lambda d: d["models"]["segnet"]["with_threshold"].update(mean_iou="high"),
     "'models.segnet.with_threshold.mean_iou' is \"high\""),
    ("metrics/roughness.json", lambda d: d.update(selected="sgd-nothing"), "'selected' is 'sgd-nothing'"),
    ("metrics/timing.json", lambda d: d["records"][0].pop("ms_median"), "no key 'records.0.ms_median'"),
    ("evaluation/confusion_matrices.json", lambda d: d["models"]["enet"]["with_threshold"].pop(),
     "'models.enet.with_threshold' is not a 6x7 matrix"),
    ("metrics/traverse.json", lambda d: d["courses"]["hilly"]["wrong_state"].pop("bent_on_flat"),
     "no key 'courses.hilly.wrong_state.bent_on_flat'"),
    ("metrics/traverse.json", lambda d: d["courses"]["default"]["switches"][0].update(latency_frames="soon"),
     "'courses.default.switches.0.latency_frames' is \"soon\": input should be a valid integer"),
    ("metrics/traverse.json", lambda d: d.update(course_order=["default"]),
     "metrics/traverse.json: course_order: ['default'] does not list each of the courses ['default', 'hilly'] once"),
])
def test_a_malformed_input_is_one_line_naming_file_and_key(report_root, relative, edit, expected):
    path = report_root / relative
    payload = json.loads(path.read_text())
    edit(payload)
    path.write_text(json.dumps(payload))
    with pytest.raises(DataError) as raised:
        render(report_root)
    assert str(raised.value).startswith(f"{relative}: ") and expected in str(raised.value)
    assert "\n" not in str(raised.value)


def test_unreadable_files_are_one_line_errors(report_root):
    (report_root / "metrics/timing.json").write_text("{not json")
    with pytest.raises(DataError, match=r"^metrics/timing.json: not valid JSON"):
        render(report_root)
    write_report_inputs(report_root.parent / "other")
    (report_root / "metrics/timing.json").write_text((report_root.parent / "other/metrics/timing.json").read_text())
    (report_root / "evaluation/roughness_samples.npz").write_bytes(b"PK\x03\x04 broken")
    with pytest.raises(DataError, match=r"^evaluation/roughness_samples.npz: not a readable .npz"):
        render(report_root)


# -------------------------------------------------------------------------------------------- stage

def test_the_stage_writes_the_report_and_prints_its_path(report_root, monkeypatch, capsys):
    from src.core.stage import run_stage
    from stages import report as report_stage

    monkeypatch.chdir(report_root)
    run_stage("report", report_stage.stage)
    html = (report_root / "reports/index.html").read_text(encoding="utf-8")
    assert html.startswith("<!DOCTYPE html>") and html.rstrip().endswith("</html>")
    assert "reports/index.html" in capsys.readouterr().out


def test_the_stage_leaves_no_partial_report_when_rendering_fails(report_root, monkeypatch):
    from src.report import render as render_module
    from stages import report as report_stage

    monkeypatch.chdir(report_root)
    target = report_root / "reports/index.html"
    target.write_text("the previous report\n")

    def broken(*_arguments):
        raise RuntimeError("a figure failed half-way")

    monkeypatch.setattr(render_module, "all_figures", broken)
    with pytest.raises(RuntimeError):
        report_stage.stage(as_params(yaml.safe_load((report_root / "params.yaml").read_text())))
    assert target.read_text() == "the previous report\n"
    assert sorted(path.name for path in target.parent.iterdir()) == ["index.html", "sweeps"]


def test_a_stage_error_is_one_line_and_exit_1(report_root, monkeypatch, capsys):
    from src.core.stage import run_stage
    from stages import report as report_stage

    monkeypatch.chdir(report_root)
    (report_root / "metrics/timing.json").unlink()
    with pytest.raises(SystemExit) as raised:
        run_stage("report", report_stage.stage)
    assert raised.value.code == 1
    error = capsys.readouterr().err.strip()
    assert error == ("error: report: metrics/timing.json: missing (written by stage benchmark: "
                     "run `dvc repro benchmark`)")
    assert not (report_root / "reports/index.html").exists()


def test_a_sweep_table_without_its_columns_is_one_line_naming_it(report_root):
    (report_root / "reports/sweeps/optimizer=sgd,adam/results.csv").write_text("a,b\n1,2\n")
    with pytest.raises(DataError, match=r"^reports/sweeps/optimizer=sgd,adam/results.csv: no column job, error"):
        render(report_root)


def test_a_missing_params_key_is_a_config_error(report_root):
    from src.core.errors import ConfigError

    params = yaml.safe_load((report_root / "params.yaml").read_text())
    del params["report"]
    with pytest.raises(ConfigError, match=r"config key report: is not set"):
        build_report(report_root, as_params(params), report_root / "params.yaml", generated_at=GENERATED_AT)


def test_metrics_of_another_confidence_threshold_are_flagged(report_root, figures_drawn_once):
    params = yaml.safe_load((report_root / "params.yaml").read_text())
    params["inference"]["confidence_threshold"] = 0.5
    html = build_report(report_root, as_params(params), report_root / "params.yaml", generated_at=GENERATED_AT)
    assert "Stale metrics: params.yaml sets inference.confidence_threshold = 0.5" in html
    assert "Stale metrics" not in render(report_root)


def test_sweeps_outside_the_repository_are_found_and_linked(report_root, tmp_path, figures_drawn_once):
    import shutil

    outside = tmp_path / "elsewhere"
    shutil.move(report_root / "reports/sweeps", outside)
    params = yaml.safe_load((report_root / "params.yaml").read_text())
    params["report"]["sweeps_dir"] = str(outside)
    parsed = parse(build_report(report_root, as_params(params), report_root / "params.yaml", generated_at=GENERATED_AT))
    assert "optimizer=sgd,adam" in {row[0]["value_text"] for row in parsed.tables["sweeps"]}
    assert "../../elsewhere/optimizer=sgd,adam/results.html" in parsed.urls
    assert parsed.tables["experiment-freeze"]                 # the summaries are found there too


# ------------------------------------------------------------------------------------ robot (Sec. V-C)

def test_the_robot_section_shows_the_policy_the_threshold_rule_and_every_course(rendered):
    _, payloads, html = rendered
    parsed = parse(html)
    traverse = payloads["metrics/traverse.json"]
    rows = {row[0]["value_text"]: row for row in parsed.tables["section-vc"]}
    threshold = rows["roughness threshold (cm, on the model's output)"]
    assert threshold[1]["value_text"] == "0.3" and threshold[2]["value_text"] == "0.1000"
    assert threshold[2]["data-source"] == "metrics/traverse.json#roughness_threshold.cm"
    assert rows["… wrong-state frames"][2]["data-source"] == "metrics/traverse.json#courses.default.wrong_state_frames"
    assert "The threshold is not the thesis&#39;s 0.3 cm" in html and "calibrated on the val split" in html
    rule = {row[0]["value_text"]: row[1] for row in parsed.tables["robot-threshold"]}
    assert rule["threshold on the output (cm)"]["data-source"] == (
        "metrics/traverse.json#roughness_threshold.calibration.threshold_cm")
    assert rule["… with ground truth above the cut"]["value_text"] == "400"
    courses = parsed.tables["traverse-courses"]
    assert [row[0]["value_text"] for row in courses] == ["default", "hilly"]
    assert [cell["value_text"] for cell in courses[1][-4:]] == ["missed", "missed", "met", "met"]
    switches = parsed.tables["traverse-switches"]
    assert [(row[0]["value_text"], row[4]["value_text"]) for row in switches] == [
        ("default", "2"), ("default", "5"), ("default", "n/a"), ("hilly", "2"), ("hilly", "5"), ("hilly", "n/a")]
    assert "never switched before the next change" in switches[2][4]["text"]
    assert [row[1]["value_text"] for row in parsed.tables["traverse-roughness"]] == [
        "flat", "rough", "deformable (sand/grass)"] * 2
    assert traverse["courses"]["default"]["roughness_by_terrain"]["rough"]["median_cm"]["median"] == pytest.approx(0.14)
    assert 'id="robot"' in html and "traverse/default.jsonl" in html and "traverse/hilly.jsonl" in html
    assert re.search(r'<figure id="figure-9-hilly">\s*<img src="data:image/png;base64,', html)


def test_a_threshold_set_by_hand_is_said_so(report_root, figures_drawn_once):
    path = report_root / "metrics/traverse.json"
    payload = json.loads(path.read_text())
    payload["roughness_threshold"] = {"cm": 0.3, "source": "robot.roughness_threshold_cm"}
    path.write_text(json.dumps(payload))
    html = render(report_root)
    assert "The threshold is not the thesis" not in html and "is set by hand (robot.roughness_threshold_cm)" in html


@pytest.mark.parametrize(("edit", "expected"), [
    (lambda lines: lines.__setitem__(2, "{broken"), "traverse/hilly.jsonl: line 3: not valid JSON"),
    (lambda lines: lines.pop(4), "traverse/hilly.jsonl: line 5: 'frame' is 5, not 4"),
    (lambda lines: lines.__setitem__(0, lines[0].replace('"state":"stretched"', '"state":"crouched"')),
     "traverse/hilly.jsonl: line 1: 'decision.state' is \"crouched\": input should be 'stretched' or 'bent'"),
    (lambda lines: lines.pop(), "traverse/hilly.jsonl: 29 frames, but metrics/traverse.json counts 30"),
])
def test_a_malformed_decisions_file_is_one_line_naming_the_line(report_root, edit, expected):
    path = report_root / "traverse/hilly.jsonl"
    lines = path.read_text().splitlines()
    edit(lines)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError) as raised:
        render(report_root)
    assert str(raised.value).startswith(expected) and "\n" not in str(raised.value)


def test_the_study_settings_table_marks_a_departure_beside_the_converted_values_result(tmp_path):
    """Each solver key: the study's Caffe value, the converted one, params.yaml's; a departure is "ours, not
    the study's", with both values' results from the experiment that swept them."""
    from types import SimpleNamespace

    from src.core.config import as_params
    from src.report.inputs import load_sweep
    from src.report.study_settings import study_settings_table

    write_experiment(tmp_path / "experiments/segmentation_lr", "segmentation_lr", EXPERIMENT_RUNS["segmentation_lr"],
                     pipeline=True)
    params = as_params(yaml.safe_load(compose_params(["profile=smoke", "segmentation_training.learning_rate=1e-2",
                                                      "optimizers.adam.eps=1e-8"])))
    experiment = load_sweep(tmp_path, tmp_path / "experiments/segmentation_lr")
    inputs = SimpleNamespace(params=params, experiments=[experiment], sweeps=[])
    rows = {row[0].text: [cell.text for cell in row] for row in study_settings_table(inputs).rows}
    assert rows["optimizers.sgd.learning_rate"][1:5] == ["1e-07", "0.0005", "0.0005", "the study's"]
    assert rows["optimizers.sgd.weight_decay"][1:5] == ["0.0005", "1e-07", "1e-07", "the study's"]
    assert rows["optimizers.adam.betas"][1:5] == ["0.9, 0.999", "0.9, 0.999", "0.9, 0.999", "the study's"]
    lr = rows["segmentation_training.learning_rate"]
    assert lr[1:5] == ["0.001", "0.001", "0.01", "ours, not the study's"]
    assert lr[5:7] == ["0.3000 ± 0.0000", "0.1000 ± 0.0000"]          # 1e-2's seeds, then 1e-3's
    assert lr[7].startswith("experiment segmentation_lr, val_mean_iou, 3 seeds: fewer than the 5")
    eps = rows["optimizers.adam.eps"]                                # a departure no experiment measures
    assert eps[4] == "ours, not the study's" and eps[7] == "—" and eps[5] == "—"
