"""What the report reads: the files the pipeline's stages wrote (never a model), each checked against
its schema in src/core/outputs.py, plus the few rules that tie files together. Any problem is one
DataError naming the file and the key."""

from __future__ import annotations

import hashlib
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from src.core import outputs, paths
from src.core.config import Params
from src.core.config.models import TRAINED_NETWORKS
from src.core.config.training import LOSSES, OPTIMIZERS, PIPELINE_EXPERIMENTS
from src.core.errors import DataError
from src.core.outputs import (
    ROUGHNESS_CURVE_COLUMNS,
    ROUGHNESS_SAMPLE_ARRAYS,
    SEGMENTATION_CURVE_COLUMNS,
    SEGMENTATION_SAMPLE_ARRAYS,
    check_arrays,
    missing_file,
    read_lines,
    read_output,
)
from src.report import hand_run_files
from src.report.hand_run_files import BENCHMARK_SCHEMAS, QUANTIZED_VARIANTS, TRAINING_STEP_PARTS, WINOGRAD_TRAINED_PATHS
from src.robot import records as traverse_files

TERRAIN_STATS = paths.TERRAIN_STATS.as_posix()
SEGMENTATION_METRICS = paths.SEGMENTATION_METRICS.as_posix()
ROUGHNESS_METRICS = paths.ROUGHNESS_METRICS.as_posix()
CAMERA_METRICS = paths.CAMERA_METRICS.as_posix()
TIMING = paths.TIMING.as_posix()
CONFUSION_MATRICES = (paths.EVALUATION / "confusion_matrices.json").as_posix()
SEGMENTATION_SAMPLES = (paths.EVALUATION / "segmentation_samples.npz").as_posix()
ROUGHNESS_SAMPLES = (paths.EVALUATION / "roughness_samples.npz").as_posix()
SEGMENTATION_MODELS = paths.SEGMENTATION_MODELS.as_posix()
ROUGHNESS_MODELS = paths.ROUGHNESS_MODELS.as_posix()
INIT_MODELS = paths.INIT_MODELS.as_posix()
PRETRAINED_MODELS = paths.PRETRAINED_MODELS.as_posix()
INIT_COMPARISON = paths.INIT_COMPARISON.as_posix()
TRAVERSE_METRICS = paths.TRAVERSE_METRICS.as_posix()
SWEEP_FIXED_COLUMNS = ("job", *outputs.SWEEP_COLUMNS)
REFERENCE = paths.REFERENCE.as_posix()
DATA_FOLDERS = tuple(folder.as_posix() for folder in (paths.RAW, paths.CAMERA, paths.TERRAIN, paths.ROUGHNESS))
# python -m benchmarks.<name> -> reports/benchmarks/<name>.json: run by hand, not by dvc repro
BENCHMARK_FILES = {name: (paths.BENCHMARKS / f"{name}.json").as_posix() for name in BENCHMARK_SCHEMAS}

__all__ = ["BENCHMARK_FILES", "CONFUSION_MATRICES", "DATA_FOLDERS", "INIT_COMPARISON", "INIT_MODELS",
           "PRETRAINED_MODELS", "QUANTIZED_VARIANTS", "REFERENCE", "ROUGHNESS_MODELS", "ROUGHNESS_SAMPLES",
           "SEGMENTATION_MODELS", "SEGMENTATION_SAMPLES", "TERRAIN_STATS", "TIMING", "TRAINING_STEP_PARTS",
           "TRAVERSE_METRICS", "WINOGRAD_TRAINED_PATHS", "ReportInputs", "Sweep", "course_decisions", "default_course",
           "load_inputs", "ordered"]


def one_line(text: object) -> str:
    return " ".join(str(text).split())


# ------------------------------------------------------------------- the rules that tie files together

def check_selected(roughness: dict) -> None:
    if roughness["selected"] not in roughness["models"]:
        raise DataError(ROUGHNESS_METRICS, f"'selected' is '{roughness['selected']}', which is not one of 'models'")


