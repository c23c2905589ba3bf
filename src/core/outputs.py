"""The files the pipeline writes and the report reads: the one definition of each file's shape.

Each file is a TypedDict (nested TypedDicts for its objects), checked by pydantic in strict mode: no
key missing or unknown, numbers finite, counts whole and >= 0. The stage that writes a file checks
its payload with `write_output` before any byte is written; the report reads it back with
`read_output`; the tests build their fixture files through `write_output` too. A problem is one
DataError naming the file and the key (`'models.segnet.with_threshold.mean_iou': ...`).

The files' paths are in src/core/paths.py. The files written by hand (benchmarks/, the committed
reference) are defined in src/report/hand_run_files.py."""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import ConfigDict, Field, TypeAdapter, ValidationError, with_config
from typing_extensions import NotRequired, TypedDict

from src.core import paths
from src.core.atomic import write_json, write_text
from src.core.config.robot import STATES, TERRAINS
from src.core.errors import DataError

STRICT = ConfigDict(strict=True, extra="forbid", allow_inf_nan=False)
output = with_config(STRICT)          # every TypedDict below is checked this way

Count = Annotated[int, Field(ge=0)]
Score = float | None                  # a metric that may be undefined (null): a class absent from the ground truth
Terrain = Literal[TERRAINS]            # flat, rough, deformable (src/core/config/robot.py)
State = Literal[STATES]                # stretched, bent


# ------------------------------------------------------------------ data/terrain/stats.json (build_terrain)

@output
class Splits(TypedDict):
    train: Count
    val: Count


@output
class ImageSize(TypedDict):
    height: int
    width: int


@output
class SourceImages(TypedDict):
    found: Count
    kept: Count                               # in data/terrain: the selected candidates


@output
class SelectionCounts(TypedDict):
    candidates: Count                         # enough terrain (terrain.min_terrain_fraction)
    selected: Count


@output
class BeforeAndAfter(TypedDict):
    candidates: float
    selected: float


@output
class ClassSharesBeforeAndAfter(TypedDict):
    candidates: dict[str, float]              # terrain class -> share of the terrain pixels
    selected: dict[str, float]


@output
class TerrainSelection(TypedDict):
    """The dataset selection (Sec. IV-A.1; src/data/selection.py): its settings, the images per
    source before and after it, the class shares and their imbalance before and after it."""

    images: Count | None                      # the target; None = every candidate
    balance: str
    sources: dict[str, list[str]]             # source -> the terrain classes it labels
    by_source: dict[str, SelectionCounts]
    class_shares: ClassSharesBeforeAndAfter
    imbalance: BeforeAndAfter                 # squared distance of the class shares to equal shares


@output
class SkippedFile(TypedDict):
    file: str
    reason: str
    detail: str


@output
class TerrainSkipped(TypedDict):
    total: Count                              # the files listed + the candidates not selected
    by_reason: dict[str, Count]
    files: list[SkippedFile]


@output
class TerrainStats(TypedDict):
    """Images per split and source, per-class pixel counts (Fig. D.1), the median-frequency class
    weights of the train split (App. C.3), every skipped file with its reason (the candidates not
    selected counted under `skipped.by_reason`, not listed), and the dataset selection."""

    size: ImageSize
    labels: list[str]
    images: Splits
    images_by_source: dict[str, SourceImages]
    pixel_counts: dict[str, dict[str, Count]]
    class_weights: dict[str, float]
    skipped: TerrainSkipped
    path_class: str
    min_terrain_fraction: float
    mapped_names_at_several_values: dict[str, dict[str, list[int]]]   # source -> name -> its class values
    selection: TerrainSelection


# ----------------------------------------------------------- metrics/ and evaluation/ (stage evaluate)

@output
class SegmentationScores(TypedDict):
    """The App. D.3.1 scores of one confusion matrix."""

    mean_iou: Score
    class_average_accuracy: Score
    pixel_accuracy: Score
    iou: dict[str, Score]
    class_accuracy: dict[str, Score]


@output
class WithAndWithoutThreshold(TypedDict):
    with_threshold: SegmentationScores        # top softmax probability < threshold -> unlabelled (Sec. III-A)
    without_threshold: SegmentationScores


@output
class AbsentClasses(TypedDict):
    count: Count
    names: str                                # comma-separated, '' when none
    note: str


@output
class SegmentationMetrics(TypedDict):
    """metrics/segmentation.json: Fig. 2, Table B.3."""

    threshold: float
    val_images: Count
    labelled_pixels: Count
    models: dict[str, WithAndWithoutThreshold]
    absent_classes: AbsentClasses


