"""What the report reads: the files the pipeline's stages wrote (never a model), each checked against
its schema. Any problem is one DataError naming the file and the key."""

from __future__ import annotations

import hashlib
import json
import math
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from src.errors import DataError
from src.params import require

TERRAIN_STATS = "data/terrain/stats.json"
SEGMENTATION_METRICS = "metrics/segmentation.json"
ROUGHNESS_METRICS = "metrics/roughness.json"
TIMING = "metrics/timing.json"
CONFUSION_MATRICES = "evaluation/confusion_matrices.json"
SEGMENTATION_SAMPLES = "evaluation/segmentation_samples.npz"
ROUGHNESS_SAMPLES = "evaluation/roughness_samples.npz"
SEGMENTATION_MODELS = "models/seg"
ROUGHNESS_MODELS = "models/rough"
TRAVERSE_METRICS = "metrics/traverse.json"
TRAVERSE_DECISIONS = "traverse/decisions.jsonl"

WRITTEN_BY = {TERRAIN_STATS: "build_terrain", SEGMENTATION_METRICS: "evaluate", ROUGHNESS_METRICS: "evaluate",
              TIMING: "benchmark", CONFUSION_MATRICES: "evaluate", SEGMENTATION_SAMPLES: "evaluate",
              ROUGHNESS_SAMPLES: "evaluate", SEGMENTATION_MODELS: "train_segmentation",
              ROUGHNESS_MODELS: "train_roughness", TRAVERSE_METRICS: "traverse", TRAVERSE_DECISIONS: "traverse"}
VARIANTS = ("without_threshold", "with_threshold")
SEGMENTATION_CURVE_COLUMNS = ("epoch", "train_loss", "val_mean_iou", "val_class_average_accuracy",
                              "val_mean_iou_thresholded")
ROUGHNESS_CURVE_COLUMNS = ("epoch", "train_loss", "val_rmse", "val_rmsle")
TERRAINS = ("flat", "rough", "deformable")
ROBOT_STATES = ("stretched", "bent")
SWEEP_FIXED_COLUMNS = ("job", "val_mean_iou", "val_class_average_accuracy", "val_rmse", "val_rmsle",
                       "baseline_val_rmse", "seconds", "error", "overrides")


def one_line(text: object) -> str:
    return " ".join(str(text).split())


def missing_file(relative: str) -> DataError:
    stage = next((WRITTEN_BY[key] for key in WRITTEN_BY if relative.startswith(key)), None)
    hint = f" (written by stage {stage}: run `dvc repro {stage}`)" if stage else ""
    return DataError(relative, f"missing{hint}")


# -------------------------------------------------------------------------------------- JSON values

def load_json(root: Path, relative: str, kind: type = dict) -> dict | list:
    """The JSON file at root/relative, which must hold a `kind` (an object, or a list of records)."""
    path = root / relative
    if not path.is_file():
        raise missing_file(relative)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as error:
        raise DataError(relative, f"not UTF-8 text ({one_line(error)})") from error
    except json.JSONDecodeError as error:
        raise DataError(relative, f"not valid JSON ({error.msg} at line {error.lineno})") from error
    if not isinstance(data, kind):
        raise DataError(relative, "not a JSON object" if kind is dict else "not a JSON list")
    return data


def value_at(data: object, dotted: str, file: str) -> object:
    """data["a"]["b"][0] for "a.b.0"; DataError naming `file` and the key when a step is missing."""
    value = data
    for part in dotted.split("."):
        if isinstance(value, dict) and part in value:
            value = value[part]
        elif isinstance(value, list) and part.isdigit() and int(part) < len(value):
            value = value[int(part)]
        else:
            raise DataError(file, f"no key '{dotted}'")
    return value


def number_at(data: object, dotted: str, file: str, nullable: bool = False) -> float | None:
    value = value_at(data, dotted, file)
    if value is None and nullable:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        wanted = "a number or null" if nullable else "a finite number"
        raise DataError(file, f"'{dotted}' is {json.dumps(value)[:40]}, not {wanted}")
    return float(value)


def table_at(data: object, dotted: str, file: str) -> dict:
    value = value_at(data, dotted, file)
    if not isinstance(value, dict) or not value:
        raise DataError(file, f"'{dotted}' is not a non-empty table")
    return value