def check_confusion_matrices(confusion: dict, networks: list[str]) -> None:
    """A 6 x 7 matrix (classes x classes + unlabelled) per network and variant."""
    classes, columns = confusion["classes"], confusion["columns"]
    if len(columns) != len(classes) + 1:
        raise DataError(CONFUSION_MATRICES, "'classes' and 'columns' must be lists, columns = classes + unlabelled")
    for network in networks:
        if network not in confusion["models"]:
            raise DataError(CONFUSION_MATRICES, f"no key 'models.{network}'")
        for variant, matrix in confusion["models"][network].items():
            if len(matrix) != len(classes) or any(len(row) != len(columns) for row in matrix):
                raise DataError(CONFUSION_MATRICES, f"'models.{network}.{variant}' is not a {len(classes)}x"
                                                    f"{len(columns)} matrix of counts")


def check_inference_benchmark(records: list[dict]) -> None:
    """The reference record names the machine; every other record a network's path, timed unless skipped."""
    for index, record in enumerate(records):
        timed = () if "skipped" in record else tuple(outputs.Times.__annotations__)
        required = ("model", "device") if record.get("model") == "reference" else ("model", "size", "path", *timed)
        absent = [key for key in required if key not in record]
        if absent:
            raise DataError(BENCHMARK_FILES["inference"], f"no key '{index}.{absent[0]}'")


def load_benchmarks(root: Path) -> dict[str, dict | list]:
    """The benchmark results that are there, by name, each checked; a file not there is left out."""
    results = {name: read_output(root, file, BENCHMARK_SCHEMAS[name])
               for name, file in BENCHMARK_FILES.items() if (root / file).is_file()}
    if "inference" in results:
        check_inference_benchmark(results["inference"])
    return results


def course_decisions(course: str) -> str:
    """A course's per-frame record, relative to the repository: traverse/<course>.jsonl."""
    return traverse_files.course_decisions(course).as_posix()


def default_course(traverse: dict) -> str:
    """metrics/traverse.json's first course, the default drive: the one the report draws first and a
    run's headline counts."""
    return traverse["course_order"][0]


def check_course_order(traverse: dict) -> None:
    """metrics/traverse.json's course_order names each of its courses once, and at least one."""
    order, courses = traverse["course_order"], traverse["courses"]
    if not order or len(set(order)) != len(order) or set(order) != set(courses):
        raise DataError(f"{TRAVERSE_METRICS}: course_order", f"{order} does not list each of the courses "
                                                            f"{sorted(courses)} once")


def load_decisions(root: Path, course: str, frames: int) -> list[dict]:
    """traverse/<course>.jsonl: one record per frame of the course in metrics/traverse.json, in frame order."""
    file = course_decisions(course)
    lines = read_lines(root, file, traverse_files.FrameRecord)
    for number, record in enumerate(lines):
        if record["frame"] != number:
            raise DataError(f"{file}: line {number + 1}", f"'frame' is {record['frame']}, not {number} (frame order)")
    if not lines:
        raise DataError(file, "no frames")
    if len(lines) != frames:
        raise DataError(file, f"{len(lines)} frames, but {TRAVERSE_METRICS} counts {frames} "
                              "(written by different runs)")
    return lines


def tree_digest(folder: Path) -> str | None:
    """One sha256 over the sorted relative paths and bytes of every file under `folder` (a data stage's
    output); None when there is no such folder."""
    if not folder.is_dir():
        return None
    digest = hashlib.sha256()
    for path in sorted(folder.rglob("*")):
        if path.is_file():
            digest.update(path.relative_to(folder).as_posix().encode())
            with path.open("rb") as handle:
                for block in iter(lambda handle=handle: handle.read(1 << 20), b""):
                    digest.update(block)
    return digest.hexdigest()


def load_reference(root: Path) -> tuple[dict | None, dict[str, str | None]]:
    """reports/reference.json (None when not there: no run committed yet) and, beside it, this run's
    tree digest of each data folder (None for a folder not there)."""
    if not (root / REFERENCE).is_file():
        return None, {}
    reference = read_output(root, REFERENCE, hand_run_files.RunReference)
    return reference, {folder: tree_digest(root / folder) for folder in DATA_FOLDERS}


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
    check_arrays(arrays, required, relative)
    return arrays