@output
class CameraMetrics(TypedDict):
    """metrics/camera.json (evaluate_camera): both networks on the held-out camera split."""

    root: str                                 # data.camera_root
    photos: Count
    left_out_files: Count                     # without their pair, or not a photo / label PNG: not read
    threshold: float
    labelled_pixels: Count
    models: dict[str, WithAndWithoutThreshold]
    absent_classes: AbsentClasses


@output
class ValueRange(TypedDict):
    min: float
    max: float


@output
class Baseline(TypedDict):
    mean_cm: float
    rmse: float
    rmsle: float


@output
class RoughnessScores(TypedDict):
    optimizer: str
    loss: str
    rmse: float
    rmsle: float
    predicted_range_cm: ValueRange


@output
class RoughnessMetrics(TypedDict):
    """metrics/roughness.json: Table B.4, RMSE / RMSLE in cm over the valid pixels."""

    val_patches: Count
    valid_pixels: Count
    ground_truth_range_cm: ValueRange
    baseline: Baseline
    selected: str                             # <optimizer>-<loss>, a key of models
    models: dict[str, RoughnessScores]


@output
class ConfusionPair(TypedDict):
    with_threshold: list[list[Count]]         # rows: true class; columns: predicted, the last = made unlabelled
    without_threshold: list[list[Count]]


@output
class ConfusionMatrices(TypedDict):
    """evaluation/confusion_matrices.json."""

    classes: list[str]
    columns: list[str]                        # classes + unlabelled
    models: dict[str, ConfusionPair]


# The arrays of evaluation/*.npz (Fig. 3, Fig. 5): name -> number of dimensions, one sample per row;
# images (n, H, W, 3) uint8, truth (n, H, W). Each model's predictions are added by name, 3 dimensions.
SEGMENTATION_SAMPLE_ARRAYS = {"names": 1, "images": 4, "truth": 3}            # + predicted_<network>
ROUGHNESS_SAMPLE_ARRAYS = {"names": 1, "images": 4, "truth": 3, "valid": 3}   # + predicted_<optimizer>-<loss>


def check_arrays(arrays: dict, required: dict[str, int], file: str | Path) -> None:
    """DataError naming `file` unless `arrays` hold the `required` {name: dimensions} for the same samples."""
    for name, dimensions in required.items():
        if name not in arrays:
            raise DataError(file, f"no array '{name}'")
        if np.ndim(arrays[name]) != dimensions:
            raise DataError(file, f"array '{name}' has {np.ndim(arrays[name])} dimensions, not {dimensions}")
    if len({len(array) for array in arrays.values()}) > 1:
        raise DataError(file, "its arrays hold different numbers of samples")
    images = np.asarray(arrays["images"])
    if images.shape[-1] != 3 or images.dtype != np.uint8:
        raise DataError(file, "array 'images' is not (n, H, W, 3) uint8")
    if np.shape(arrays["truth"]) != images.shape[:3]:
        raise DataError(file, "array 'truth' does not match the images in size")


# ---------------------------------------------------------- models/*/ (train_segmentation, train_roughness)

@output
class SegmentationEpoch(TypedDict):
    """One row of models/seg/<network>/history.tsv (Fig. B.4)."""

    epoch: int
    train_loss: float
    val_mean_iou: float
    val_class_average_accuracy: float
    val_mean_iou_thresholded: float


@output
class RoughnessEpoch(TypedDict):
    """One row of models/rough/<optimizer>-<loss>/history.tsv (Fig. B.6)."""

    epoch: int
    train_loss: float
    val_rmse: float
    val_rmsle: float
    val_range_ratio: float          # 99th percentile predicted / true (Fig. 6, Sec. IV-B.2)


@output
class NetworkSettings(TypedDict):
    """A network's `models.<network>` settings (src/core/config/models.py)."""

    width: NotRequired[float]                 # segnet, fcn8s
    preprocessing: NotRequired[str]           # its weights' input convention (unit when absent)
    layout: NotRequired[str]                  # enet: whose published structure (src/models/enet.py)


@output
class FileDigest(TypedDict):
    file: str                                 # the file's name
    sha256: str


@output
class PretrainedWeights(FileDigest):
    """The weights file a network started from (src/models/pretrained.py), and the files it was
    converted from (python -m src.models.caffe: the prototxt and caffemodel; [] otherwise)."""

    converted_from: list[FileDigest]


