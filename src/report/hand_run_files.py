"""The files written by hand, not by `dvc repro`, that the report reads: each benchmarks/*.py script's
reports/benchmarks/<name>.json, and reports/reference.json (python -m src.report.reference). Checked
like the pipeline's own files (src/core/outputs.py); kept here, outside what any stage but the report
runs, so that editing one leaves the trainings up to date."""

from __future__ import annotations

from typing_extensions import NotRequired, TypedDict

from src.core.outputs import Count, NetworkSettings, Score, Times, WrongState, output

# ------------------------------------------------------------- reports/benchmarks/*.json (by hand)

@output
class InferenceRecord(TypedDict, total=False):
    """One record of reports/benchmarks/inference.json (python -m benchmarks.inference): a timed path
    of a network, one skipped with the reason, or the machine's reference throughput (model "reference")."""

    model: str
    device: str
    threads: int
    torch: str
    size: str
    path: str
    skipped: str
    ms_median: float
    ms_min: float
    ms_max: float
    fps: float
    gflops: float
    params: Count
    max_abs_diff_vs_eager: float
    label_agreement_vs_eager: float
    speedup_vs_eager: float
    speedup_vs_reference: float                  # with --reference: the peer's time / this path's, same rounds
    reference_file: str                          # the peer's record: its file and the model it was timed with
    timed_with: str
    compile_s: float
    compiler: str
    winograd: str
    onnxruntime: str
    quantization: str
    quantize_s: float
    calibration_inputs: int
    accuracy: str
    gemm_gflops_per_s: float
    conv3x3_gflops_per_s: float


@output
class ThresholdPair(TypedDict):
    with_threshold: float
    without_threshold: float


@output
class PlainScores(TypedDict):
    mean_iou: Score
    class_average_accuracy: Score
    pixel_accuracy: Score


@output
class ScoresPair(TypedDict):
    with_threshold: PlainScores
    without_threshold: PlainScores


@output
class QuantizedTimes(Times):
    speedup_vs_eager: float


@output
class QuantizationScores(TypedDict):
    eager: ScoresPair                         # the PyTorch network (the evaluate stage's scores)
    onnxruntime: ScoresPair                   # its fp32 ONNX graph
    onnxruntime_int8: ScoresPair              # the graph quantised to int8
    onnxruntime_int8_edges_fp32: ScoresPair   # the same with the first and last layers left fp32


@output
class QuantizationTimes(TypedDict):
    eager: Times
    onnxruntime: QuantizedTimes
    onnxruntime_int8: QuantizedTimes
    onnxruntime_int8_edges_fp32: QuantizedTimes


@output
class Int8Ceiling(TypedDict):
    """One wide 3x3 convolution, fp32 vs int8 in ONNX Runtime: the most int8 can gain on this CPU."""

    layer: str
    fp32_ms: float
    int8_ms: float
    int8_speedup: float
    cpu_int8_instructions: list[str]          # the CPU's int8 dot-product extensions (VNNI, AMX); [] = none


@output
class QuantizationRecord(TypedDict):
    """One record of reports/benchmarks/quantization.json (python -m benchmarks.quantization)."""

    model: str
    size: str
    weights: str
    settings: NetworkSettings
    device: str
    threads: int
    torch: str
    onnxruntime: str
    quantization: str
    calibration_images: Count
    val_images: Count
    threshold: float
    scores: QuantizationScores
    times: QuantizationTimes
    int8_mean_iou_loss_points: float          # onnxruntime_int8's val mIoU loss against onnxruntime
    int8_edges_fp32_mean_iou_loss_points: float
    max_loss_points: float
    int8_kept: bool                           # an int8 variant loses <= max_loss_points
    int8_variant: str | None                  # the fastest such variant
    int8_ceiling: Int8Ceiling


@output
class StepPart(TypedDict):
    ms: float
    share: float


@output
class StepParts(TypedDict):
    data: StepPart                            # waiting for the DataLoader
    to_device: StepPart
    forward_loss: StepPart
    backward: StepPart
    optimizer: StepPart


@output
class TrainingRecord(TypedDict):
    training: str
    stage: str
    network: NotRequired[str]
    device: str
    input_size: str
    warmup_steps: int
    batch_size: int
    num_workers: int
    pin_memory: bool
    samples: Count
    ms_per_step: float
    samples_per_s: float
    parts: StepParts
    data_loading_share: float
    target: float
    meets_target: bool