def load_tsv(root: Path, relative: str, columns: tuple[str, ...], separator: str = "\t", labels: tuple[str, ...] = ()):
    """A training curve (history.tsv; with separator "," and a `labels` column, compare_init's
    curves.csv): the columns the report plots, one row per epoch; all numbers but the labels."""
    import pandas as pd

    path = root / relative
    if not path.is_file():
        raise missing_file(relative)
    try:
        frame = pd.read_csv(path, sep=separator)
    except (OSError, ValueError, pd.errors.ParserError) as error:
        kind = "CSV" if separator == "," else "tab-separated"
        raise DataError(relative, f"not a readable {kind} table ({one_line(error)})") from error
    absent = [column for column in columns if column not in frame.columns]
    if absent:
        raise DataError(relative, f"no column {', '.join(absent)}")
    if frame.empty:
        raise DataError(relative, "no rows (no epoch trained)")
    frame = frame[list(columns)]
    if not all(pd.api.types.is_numeric_dtype(frame[column]) for column in columns if column not in labels):
        raise DataError(relative, "a column holds something other than numbers")
    return frame


@dataclass(frozen=True)
class Sweep:
    """One sweep table (reports/sweeps/<name>/ of python -m src.sweep, or experiments/<name>/ of the stage
    experiment): its jobs and where its table is."""

    name: str
    csv: str                      # as shown: relative to the repository when inside it
    html: Path | None             # results.html (absolute), None when absent
    frame: object                 # pandas.DataFrame, one row per job
    swept: tuple[str, ...]
    summary: object = None        # summary.csv over the seeds (DataFrame), None where the experiment wrote none
    info: dict = field(default_factory=dict)   # sweep.json: name, figure, reference, overrides
    summary_csv: str | None = None
    curves: object = None         # curves.csv (DataFrame: job, part, epoch, the val metrics), None where absent
    curves_csv: str | None = None


def shown_path(path: Path, root: Path) -> str:
    """`path` relative to `root` when inside it, else as it is (a sweeps_dir may be absolute)."""
    try:
        return path.resolve().relative_to(root.resolve()).as_posix()
    except ValueError:
        return path.as_posix()


def load_sweeps(root: Path, sweeps_dir: str) -> list[Sweep]:
    """Every sweep table under `sweeps_dir`, by name; none is normal (no sweep run)."""
    directory = root / sweeps_dir
    return [load_sweep(root, path.parent)
            for path in (sorted(directory.glob("*/results.csv")) if directory.is_dir() else [])]


def load_sweep(root: Path, table_dir: Path) -> Sweep:
    """The table of one sweep or experiment: table_dir/results.csv, and its summary and sweep.json."""
    import pandas as pd

    path = table_dir / "results.csv"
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
    summary, info, summary_csv = load_sweep_summary(table_dir, root)
    curves, curves_csv = load_sweep_curves(table_dir, root)
    return Sweep(table_dir.name, relative, html.resolve() if html.is_file() else None, frame, swept,
                 summary, info, summary_csv, curves, curves_csv)


def load_sweep_curves(table_dir: Path, root: Path) -> tuple[object, str | None]:
    """An experiment's curves.csv (its trainings' validation metrics per epoch), when there."""
    import pandas as pd

    path = table_dir / "curves.csv"
    if not path.is_file():
        return None, None
    relative = shown_path(path, root)
    try:
        curves = pd.read_csv(path, keep_default_na=True)
    except (OSError, ValueError, pd.errors.ParserError) as error:
        raise DataError(relative, f"not a readable CSV table ({one_line(error)})") from error
    absent = [column for column in ("job", "part", "epoch") if column not in curves.columns]
    if absent:
        raise DataError(relative, f"no column {', '.join(absent)} (not the curves of an experiment)")
    return curves, relative


def load_sweep_summary(table_dir: Path, root: Path) -> tuple[object, dict, str | None]:
    """A sweep table's summary.csv (one row per setting over its seeds) and sweep.json, when there."""
    import pandas as pd

    summary_path, info_path = table_dir / "summary.csv", table_dir / "sweep.json"
    if not summary_path.is_file():
        return None, {}, None
    relative = shown_path(summary_path, root)
    try:
        summary = pd.read_csv(summary_path, keep_default_na=True)
        info = json.loads(info_path.read_text(encoding="utf-8")) if info_path.is_file() else {}
    except (OSError, ValueError, pd.errors.ParserError) as error:
        raise DataError(relative, f"not a readable summary of src.sweep ({one_line(error)})") from error
    absent = [column for column in ("seeds", "failed", "reference") if column not in summary.columns]
    if absent or not isinstance(info, dict):
        raise DataError(relative, f"no column {', '.join(absent)} (not a summary of src.sweep)" if absent
                        else "its sweep.json is not an object")
    return summary, info, relative