@output
class SegmentationSummary(SegmentationEpoch):
    """models/seg/<network>/summary.json: what the weights are, what they started from (None: from
    scratch), the rule that chose their epoch (src/train/checkpoint_rule.py), the learning-rate
    schedule they trained with (src/train/schedule.py), and that epoch."""

    network: str
    num_classes: int
    model_settings: NetworkSettings
    pretrained: PretrainedWeights | None
    checkpoint_rule: str
    lr_schedule: str


@output
class PretrainingEpoch(TypedDict):
    """One row of models/pretrained/<task>/<network>/history.tsv: the source task's held-out photos."""

    epoch: int
    train_loss: float
    val_mean_iou: float
    val_pixel_accuracy: float


@output
class PretrainingImages(TypedDict):
    """The photos of a source task: trained on, held out to score epochs, left out as photos of the
    terrain val split, and counted as unpaired."""

    train: int
    val: int
    terrain_val_left_out: int
    unpaired: int


@output
class PretrainingSummary(PretrainingEpoch):
    """models/pretrained/<task>/<network>/summary.json (stage pretrain, App. C.1): the source task, its
    classes, the photos, the network, the rule that chose the epoch, and that epoch."""

    network: str
    task: str
    num_classes: int
    classes: list[str]
    images: PretrainingImages
    model_settings: NetworkSettings
    checkpoint_rule: str
    lr_schedule: str


@output
class InitSeedResult(TypedDict):
    """One seed of a weights file in models/init/comparison.json: its kept epoch's validation scores."""

    seed: int
    val_mean_iou: float
    val_class_average_accuracy: float


@output
class InitComparison(TypedDict):
    """models/init/comparison.json (stage compare_init, Fig. C.2): the network, the weights files
    init_comparison.weights names, those given and not, those trained (seed 0 into models/init/<name>/
    like models/seg/<network>/; none when fewer than two were given) and every seed's scores per file."""

    network: str
    given: list[str]
    not_given: list[str]
    trained: list[str]
    results: dict[str, list[InitSeedResult]]


@output
class BranchSettings(TypedDict):
    main_kernel: int
    skip: bool
    block: str
    resolution: NotRequired[str]              # full when absent
    tap: NotRequired[str]                     # pool2 when absent


@output
class MeanBaseline(TypedDict):
    mean_cm: float
    val_rmse: float
    val_rmsle: float


@output
class RoughnessSummary(RoughnessEpoch):
    """models/rough/<optimizer>-<loss>/summary.json: the branch, the rule that chose its epoch, its
    learning-rate schedule, that epoch."""

    network: str
    optimizer: str
    loss: str
    branch: BranchSettings
    checkpoint_rule: str
    lr_schedule: str
    mean_baseline: MeanBaseline


SEGMENTATION_CURVE_COLUMNS = tuple(SegmentationEpoch.__annotations__)
ROUGHNESS_CURVE_COLUMNS = tuple(RoughnessEpoch.__annotations__)


# ------------------------------------------------- outputs/sweeps/<time>/<job>/ and reports/sweeps/ (src.sweep)

@output
class SweepMetrics(TypedDict):
    """A sweep job's validation metrics (None for a part the job did not train, or a diverged value)."""

    val_mean_iou: float | None
    val_class_average_accuracy: float | None
    val_rmse: float | None
    val_rmsle: float | None
    val_range_ratio: float | None
    baseline_val_rmse: float | None
    camera_mean_iou: float | None             # the kept epoch on the held-out camera split
    camera_class_average_accuracy: float | None


@output
class SweepResult(TypedDict):
    """A job's result.json: written when it starts (error JobIncomplete) and when it ends."""

    job: int | None                           # None in a single run (hydra.mode=RUN)
    overrides: list[str]
    metrics: SweepMetrics | None
    seconds: float | None
    error: str | None                         # "<Type>: <first line>", None when it succeeded
    sweep_id: str | None


SWEEP_METRICS = tuple(SweepMetrics.__annotations__)
# results.csv: job, one column per swept key, then these
SWEEP_COLUMNS = (*SWEEP_METRICS, "seconds", "error", "overrides")


# ------------------------------------------------------------------------- metrics/timing.json (benchmark)

@output
class Times(TypedDict):
    ms_median: float
    ms_min: float
    ms_max: float
    fps: float


@output
class TimingRecord(Times):
    model: str
    size: str                                 # <height>x<width>
    path: str
    gflops: float
    params: Count
    max_abs_diff_vs_eager: NotRequired[float]     # a path other than eager
    speedup_vs_eager: NotRequired[float]          # ... when eager was timed in the same run