def list_at(data: object, dotted: str, file: str) -> list:
    value = value_at(data, dotted, file)
    if not isinstance(value, list):
        raise DataError(file, f"'{dotted}' is not a list")
    return value


def text_at(data: object, dotted: str, file: str) -> str:
    value = value_at(data, dotted, file)
    if not isinstance(value, str):
        raise DataError(file, f"'{dotted}' is not a string")
    return value


# ------------------------------------------------------------------------------------ each JSON file

def check_terrain_stats(stats: dict) -> None:
    file = TERRAIN_STATS
    for split in ("train", "val"):
        number_at(stats, f"images.{split}", file)
        for name, count in table_at(stats, f"pixel_counts.{split}", file).items():
            if isinstance(count, bool) or not isinstance(count, int) or count < 0:
                raise DataError(file, f"'pixel_counts.{split}.{name}' is not a pixel count")
    files = value_at(stats, "skipped.files", file)
    if not isinstance(files, list) or not all(isinstance(entry, dict) for entry in files):
        raise DataError(file, "'skipped.files' is not a list of {file, reason} entries")


def check_segmentation_metrics(metrics: dict) -> None:
    file = SEGMENTATION_METRICS
    number_at(metrics, "threshold", file)
    number_at(metrics, "val_images", file)
    for network in table_at(metrics, "models", file):
        for variant in VARIANTS:
            prefix = f"models.{network}.{variant}"
            for key in ("mean_iou", "class_average_accuracy", "pixel_accuracy"):
                number_at(metrics, f"{prefix}.{key}", file, nullable=True)
            for table in ("iou", "class_accuracy"):
                for name in table_at(metrics, f"{prefix}.{table}", file):
                    number_at(metrics, f"{prefix}.{table}.{name}", file, nullable=True)
    text_at(metrics, "absent_classes.names", file)
    text_at(metrics, "absent_classes.note", file)


def check_roughness_metrics(metrics: dict) -> None:
    file = ROUGHNESS_METRICS
    for key in ("val_patches", "valid_pixels", "ground_truth_range_cm.min", "ground_truth_range_cm.max",
                "baseline.mean_cm", "baseline.rmse", "baseline.rmsle"):
        number_at(metrics, key, file)
    models = table_at(metrics, "models", file)
    selected = text_at(metrics, "selected", file)
    if selected not in models:
        raise DataError(file, f"'selected' is '{selected}', which is not one of 'models'")
    for name in models:
        text_at(metrics, f"models.{name}.optimizer", file)
        text_at(metrics, f"models.{name}.loss", file)
        for key in ("rmse", "rmsle", "predicted_range_cm.min", "predicted_range_cm.max"):
            number_at(metrics, f"models.{name}.{key}", file)


def check_confusion_matrices(confusion: dict, networks: list[str]) -> None:
    file = CONFUSION_MATRICES
    classes, columns = value_at(confusion, "classes", file), value_at(confusion, "columns", file)
    if not isinstance(classes, list) or not isinstance(columns, list) or len(columns) != len(classes) + 1:
        raise DataError(file, "'classes' and 'columns' must be lists, columns = classes + unlabelled")
    for network in networks:
        for variant in VARIANTS:
            matrix = value_at(confusion, f"models.{network}.{variant}", file)
            rows_ok = isinstance(matrix, list) and len(matrix) == len(classes)
            if not rows_ok or not all(isinstance(row, list) and len(row) == len(columns) and
                                      all(isinstance(count, int) and not isinstance(count, bool) and count >= 0
                                          for count in row) for row in matrix):
                raise DataError(file, f"'models.{network}.{variant}' is not a {len(classes)}x{len(columns)} "
                                      "matrix of counts")


def check_timing(timing: dict) -> None:
    file = TIMING
    text_at(timing, "device", file)
    records = list_at(timing, "records", file)
    for index in range(len(records)):
        for key in ("model", "size", "path"):
            text_at(timing, f"records.{index}.{key}", file)
        for key in ("ms_median", "ms_min", "ms_max", "fps"):
            number_at(timing, f"records.{index}.{key}", file)