# ---------------------------------------------------------------------------------------- all of it

@dataclass
class ReportInputs:
    params: Params
    params_sha256: str
    terrain_stats: dict
    segmentation: dict
    roughness: dict
    camera: dict                                                # metrics/camera.json
    confusion: dict
    timing: dict
    segmentation_samples: dict[str, np.ndarray]
    roughness_samples: dict[str, np.ndarray]
    segmentation_curves: dict = field(default_factory=dict)    # network -> DataFrame
    segmentation_summaries: dict = field(default_factory=dict)  # network -> summary.json
    init_comparison: dict = field(default_factory=dict)         # models/init/comparison.json (Fig. C.2)
    init_curves: dict = field(default_factory=dict)             # name -> DataFrame (models/init/<name>/)
    init_seed_curves: object = None                             # models/init/curves.csv: every seed's (DataFrame)
    init_summaries: dict = field(default_factory=dict)          # name -> summary.json
    pretraining: dict = field(default_factory=dict)             # models/pretrained/<task>/<network> -> summary.json
    roughness_curves: dict = field(default_factory=dict)       # <optimizer>-<loss> -> DataFrame
    roughness_summaries: dict = field(default_factory=dict)    # <optimizer>-<loss> -> summary.json
    sweeps: list[Sweep] = field(default_factory=list)           # reports/sweeps/<name>/ (python -m src.sweep)
    experiments: list[Sweep] = field(default_factory=list)      # experiments/<name>/ (stage experiment)
    traverse: dict = field(default_factory=dict)                # metrics/traverse.json
    traverse_decisions: dict[str, list[dict]] = field(default_factory=dict)  # course -> traverse/<course>.jsonl
    benchmarks: dict = field(default_factory=dict)              # name -> reports/benchmarks/<name>.json
    reference: dict | None = None                               # reports/reference.json, None when absent
    data_digests: dict = field(default_factory=dict)            # data folder -> this run's tree digest (or None)
    files: list[tuple[str, str]] = field(default_factory=list)   # (path, sha256) of every file read

    @property
    def networks(self) -> list[str]:
        return ordered(self.segmentation["models"], TRAINED_NETWORKS)

    @property
    def roughness_models(self) -> list[str]:
        return ordered(self.roughness["models"], (f"{optimizer}-{loss}" for optimizer in sorted(OPTIMIZERS)
                                                  for loss in LOSSES))


def ordered(names, preferred) -> list[str]:
    """`names` with those of `preferred` first, in its order, the others after them sorted."""
    preferred = [name for name in preferred if name in names]
    return preferred + sorted(name for name in names if name not in preferred)