@output
class Timing(TypedDict):
    """metrics/timing.json: Table B.1, Table A.1, Sec. V-B."""

    device: str
    threads: int
    torch: str
    warmup: int
    runs: int
    width: float
    note: str
    records: list[TimingRecord]


# ------------------------------------------------------------------- metrics/traverse.json
# The traverse stage's files are defined in src/robot/records.py; they and the committed reference
# (src/report/hand_run_files.py) share this piece.

@output
class WrongState(TypedDict):
    stretched_on_rough: Count
    stretched_in_hold: Count
    bent_on_flat: Count


# --------------------------------------------------------------------------------- checking, reading, writing

@cache
def adapter(schema: object) -> TypeAdapter:
    return TypeAdapter(schema)


def dotted(location: tuple) -> str:
    return ".".join(str(part) for part in location)


def problem(error: ValidationError) -> str:
    """pydantic's first error as this project words it: the key's path, then what is wrong."""
    first = error.errors()[0]
    where = dotted(first["loc"])
    if first["type"] == "missing":
        return f"no key '{where}'"
    if first["type"] == "extra_forbidden":
        return f"unknown key '{where}'"
    found = json.dumps(first.get("input"), default=str)[:40]
    return f"'{where}' is {found}: {first['msg'].lower()}" if where else f"{first['msg'].lower()} (got {found})"


def check(schema: object, payload: object, file: str | Path) -> None:
    """DataError naming `file` and the key unless `payload` has the shape of `schema`."""
    try:
        adapter(schema).validate_python(payload)
    except ValidationError as error:
        raise DataError(file, problem(error)) from None


def write_output(path: str | Path, schema: object, payload: object) -> None:
    """`payload` checked against `schema`, then written as stable JSON (src.core.atomic.write_json)."""
    check(schema, payload, path)
    write_json(path, payload)


def write_lines(path: str | Path, schema: object, records: list) -> None:
    """JSON Lines (one compact, key-sorted object per line), each record checked first."""
    for number, record in enumerate(records, start=1):
        check(schema, record, f"{path}: line {number}")
    write_text(path, "".join(json.dumps(record, sort_keys=True, separators=(",", ":")) + "\n" for record in records))


def written_by(relative: str) -> str | None:
    """The stage that writes `relative` (for the hint of a missing file)."""
    stages = {paths.TERRAIN: "build_terrain", paths.METRICS / "segmentation.json": "evaluate",
              paths.CAMERA_METRICS: "evaluate_camera", paths.CAMERA: "synthesize_camera",
              paths.METRICS / "roughness.json": "evaluate", paths.EVALUATION: "evaluate", paths.TIMING: "benchmark",
              paths.SEGMENTATION_MODELS: "train_segmentation", paths.ROUGHNESS_MODELS: "train_roughness",
              paths.TRAVERSE_METRICS: "traverse", paths.TRAVERSE: "traverse"}
    return next((stage for prefix, stage in stages.items() if relative.startswith(prefix.as_posix())), None)


def missing_file(relative: str) -> DataError:
    stage = written_by(relative)
    return DataError(relative, f"missing{f' (written by stage {stage}: run `dvc repro {stage}`)' if stage else ''}")


def read_text(root: Path, relative: str) -> str:
    path = Path(root) / relative
    if not path.is_file():
        raise missing_file(relative)
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as error:
        raise DataError(relative, f"not UTF-8 text ({' '.join(str(error).split())})") from error


def read_output(root: Path, relative: str, schema: object) -> dict | list:
    """The JSON file root/relative, checked against `schema` (its values as the schema types them)."""
    try:
        data = json.loads(read_text(root, relative))
    except json.JSONDecodeError as error:
        raise DataError(relative, f"not valid JSON ({error.msg} at line {error.lineno})") from error
    try:
        return adapter(schema).validate_python(data)
    except ValidationError as error:
        raise DataError(relative, problem(error)) from None


def read_lines(root: Path, relative: str, schema: object) -> list:
    """A JSON Lines file, every line checked against `schema`; DataError names the line."""
    records = []
    for number, line in enumerate(read_text(root, relative).splitlines(), start=1):
        where = f"{relative}: line {number}"
        try:
            records.append(adapter(schema).validate_python(json.loads(line)))
        except json.JSONDecodeError as error:
            raise DataError(where, f"not valid JSON ({error.msg})") from error
        except ValidationError as error:
            raise DataError(where, problem(error)) from None
    return records