@output
class TrainingBenchmark(TypedDict):
    """reports/benchmarks/training.json (python -m benchmarks.training)."""

    device: str
    threads: int
    torch: str
    profile: str
    overrides: list[str]
    steps: int
    warmup: int
    target: float
    load_average: list[float]
    meets_target: bool
    records: list[TrainingRecord]


@output
class RoughnessBenchmark(TypedDict):
    """reports/benchmarks/roughness.json (python -m benchmarks.roughness)."""

    patches: Count
    size: int
    k: int
    points: Count
    seconds: float
    points_per_s: float
    ms_per_patch: float
    knn_seconds: float
    plane_fit_seconds: float
    open3d_threads: int
    cpu_count: int
    open3d: str
    numpy: str
    python: str
    projected_2255_s: float
    target_s: float
    meets_target: bool


@output
class RealtimeStages(TypedDict):
    read: Times
    wait: Times
    network: Times
    policy: Times


@output
class RealtimeTotal(Times):
    ms_p99: float                             # the 99th percentile of the frames' times


@output
class RealtimeRecord(TypedDict):
    """One network x path x way of reading: its frames' times, or the error that stopped it."""

    network: str
    path: str
    reading: str                              # ahead (a reader thread decodes the next frame) | inline
    frames: NotRequired[Count]                # frames timed (fewer than --runs when --max-seconds ran out)
    stages: NotRequired[RealtimeStages]
    total: NotRequired[RealtimeTotal]
    camera_fps: NotRequired[float]
    share_of_camera_rate: NotRequired[float]
    speedup_needed_for_camera_rate: NotRequired[float]
    p99_within_camera_period: NotRequired[bool]
    error: NotRequired[str]


@output
class LoadAverage(TypedDict):
    before: float
    after: float


@output
class RealtimeBenchmark(TypedDict):
    """reports/benchmarks/realtime.json (python -m benchmarks.realtime): the robot's per-frame path."""

    device: str
    frame: list[int]
    size: list[int]
    runs: int
    warmup: int
    max_seconds: float
    threads: dict[str, int]
    versions: dict[str, str]
    load_average_1min: LoadAverage
    note: str
    records: list[RealtimeRecord]


@output
class SoakBenchmark(TypedDict):
    """reports/benchmarks/soak.json (python -m benchmarks.soak): src.inference's memory over a long video."""

    command: str
    model: str
    backend: str
    frame: list[int]
    size: list[int]
    frames: Count
    warmup_frames: Count
    sample_every: Count
    rss_mb: list[list[float]]                 # [frames done, resident MB]
    rss_after_warmup_mb: float
    rss_last_mb: float
    rss_max_mb: float
    growth_mb: float
    slope_mb_per_1000_frames: float
    target_growth_mb: float
    within_target: bool
    wall_s: float
    device: str
    threads: int
    torch: str


@output
class ScalingRecord(TypedDict):
    """One stage of one run of benchmarks.scaling: its wall time and peak memory at one release size."""

    run: str                                  # scaled | study (the study's image sizes, at factor 1)
    factor: Count                             # the releases' image and patch counts over the profile's
    stage: str
    seconds: float
    peak_rss_mib: float                       # the stage process's ru_maxrss
    worker_peak_rss_mib: float                # its largest worker process's (0: no workers)
    summary: str                              # the stage's "wrote ..." line


@output
class ScalingSummary(TypedDict):
    """One stage over the scaled runs: how its time grows (log-log slope, 1 = linear) and its memory."""

    stage: str
    factors: list[int]
    seconds: list[float]
    time_slope: float | None                  # None with one factor
    peak_rss_mib: list[float]
    memory_spread: float                      # largest over smallest peak memory (1 = flat)
    worker_peak_rss_mib: list[float]


@output
class ScalingBenchmark(TypedDict):
    """reports/benchmarks/scaling.json (python -m benchmarks.scaling): each stage's cost at several sizes."""

    command: str
    profile: str
    device: str
    threads: int
    torch: str
    cpus: int
    workers: int                              # the data stages' worker processes ($TSRE_WORKERS)
    wall_s: float
    records: list[ScalingRecord]
    summary: list[ScalingSummary]