# benchmarks/<name>.py -> reports/benchmarks/<name>.json: run by hand, not by dvc repro (issue 7)
BENCHMARKS_DIR = "reports/benchmarks"
BENCHMARK_FILES = {name: f"{BENCHMARKS_DIR}/{name}.json"
                   for name in ("inference", "quantization", "training", "roughness", "realtime", "winograd")}
QUANTIZED_VARIANTS = ("eager", "onnxruntime", "onnxruntime_int8")
TRAINING_STEP_PARTS = ("data", "to_device", "forward_loss", "backward", "optimizer")
WINOGRAD_TRAINED_PATHS = ("folded", "compiled", "compiled_winograd_everywhere")


def check_records(records: list, file: str, texts: tuple[str, ...], numbers: tuple[str, ...]) -> None:
    for index in range(len(records)):
        check_record(records, index, file, texts, numbers)


def check_record(records: list, index: int, file: str, texts: tuple[str, ...], numbers: tuple[str, ...]) -> None:
    if not isinstance(records[index], dict):
        raise DataError(file, f"record {index} is not a JSON object")
    for key in texts:
        text_at(records, f"{index}.{key}", file)
    for key in numbers:
        number_at(records, f"{index}.{key}", file)


def check_inference_benchmark(records: list) -> None:
    """The reference record names the machine; a skipped path has no times (errors name the file's index)."""
    file = BENCHMARK_FILES["inference"]
    for index, record in enumerate(records):
        check_record(records, index, file, ("model",), ())
        if record["model"] != "reference":
            check_record(records, index, file, ("size", "path"),
                         () if "skipped" in record else ("ms_median", "ms_min", "ms_max", "fps"))


def check_quantization_benchmark(records: list) -> None:
    file = BENCHMARK_FILES["quantization"]
    check_records(records, file, ("model", "size"), ("int8_mean_iou_loss_points", "max_loss_points",
                  *(f"scores.{v}.without_threshold.mean_iou" for v in QUANTIZED_VARIANTS),
                  *(f"times.{v}.ms_median" for v in QUANTIZED_VARIANTS)))
    for index, record in enumerate(records):
        if not isinstance(record.get("int8_kept"), bool):
            raise DataError(file, f"'{index}.int8_kept' is not true or false")


def check_training_benchmark(benchmark: dict) -> None:
    file = BENCHMARK_FILES["training"]
    numbers = ("data_loading_share", "ms_per_step", "samples_per_s",
               *(f"parts.{part}.share" for part in TRAINING_STEP_PARTS))
    check_records(list_at(benchmark, "records", file), file, ("training", "stage"), numbers)


def check_roughness_benchmark(benchmark: dict) -> None:
    file = BENCHMARK_FILES["roughness"]
    for key in ("patches", "points_per_s", "seconds", "projected_2255_s", "target_s"):
        number_at(benchmark, key, file)


def check_realtime_benchmark(benchmark: dict) -> None:
    file = BENCHMARK_FILES["realtime"]
    check_records(list_at(benchmark, "records", file), file, ("network", "path"),
                  ("total.ms_median", "total.fps", "camera_fps"))


def check_winograd_benchmark(benchmark: dict) -> None:
    file = BENCHMARK_FILES["winograd"]
    check_records(list_at(benchmark, "layers", file), file, ("size",),
                  ("in_channels", "out_channels", "layers", "direct_ms", "winograd_ms", "winograd_speedup",
                   "direct_max_error", "winograd_max_error"))
    number_at(benchmark, "wide_channels", file)
    for key in ("val_images", "tolerance", "eager_val_mean_iou.without_threshold"):
        number_at(benchmark, f"trained.{key}", file)
    for path in WINOGRAD_TRAINED_PATHS:
        for key in ("max_abs_diff_vs_eager", "logits_within_tolerance", "label_agreement_vs_eager",
                    "images_pooling_as_eager", "max_abs_diff_where_pooling_as_eager", "val_mean_iou.without_threshold"):
            number_at(benchmark, f"trained.paths.{path}.{key}", file)


BENCHMARK_CHECKS = {"inference": (list, check_inference_benchmark),
                    "quantization": (list, check_quantization_benchmark),
                    "training": (dict, check_training_benchmark), "roughness": (dict, check_roughness_benchmark),
                    "realtime": (dict, check_realtime_benchmark), "winograd": (dict, check_winograd_benchmark)}