def sha256_of(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def load_pretraining(root: Path, summaries: list[dict]) -> dict[str, dict]:
    """The pretrain stage's summary.json of each stand-in these trainings started from, by its folder
    (models/pretrained/<task>/<network>); files from elsewhere have none."""
    started = {Path(summary["pretrained"]["file"]).parent.as_posix() for summary in summaries if summary["pretrained"]}
    return {folder: read_output(root, f"{folder}/summary.json", outputs.PretrainingSummary)
            for folder in sorted(started) if folder.startswith(f"{PRETRAINED_MODELS}/")}


def load_inputs(root: Path, params: Params, params_file: Path) -> ReportInputs:
    """Read and check everything the report shows; DataError on the first problem."""
    root = Path(root)
    roughness = read_output(root, ROUGHNESS_METRICS, outputs.RoughnessMetrics)
    check_selected(roughness)
    inputs = ReportInputs(
        params=params, params_sha256=sha256_of(params_file),
        terrain_stats=read_output(root, TERRAIN_STATS, outputs.TerrainStats),
        segmentation=read_output(root, SEGMENTATION_METRICS, outputs.SegmentationMetrics), roughness=roughness,
        camera=read_output(root, CAMERA_METRICS, outputs.CameraMetrics),
        confusion=read_output(root, CONFUSION_MATRICES, outputs.ConfusionMatrices),
        timing=read_output(root, TIMING, outputs.Timing), segmentation_samples={}, roughness_samples={})
    check_confusion_matrices(inputs.confusion, inputs.networks)
    inputs.segmentation_samples = load_npz(root, SEGMENTATION_SAMPLES, {**SEGMENTATION_SAMPLE_ARRAYS,
                                           **{f"predicted_{network}": 3 for network in inputs.networks}})
    inputs.roughness_samples = load_npz(root, ROUGHNESS_SAMPLES, {**ROUGHNESS_SAMPLE_ARRAYS,
                                        f"predicted_{roughness['selected']}": 3})
    for network in inputs.networks:
        inputs.segmentation_curves[network] = load_tsv(root, f"{SEGMENTATION_MODELS}/{network}/history.tsv",
                                                       SEGMENTATION_CURVE_COLUMNS)
        inputs.segmentation_summaries[network] = read_output(root, f"{SEGMENTATION_MODELS}/{network}/summary.json",
                                                             outputs.SegmentationSummary)
    inputs.init_comparison = read_output(root, INIT_COMPARISON, outputs.InitComparison)
    if inputs.init_comparison["trained"]:
        inputs.init_seed_curves = load_tsv(root, f"{INIT_MODELS}/curves.csv",
                                           ("name", "seed", "epoch", "val_mean_iou"), separator=",", labels=("name",))
    for name in inputs.init_comparison["trained"]:
        inputs.init_curves[name] = load_tsv(root, f"{INIT_MODELS}/{name}/history.tsv", SEGMENTATION_CURVE_COLUMNS)
        inputs.init_summaries[name] = read_output(root, f"{INIT_MODELS}/{name}/summary.json",
                                                  outputs.SegmentationSummary)
    inputs.pretraining = load_pretraining(root, [*inputs.segmentation_summaries.values(),
                                                 *inputs.init_summaries.values()])
    for name in inputs.roughness_models:
        inputs.roughness_curves[name] = load_tsv(root, f"{ROUGHNESS_MODELS}/{name}/history.tsv",
                                                 ROUGHNESS_CURVE_COLUMNS)
        inputs.roughness_summaries[name] = read_output(root, f"{ROUGHNESS_MODELS}/{name}/summary.json",
                                                       outputs.RoughnessSummary)
    inputs.traverse = read_output(root, TRAVERSE_METRICS, traverse_files.TraverseMetrics)
    check_course_order(inputs.traverse)
    inputs.traverse_decisions = {course: load_decisions(root, course, inputs.traverse["courses"][course]["frames"])
                                 for course in inputs.traverse["course_order"]}
    inputs.sweeps = load_sweeps(root, params.report.sweeps_dir)
    inputs.experiments = [load_sweep(root, root / paths.experiment_table(name)) for name in PIPELINE_EXPERIMENTS]
    inputs.benchmarks = load_benchmarks(root)
    inputs.reference, inputs.data_digests = load_reference(root)
    read = [TERRAIN_STATS, SEGMENTATION_METRICS, ROUGHNESS_METRICS, CAMERA_METRICS, TIMING, CONFUSION_MATRICES,
            SEGMENTATION_SAMPLES, ROUGHNESS_SAMPLES,
            *(f"{SEGMENTATION_MODELS}/{network}/{file}" for network in inputs.networks
              for file in ("history.tsv", "summary.json")), INIT_COMPARISON,
            *(f"{INIT_MODELS}/{name}/{file}" for name in inputs.init_comparison["trained"]
              for file in ("history.tsv", "summary.json")),
            *([f"{INIT_MODELS}/curves.csv"] if inputs.init_comparison["trained"] else []),
            *(f"{ROUGHNESS_MODELS}/{name}/{file}" for name in inputs.roughness_models
              for file in ("history.tsv", "summary.json")), TRAVERSE_METRICS,
            *map(course_decisions, inputs.traverse["course_order"]),
            *(f"{folder}/summary.json" for folder in inputs.pretraining),
            *(sweep.csv for sweep in [*inputs.experiments, *inputs.sweeps]),
            *(sweep.summary_csv for sweep in [*inputs.experiments, *inputs.sweeps] if sweep.summary_csv),
            *(BENCHMARK_FILES[name] for name in inputs.benchmarks),
            *([REFERENCE] if inputs.reference is not None else [])]
    inputs.files = [(relative, sha256_of(root / relative)) for relative in read]   # root / absolute = absolute
    return inputs