@output
class WinogradLayer(TypedDict):
    size: str
    in_channels: int
    out_channels: int
    layers: int
    replaced: bool
    direct_ms: float
    winograd_ms: float
    winograd_speedup: float
    direct_max_error: float
    winograd_max_error: float


@output
class WinogradPath(TypedDict):
    max_abs_diff_vs_eager: float
    logits_within_tolerance: float
    label_agreement_vs_eager: float
    images_pooling_as_eager: Count
    max_abs_diff_where_pooling_as_eager: float
    val_mean_iou: ThresholdPair


@output
class WinogradPaths(TypedDict):
    folded: WinogradPath
    compiled: WinogradPath
    compiled_winograd_everywhere: WinogradPath


@output
class WinogradTrained(TypedDict):
    model: str
    weights: str
    settings: NetworkSettings
    size: str
    val_images: Count
    tolerance: float
    winograd_layers: Count
    eager_val_mean_iou: ThresholdPair
    paths: WinogradPaths


@output
class WinogradBenchmark(TypedDict):
    """reports/benchmarks/winograd.json (python -m benchmarks.winograd)."""

    device: str
    threads: int
    torch: str
    size: str
    wide_channels: int
    narrow_channels: int
    layers: list[WinogradLayer]
    trained: WinogradTrained


QUANTIZED_VARIANTS = tuple(QuantizationScores.__annotations__)
TRAINING_STEP_PARTS = tuple(StepParts.__annotations__)
WINOGRAD_TRAINED_PATHS = tuple(WinogradPaths.__annotations__)
BENCHMARK_SCHEMAS = {"inference": list[InferenceRecord], "quantization": list[QuantizationRecord],
                     "training": TrainingBenchmark, "roughness": RoughnessBenchmark, "realtime": RealtimeBenchmark,
                     "winograd": WinogradBenchmark, "soak": SoakBenchmark, "scaling": ScalingBenchmark}


# ------------------------------------------------- reports/reference.json (python -m src.report.reference, by hand)

@output
class ReferenceMachine(TypedDict):
    """The CPU a run was made on: oneDNN picks its kernels by the vector extensions, so a training on
    another ISA may differ in the last bits."""

    cpu: str                                  # model name and core count (/proc/cpuinfo)
    isa: str                                  # the widest vector extension: AMX, AVX-512, AVX2, AVX, SSE4.2, ...
    vector_flags: list[str]                   # the /proc/cpuinfo flags among the AVX / AMX ones
    machine: str                              # platform.machine()


@output
class ReferenceSource(TypedDict):
    """Where a committed run came from, without dvc.lock: the commit it was made at, params.yaml."""

    commit: str                               # HEAD when written ("unknown" outside git)
    dirty: bool | None                        # tracked files differed from it; None outside git
    params_sha256: str
    profile: str
    data_source: str
    seed: int
    versions: dict[str, str]                  # python, torch, numpy: package -> version
    written_at: str                           # UTC


@output
class ReferenceSegmentation(TypedDict):
    mean_iou: Score                           # metrics/segmentation.json, models.<network>.without_threshold
    class_average_accuracy: Score


@output
class ReferenceRoughnessScores(TypedDict):
    rmse: float                               # metrics/roughness.json, models.<optimizer>-<loss>
    rmsle: float


@output
class ReferenceRoughness(TypedDict):
    models: dict[str, ReferenceRoughnessScores]
    baseline_rmse: float                      # the mean baseline's (baseline.rmse)


@output
class ReferenceTraverse(TypedDict):
    """metrics/traverse.json's counts of how the drive went (its settings left out)."""

    frames: Count
    wrong_state_frames: Count
    wrong_state: WrongState
    toggles: Count
    expected_toggles: Count
    missed_switches: Count
    terrain_accuracy: float


@output
class RunReference(TypedDict):
    """reports/reference.json: a snapshot of the run whose results are committed, which the report sets
    this run beside. `data`: each data stage's output folder -> the sha256 over the sorted relative
    paths and bytes of its files (src/report/reference.py, tree_digest)."""

    machine: ReferenceMachine
    source: ReferenceSource
    data: dict[str, str]
    segmentation: dict[str, ReferenceSegmentation]   # network -> its val scores without the confidence rule
    roughness: ReferenceRoughness
    traverse: ReferenceTraverse