def load_benchmarks(root: Path) -> dict[str, dict | list]:
    """The benchmark results that are there, by name, each checked; a file not there is left out."""
    results = {}
    for name, file in BENCHMARK_FILES.items():
        if (root / file).is_file():
            kind, check = BENCHMARK_CHECKS[name]
            results[name] = load_json(root, file, kind)
            check(results[name])
    return results


def check_traverse_metrics(metrics: dict) -> None:
    file = TRAVERSE_METRICS
    for key in ("frames", "roughness_threshold_cm", "majority_fraction", "deformable_fraction", "confirm_frames",
                "hold_frames", "hold_distance_m", "speed_m_s", "frame_rate_hz", "wrong_state_frames",
                "wrong_state.stretched_on_rough", "wrong_state.stretched_in_hold", "wrong_state.bent_on_flat",
                "toggles", "expected_toggles", "missed_switches", "terrain_accuracy"):
        number_at(metrics, key, file)
    for state in ROBOT_STATES:
        number_at(metrics, f"states.{state}.com_height_m", file)
        number_at(metrics, f"states.{state}.support_polygon_m2", file)
    switches = list_at(metrics, "switches", file)
    for index in range(len(switches)):
        for key in ("from", "to", "target_state"):
            text_at(metrics, f"switches.{index}.{key}", file)
        number_at(metrics, f"switches.{index}.frame", file)
        number_at(metrics, f"switches.{index}.latency_frames", file, nullable=True)
        number_at(metrics, f"switches.{index}.expected_latency_frames", file, nullable=True)
    for terrain in table_at(metrics, "roughness_by_terrain", file):
        prefix = f"roughness_by_terrain.{terrain}"
        for key in ("frames", "median_cm.min", "median_cm.median", "median_cm.max", "p95_cm_median",
                    *(f"seen_as.{seen}" for seen in TERRAINS)):
            number_at(metrics, f"{prefix}.{key}", file)


def load_decisions(root: Path, relative: str = TRAVERSE_DECISIONS) -> list[dict]:
    """traverse/decisions.jsonl: one JSON object per frame, in frame order, with what the figure plots."""
    path = root / relative
    if not path.is_file():
        raise missing_file(relative)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError as error:
        raise DataError(relative, f"not UTF-8 text ({one_line(error)})") from error
    records = []
    for number, line in enumerate(lines, start=1):
        where = f"{relative}: line {number}"
        try:
            record = json.loads(line)
        except json.JSONDecodeError as error:
            raise DataError(where, f"not valid JSON ({error.msg})") from error
        if not isinstance(record, dict):
            raise DataError(where, "not a JSON object")
        if value_at(record, "frame", where) != number - 1:
            raise DataError(where, f"'frame' is {json.dumps(record['frame'])[:20]}, not {number - 1} (frame order)")
        for key in ("observation.roughness_cm_p05", "observation.roughness_cm_median", "observation.roughness_cm_p95",
                    "observation.rough_fraction", "observation.deformable_fraction", "decision.com_height_m"):
            number_at(record, key, where)
        for key, allowed in (("truth", TERRAINS), ("decision.terrain", TERRAINS), ("decision.state", ROBOT_STATES),
                             ("expected_state", ROBOT_STATES)):
            if text_at(record, key, where) not in allowed:
                raise DataError(where, f"'{key}' is '{value_at(record, key, where)}', not one of {list(allowed)}")
        text_at(record, "segment", where)
        records.append(record)
    if not records:
        raise DataError(relative, "no frames")
    return records


# ----------------------------------------------------------------------------------- arrays, tables

def load_npz(root: Path, relative: str, required: dict[str, int]) -> dict[str, np.ndarray]:
    """The arrays of an .npz (no pickles), with `required` {name: number of dimensions} checked and
    the same first dimension (the samples) for all of them."""
    path = root / relative
    if not path.is_file():
        raise missing_file(relative)
    try:
        with np.load(path, allow_pickle=False) as archive:
            arrays = {name: archive[name] for name in archive.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as error:
        raise DataError(relative, f"not a readable .npz of plain arrays ({one_line(error)})") from error
    for name, dimensions in required.items():
        if name not in arrays:
            raise DataError(relative, f"no array '{name}'")
        if arrays[name].ndim != dimensions:
            raise DataError(relative, f"array '{name}' has {arrays[name].ndim} dimensions, not {dimensions}")
    samples = {arrays[name].shape[0] for name in arrays}
    if len(samples) > 1:
        raise DataError(relative, "its arrays hold different numbers of samples")
    if arrays["images"].shape[-1] != 3 or arrays["images"].dtype != np.uint8:
        raise DataError(relative, "array 'images' is not (n, H, W, 3) uint8")
    if arrays["truth"].shape != arrays["images"].shape[:3]:
        raise DataError(relative, "array 'truth' does not match the images in size")
    return arrays


def load_tsv(root: Path, relative: str, columns: tuple[str, ...]):
    """A training curve (history.tsv): the columns the report plots, one row per epoch."""
    import pandas as pd

    path = root / relative
    if not path.is_file():
        raise missing_file(relative)
    try:
        frame = pd.read_csv(path, sep="\t")
    except (OSError, ValueError, pd.errors.ParserError) as error:
        raise DataError(relative, f"not a readable tab-separated table ({one_line(error)})") from error
    absent = [column for column in columns if column not in frame.columns]
    if absent:
        raise DataError(relative, f"no column {', '.join(absent)}")
    if frame.empty:
        raise DataError(relative, "no rows (no epoch trained)")
    frame = frame[list(columns)]
    if not all(pd.api.types.is_numeric_dtype(frame[column]) for column in columns):
        raise DataError(relative, "a column holds something other than numbers")
    return frame


@dataclass(frozen=True)
class Sweep:
    """One reports/sweeps/<name>/results.csv (src/sweep.py): its jobs and where its table is."""

    name: str
    csv: str                      # as shown: relative to the repository when inside it
    html: Path | None             # results.html (absolute), None when absent
    frame: object                 # pandas.DataFrame, one row per job
    swept: tuple[str, ...]


def shown_path(path: Path, root: Path) -> str:
    """`path` relative to `root` when inside it, else as it is (a sweeps_dir may be absolute)."""
    try:
        return path.resolve().relative_to(root.resolve()).as_posix()
    except ValueError:
        return path.as_posix()


def load_sweeps(root: Path, sweeps_dir: str) -> list[Sweep]:
    """Every sweep table under `sweeps_dir`, by name; none is normal (no sweep run)."""
    import pandas as pd

    directory = root / sweeps_dir
    sweeps = []
    for path in sorted(directory.glob("*/results.csv")) if directory.is_dir() else []:
        relative = shown_path(path, root)
        try:
            frame = pd.read_csv(path, keep_default_na=True)
        except (OSError, ValueError, pd.errors.ParserError) as error:
            raise DataError(relative, f"not a readable CSV table ({one_line(error)})") from error
        absent = [column for column in ("job", "error") if column not in frame.columns]
        if absent:
            raise DataError(relative, f"no column {', '.join(absent)} (not a table of src.sweep)")
        html = path.with_name("results.html")
        swept = tuple(column for column in frame.columns if column not in SWEEP_FIXED_COLUMNS)
        sweeps.append(Sweep(path.parent.name, relative, html.resolve() if html.is_file() else None, frame, swept))
    return sweeps


# ---------------------------------------------------------------------------------------- all of it

@dataclass
class ReportInputs:
    params: dict
    params_sha256: str
    terrain_stats: dict
    segmentation: dict
    roughness: dict
    confusion: dict
    timing: dict
    segmentation_samples: dict[str, np.ndarray]
    roughness_samples: dict[str, np.ndarray]
    segmentation_curves: dict = field(default_factory=dict)    # network -> DataFrame
    roughness_curves: dict = field(default_factory=dict)       # <optimizer>-<loss> -> DataFrame
    roughness_summaries: dict = field(default_factory=dict)    # <optimizer>-<loss> -> summary.json
    sweeps: list[Sweep] = field(default_factory=list)
    traverse: dict = field(default_factory=dict)                # metrics/traverse.json
    traverse_decisions: list[dict] = field(default_factory=list)   # traverse/decisions.jsonl, one per frame
    benchmarks: dict = field(default_factory=dict)              # name -> reports/benchmarks/<name>.json
    files: list[tuple[str, str]] = field(default_factory=list)   # (path, sha256) of every file read

    @property
    def networks(self) -> list[str]:
        return ordered(self.segmentation["models"], ("segnet", "enet"))

    @property
    def roughness_models(self) -> list[str]:
        return ordered(self.roughness["models"], (f"{optimizer}-{loss}" for optimizer in ("adam", "rmsprop", "sgd")
                                                  for loss in ("berhu", "euclidean")))


def ordered(names, preferred) -> list[str]:
    """`names` with those of `preferred` first, in its order, the others after them sorted."""
    preferred = [name for name in preferred if name in names]
    return preferred + sorted(name for name in names if name not in preferred)


def sha256_of(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def load_inputs(root: Path, params: dict, params_file: Path) -> ReportInputs:
    """Read and check everything the report shows; DataError on the first problem."""
    root = Path(root)
    sweeps_dir = require(params, "report.sweeps_dir")
    terrain_stats = load_json(root, TERRAIN_STATS)
    check_terrain_stats(terrain_stats)
    segmentation = load_json(root, SEGMENTATION_METRICS)
    check_segmentation_metrics(segmentation)
    roughness = load_json(root, ROUGHNESS_METRICS)
    check_roughness_metrics(roughness)
    timing = load_json(root, TIMING)
    check_timing(timing)
    inputs = ReportInputs(params=params, params_sha256=sha256_of(params_file), terrain_stats=terrain_stats,
                          segmentation=segmentation, roughness=roughness, confusion=load_json(root, CONFUSION_MATRICES),
                          timing=timing, segmentation_samples={}, roughness_samples={})
    check_confusion_matrices(inputs.confusion, inputs.networks)
    inputs.segmentation_samples = load_npz(root, SEGMENTATION_SAMPLES, {"names": 1, "images": 4, "truth": 3,
                                           **{f"predicted_{network}": 3 for network in inputs.networks}})
    inputs.roughness_samples = load_npz(root, ROUGHNESS_SAMPLES, {"names": 1, "images": 4, "truth": 3, "valid": 3,
                                        f"predicted_{roughness['selected']}": 3})
    for network in inputs.networks:
        inputs.segmentation_curves[network] = load_tsv(root, f"{SEGMENTATION_MODELS}/{network}/history.tsv",
                                                       SEGMENTATION_CURVE_COLUMNS)
    for name in inputs.roughness_models:
        inputs.roughness_curves[name] = load_tsv(root, f"{ROUGHNESS_MODELS}/{name}/history.tsv",
                                                 ROUGHNESS_CURVE_COLUMNS)
        summary_file = f"{ROUGHNESS_MODELS}/{name}/summary.json"
        summary = load_json(root, summary_file)
        number_at(summary, "mean_baseline.val_rmse", summary_file)
        inputs.roughness_summaries[name] = summary
    inputs.traverse = load_json(root, TRAVERSE_METRICS)
    check_traverse_metrics(inputs.traverse)
    inputs.traverse_decisions = load_decisions(root)
    if len(inputs.traverse_decisions) != inputs.traverse["frames"]:
        raise DataError(TRAVERSE_DECISIONS, f"{len(inputs.traverse_decisions)} frames, but {TRAVERSE_METRICS} "
                                            f"counts {inputs.traverse['frames']:g} (written by different runs)")
    inputs.sweeps = load_sweeps(root, str(sweeps_dir))
    inputs.benchmarks = load_benchmarks(root)
    read = [TERRAIN_STATS, SEGMENTATION_METRICS, ROUGHNESS_METRICS, TIMING, CONFUSION_MATRICES, SEGMENTATION_SAMPLES,
            ROUGHNESS_SAMPLES, *(f"{SEGMENTATION_MODELS}/{network}/history.tsv" for network in inputs.networks),
            *(f"{ROUGHNESS_MODELS}/{name}/{file}" for name in inputs.roughness_models
              for file in ("history.tsv", "summary.json")), TRAVERSE_METRICS, TRAVERSE_DECISIONS,
            *(sweep.csv for sweep in inputs.sweeps), *(BENCHMARK_FILES[name] for name in inputs.benchmarks)]
    inputs.files = [(relative, sha256_of(root / relative)) for relative in read]   # root / absolute = absolute
    return inputs
