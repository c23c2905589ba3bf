"""The performance section (docs/performance.md): what the scripts in benchmarks/ measured, read from their JSON
under reports/benchmarks/, and the targets they are held to. These scripts are run by hand
(`python -m benchmarks.<name>`), not by `dvc repro`: every table names its script, file and machine,
and a file that is not there is said so."""

from __future__ import annotations

from src.report import thesis
from src.report.cells import Cell, Table, label, not_measured, ours
from src.report.formatting import NOT_COMPARABLE
from src.report.inputs import (
    BENCHMARK_FILES,
    QUANTIZED_VARIANTS,
    TIMING,
    TRAINING_STEP_PARTS,
    WINOGRAD_TRAINED_PATHS,
    ReportInputs,
)

PERFORMANCE_DOC = "docs/performance.md"     # the targets and how each is measured
FP32_PATHS = ("folded", "folded_channels_last", "compiled", "compiled_winograd", "aot_compiled", "onnxruntime")
# the path of benchmarks/winograd.py's trained-network comparison that stands in for a timed path
TRAINED_STAND_IN = {"folded": "folded", "folded_channels_last": "folded", "compiled": "compiled",
                    "compiled_winograd": "compiled_winograd_everywhere"}
INT8_PATH = "onnxruntime_int8"
CAMERA_FPS = 30.0
CAMERA_PERIOD_MS = 1e3 / CAMERA_FPS
ROBOT_SIZE = thesis.ROBOT_CROP_SIZE
# the robot's network with each branch the targets are judged for: the study's, and the lighter real-time one
ROBOT_MODELS = {"enet_roughness": "ENet + roughness (the study's branch)",
                "enet_roughness_realtime": "ENet + roughness (real-time branch: half resolution, 3x3)"}
ROBOT_TARGET_FPS, PEER_SPEEDUP = 60.0, 2.0    # real time with margin: twice the camera; twice the public ENet
P99_FRAMES = 600                              # frames a p99 is judged over
SOAK_GROWTH_MB = 5.0
SEGNET_SIZE = "256x512"
SEGNET_FP32_SPEEDUP, SEGNET_INT8_SPEEDUP, INT8_MAX_LOSS_POINTS = 1.3, 3.0, 1.0
FP32_TOLERANCE = 1e-4
DATA_LOADING_SHARE = 0.10
LINEAR_SLOPE, FLAT_MEMORY = 1.2, 1.2    # a stage's time grows linearly within 20 %, its peak memory stays flat


def source(name: str, data: object) -> str:
    device = data.get("device") if isinstance(data, dict) else next(
        (record.get("device") for record in data if isinstance(record, dict) and record.get("device")), None)
    return (f"python -m benchmarks.{name} → {BENCHMARK_FILES[name]} (run by hand, not by dvc repro"
            f"{f'; measured on {device}' if device else ''})")


def not_run(key: str, title: str, name: str, columns: tuple[str, ...]) -> Table:
    return Table(key, title, PERFORMANCE_DOC, f"python -m benchmarks.{name} → {BENCHMARK_FILES[name]}", columns, [],
                 [f"Not run yet: `python -m benchmarks.{name}` writes {BENCHMARK_FILES[name]}."])


def yes_no(met: bool) -> Cell:
    return label("yes" if met else "no")


# ------------------------------------------------------------------------------ benchmarks/inference.py

def measured_paths(records: list) -> dict[tuple[str, str], dict[str, int]]:
    """{(model, size): {path: index in the file}} of the records with times, in the file's order."""
    groups: dict[tuple[str, str], dict[str, int]] = {}
    for index, record in enumerate(records):
        if record["model"] != "reference" and "skipped" not in record:
            groups.setdefault((record["model"], record["size"]), {})[record["path"]] = index
    return groups


def best_fp32(records: list, paths: dict[str, int]) -> int | None:
    """The index of the fastest fp32 path other than eager (by median), or None."""
    candidates = [paths[path] for path in FP32_PATHS if path in paths]
    return min(candidates, key=lambda index: records[index]["ms_median"], default=None)


def path_cells(records: list, index: int | None, fields: tuple[tuple[str, int], ...]) -> list[Cell]:
    """The (key, digits) `fields` of record `index` of inference.json; "—" where absent."""
    return [ours(records, BENCHMARK_FILES["inference"], f"{index}.{key}", digits, scientific=key.startswith("max"))
            if index is not None and key in records[index] else not_measured() for key, digits in fields]


def inference_table(inputs: ReportInputs) -> Table:
    """Per network and input: eager, the best fp32 path and int8, from benchmarks/inference.py."""
    columns = ("network", "input", "eager ms", "best fp32 path", "ms", "fps", "speed-up vs eager",
               "max |Δ| vs eager", "pixels labelled as eager", "int8 ms", "int8 speed-up", "int8 pixels as eager")
    records = inputs.benchmarks.get("inference")
    if records is None:
        return not_run("inference-paths", "Inference paths on the CPU", "inference", columns)
    rows = []
    for (model, size), paths in measured_paths(records).items():
        eager, best, int8 = paths.get("eager"), best_fp32(records, paths), paths.get(INT8_PATH)
        rows.append([label(model), label(size), *path_cells(records, eager, (("ms_median", 1),)),
                     label(records[best]["path"] if best is not None else NOT_COMPARABLE),
                     *path_cells(records, best, (("ms_median", 1), ("fps", 2), ("speedup_vs_eager", 2),
                                                 ("max_abs_diff_vs_eager", 1), ("label_agreement_vs_eager", 4))),
                     *path_cells(records, int8, (("ms_median", 1), ("speedup_vs_eager", 2),
                                                 ("label_agreement_vs_eager", 4)))])
    skipped = sorted({f"{r['model']} {r['size']} {r['path']}: {r['skipped']}" for r in records if "skipped" in r})
    reference = next((r for r in records if r["model"] == "reference"), {})
    notes = ["Study-width networks, untrained (time does not depend on the weights), batch 1; the paths are timed "
             "interleaved, the speed-up is the median of same-round eager ÷ path ratios. Paths: folded (BN merged, "
             "App. A), folded_channels_last, compiled (torch.compile, inductor with freezing), compiled_winograd "
             "(the same with the wide convolutions, ≥ 256 channels on one side and ≥ 128 on the other, as Winograd "
             "F(2x2, 3x3) GEMMs), aot_compiled (AOTInductor: the folded network compiled ahead of time, no Dynamo "
             "guards or Python between its kernels), onnxruntime, and "
             "onnxruntime_int8 (static quantisation; its accuracy: the quantisation table). Untrained networks with "
             "randomised BN are a hard case for agreement: SegNet's max-unpooling moves a value where a pooling "
             "window nearly ties, so its max |Δ| is large but local; the share of pixels labelled as eager says "
             "what it costs. FCN-8s has no batch norm: its folded path is the eager network, so its folded speed-up "
             "shows how far apart two timings of the same work land on this machine. A row with a reference file "
             "(--reference) is a peer's network, timed eager in the same rounds as the model it names."]
    if reference:
        notes.append(f"This machine in the same run: fp32 GEMM {reference.get('gemm_gflops_per_s')} GFLOP/s, 3x3 "
                     f"convolution {reference.get('conv3x3_gflops_per_s')} GFLOP/s, {reference.get('threads')} "
                     "threads.")
    notes += [f"Skipped: {entry}" for entry in skipped]
    return Table("inference-paths", "Inference paths on the CPU: eager, best fp32, int8", "Table B.1, App. A",
                 source("inference", records), columns, rows, notes)


# ------------------------------------------------------------------------------ targets

def inference_targets(inputs: ReportInputs) -> list[list[Cell]]:
    records = inputs.benchmarks.get("inference")
    if records is None:
        return []
    return [*robot_network_targets(records, inputs), *segnet_targets(records, inputs)]


def robot_network_targets(records: list, inputs: ReportInputs) -> list[list[Cell]]:
    """ENet + roughness at the robot's size, with each branch: its best fp32 path at twice the camera's rate,
    at least twice as fast as the public ENet's eager segmentation timed in the same rounds; ENet's int8 path."""
    file, rows = BENCHMARK_FILES["inference"], []
    for model, name in ROBOT_MODELS.items():
        best = best_fp32(records, measured_paths(records).get((model, ROBOT_SIZE), {}))
        if best is None:
            continue
        record = records[best]
        rows.append([label(f"{name} at {ROBOT_SIZE}, best fp32 path ≤ {1e3 / ROBOT_TARGET_FPS:.1f} ms median "
                           f"(≥ {ROBOT_TARGET_FPS:g} fps)"), ours(records, file, f"{best}.ms_median", 1),
                     label(record["path"]), yes_no(record["ms_median"] <= 1e3 / ROBOT_TARGET_FPS)])
        peer = next((r for r in records if r.get("timed_with") == model and r.get("size") == ROBOT_SIZE), None)
        target = label(f"{name} ≥ {PEER_SPEEDUP:g}x the public ENet (segmentation only, eager), same rounds")
        if peer is None or "speedup_vs_reference" not in record:
            rows.append([target, not_measured(), label("python -m benchmarks.inference --reference public-enet FILE"),
                         label("not measured")])
        else:
            rows.append([target, ours(records, file, f"{best}.speedup_vs_reference", 2),
                         label(f"{record['path']} vs {peer['model']} ({peer['reference_file']})"),
                         yes_no(record["speedup_vs_reference"] >= PEER_SPEEDUP)])
    rows.extend(int8_target(records, inputs, "enet", ROBOT_SIZE))
    return rows


def segnet_targets(records: list, inputs: ReportInputs) -> list[list[Cell]]:
    file, rows = BENCHMARK_FILES["inference"], []
    segnet = measured_paths(records).get(("segnet", SEGNET_SIZE), {})
    if not segnet:        # the file is a run of other networks or sizes: the targets are there, unmeasured
        return [[label(f"SegNet at {SEGNET_SIZE}: best fp32 ≥ {SEGNET_FP32_SPEEDUP:g}x eager, int8 ≥ "
                       f"{SEGNET_INT8_SPEEDUP:g}x"), not_measured(),
                 label(f"not in this run: python -m benchmarks.inference --models segnet --sizes {SEGNET_SIZE}"),
                 label("not measured")]]
    best = best_fp32(records, segnet)
    if best is not None and "speedup_vs_eager" in records[best]:
        record = records[best]
        rows.append([label(f"SegNet at {SEGNET_SIZE}, best fp32 path ≥ {SEGNET_FP32_SPEEDUP:g}x eager"),
                     ours(records, file, f"{best}.speedup_vs_eager", 2), label(record["path"]),
                     yes_no(record["speedup_vs_eager"] >= SEGNET_FP32_SPEEDUP)])
        rows.append(tolerance_target(inputs, records, best))
    rows.extend(int8_target(records, inputs, "segnet", SEGNET_SIZE))
    return rows


def int8_target(records: list, inputs: ReportInputs, model: str, size: str) -> list[list[Cell]]:
    """SegNet: int8 ≥ 3x eager; ENet: int8 faster than its best fp32 path; both losing ≤ 1 val mIoU point
    on the trained network (benchmarks/quantization.py)."""
    file, paths = BENCHMARK_FILES["inference"], measured_paths(records).get((model, size), {})
    int8 = paths.get(INT8_PATH)
    if int8 is None or "speedup_vs_eager" not in records[int8]:
        return []
    loss = next((q for q in inputs.benchmarks.get("quantization", []) if q["model"] == model), None)
    accuracy = ("val mIoU loss not measured (python -m benchmarks.quantization)" if loss is None else
                f"val mIoU loss {loss['int8_mean_iou_loss_points']:.2f} points (limit {INT8_MAX_LOSS_POINTS:g})"
                f", {loss['int8_edges_fp32_mean_iou_loss_points']:.2f} with the edges fp32")
    kept = loss is not None and loss["int8_kept"]
    if model == "segnet":
        met = records[int8]["speedup_vs_eager"] >= SEGNET_INT8_SPEEDUP and kept
        return [[label(f"SegNet at {size}, int8 ≥ {SEGNET_INT8_SPEEDUP:g}x eager, losing ≤ {INT8_MAX_LOSS_POINTS:g} "
                       "mIoU point"), ours(records, file, f"{int8}.speedup_vs_eager", 2), label(accuracy),
                 yes_no(met)]]
    best = best_fp32(records, paths)
    faster = best is not None and records[int8]["ms_median"] < records[best]["ms_median"]
    where = f"{accuracy}; best fp32: {records[best]['path']} {records[best]['ms_median']:.1f} ms" if best is not None \
        else accuracy
    return [[label(f"{model} at {size}, int8 faster than its best fp32 path, losing ≤ {INT8_MAX_LOSS_POINTS:g} mIoU "
                   "point"), ours(records, file, f"{int8}.ms_median", 1), label(where), yes_no(faster and kept)]]


def robot_path_targets(inputs: ReportInputs) -> list[list[Cell]]:
    """The robot's whole per-frame path (benchmarks/realtime.py) at p99 within the camera's frame period, and
    src.inference's memory over a long video (benchmarks/soak.py)."""
    rows = []
    realtime = inputs.benchmarks.get("realtime")
    if realtime is not None:
        file = BENCHMARK_FILES["realtime"]
        for model, name in ROBOT_MODELS.items():
            timed = [index for index, record in enumerate(realtime["records"])
                     if record["network"] == model and "total" in record and "ms_p99" in record["total"]]
            if not timed:
                continue
            best = min(timed, key=lambda index: realtime["records"][index]["total"]["ms_p99"])
            record = realtime["records"][best]
            frames = record.get("frames", 0)
            rows.append([label(f"the robot's whole path (read, ROI, {name}, policy), p99 over ≥ {P99_FRAMES} "
                               f"frames ≤ {CAMERA_PERIOD_MS:.1f} ms"),
                         ours(realtime, file, f"records.{best}.total.ms_p99", 1),
                         label(f"{record['path']}, reading {record.get('reading', 'inline')}, {frames} frames"),
                         yes_no(frames >= P99_FRAMES and record["total"]["ms_p99"] <= CAMERA_PERIOD_MS)])
    soak = inputs.benchmarks.get("soak")
    if soak is not None:
        rows.append([label(f"src.inference over a long video: RSS growth after the warm-up ≤ {SOAK_GROWTH_MB:g} MB"),
                     ours(soak, BENCHMARK_FILES["soak"], "growth_mb", 1),
                     label(f"{soak['frames']} frames, {soak['backend']}, {soak['model']}; "
                           f"{soak['slope_mb_per_1000_frames']:+.2f} MB per 1000 frames"),
                     yes_no(soak["growth_mb"] <= SOAK_GROWTH_MB)])
    return rows


def tolerance_target(inputs: ReportInputs, records: list, best: int) -> list[Cell]:
    """SegNet's best fp32 path gives eager's outputs within 1e-4: judged on the trained network over the val
    split (benchmarks/winograd.py) where that path has a stand-in there, else on the untrained benchmark
    network. On the trained network, on the images where every max-pooling picked eager's pixels; the
    others (a near-tie, which any reordering of the arithmetic can flip, folding included) are counted."""
    target = label(f"SegNet, that path's outputs within {FP32_TOLERANCE:g} of eager's")
    record = records[best]
    winograd, stand_in = inputs.benchmarks.get("winograd"), TRAINED_STAND_IN.get(record["path"])
    if winograd is None or stand_in is None:
        return [target, *path_cells(records, best, (("max_abs_diff_vs_eager", 1),)),
                label(f"max |Δ|, untrained network ({BENCHMARK_FILES['inference']})"),
                yes_no(record["max_abs_diff_vs_eager"] <= FP32_TOLERANCE)]
    trained, file = winograd["trained"], BENCHMARK_FILES["winograd"]
    path, folded, images = trained["paths"][stand_in], trained["paths"]["folded"], trained["val_images"]
    flipped = images - path["images_pooling_as_eager"]
    where = (f"trained SegNet, {stand_in}: max |Δ| on the {path['images_pooling_as_eager']} of {images} val images "
             f"whose max-poolings all picked eager's pixels; on the other {flipped}, a near-tie picked a neighbour: "
             f"max |Δ| {path['max_abs_diff_vs_eager']:.1e}, {path['logits_within_tolerance']:.4%} of all logits "
             f"within (folding alone: {images - folded['images_pooling_as_eager']} such images, max |Δ| "
             f"{folded['max_abs_diff_vs_eager']:.1e})")
    if path["max_abs_diff_vs_eager"] <= FP32_TOLERANCE:
        met = "yes"
    elif path["max_abs_diff_where_pooling_as_eager"] <= FP32_TOLERANCE:
        met = "yes, where the pooling agrees"
    else:
        met = "no"
    return [target, ours(winograd, file, f"trained.paths.{stand_in}.max_abs_diff_where_pooling_as_eager", 1,
                         scientific=True), label(where), label(met)]


def folding_target(inputs: ReportInputs) -> list[list[Cell]]:
    """Folding never slows a network: the smallest folded ÷ eager speed-up of the benchmark stage's
    networks with batch norm, beside the noise floor: the same ratio for a network without BN (FCN-8s:
    folding leaves it unchanged, its outputs equal eager's exactly), i.e. two timings of identical work."""
    records = inputs.timing["records"]
    folded = [index for index, record in enumerate(records) if "speedup_vs_eager" in record]
    identical = [index for index in folded if records[index].get("max_abs_diff_vs_eager") == 0.0]
    with_bn = [index for index in folded if index not in identical]
    if not with_bn:
        return []
    slowest = min(with_bn, key=lambda index: records[index]["speedup_vs_eager"])
    ratio, where = records[slowest]["speedup_vs_eager"], f"{records[slowest]['model']} {records[slowest]['size']}"
    floor = min((records[index]["speedup_vs_eager"] for index in identical), default=None)
    if floor is not None:
        where += f"; noise floor (a network without BN, folded = eager): {floor:.3f}"
    met = "yes" if ratio >= 1.0 else ("within the noise floor" if floor is not None and ratio >= floor else "no")
    return [[label("BN folding never slows a network (smallest folded ÷ eager speed-up, stage benchmark)"),
             ours(inputs.timing, TIMING, f"records.{slowest}.speedup_vs_eager", 3), label(where), label(met)]]


def other_targets(inputs: ReportInputs) -> list[list[Cell]]:
    rows = []
    roughness = inputs.benchmarks.get("roughness")
    if roughness is not None:
        rows.append([label(f"roughness ground truth for 2,255 patches ≤ {roughness['target_s']:g} s"),
                     ours(roughness, BENCHMARK_FILES["roughness"], "projected_2255_s", 1),
                     label(f"{roughness['points_per_s']:,.0f} points/s"),
                     yes_no(roughness["projected_2255_s"] <= roughness["target_s"])])
    training = inputs.benchmarks.get("training")
    if training is not None:
        records = training["records"]
        worst = max(range(len(records)), key=lambda index: records[index]["data_loading_share"])
        rows.append([label(f"training: data loading < {DATA_LOADING_SHARE:.0%} of a step (largest share)"),
                     ours(training, BENCHMARK_FILES["training"], f"records.{worst}.data_loading_share", 3),
                     label(records[worst]["training"]),
                     yes_no(records[worst]["data_loading_share"] < DATA_LOADING_SHARE)])
    return rows


def targets_table(inputs: ReportInputs) -> Table:
    rows = [*inference_targets(inputs), *robot_path_targets(inputs), *folding_target(inputs), *other_targets(inputs)]
    return Table("performance-targets", "Performance targets", PERFORMANCE_DOC, "the benchmark files below and stage "
                 f"benchmark → {TIMING}", ("target", "measured", "where", "met"), rows,
                 [] if rows else ["No benchmark results yet: run the scripts in benchmarks/."])


# ------------------------------------------------------------------------------ the other scripts

def quantization_table(inputs: ReportInputs) -> Table:
    columns = ("network", "input", *(f"val mIoU: {v}" for v in QUANTIZED_VARIANTS), "int8 loss (points)",
               "edges-fp32 loss (points)", "kept (≤ 1 point)", "int8 speed-up vs eager", "edges-fp32 speed-up")
    records = inputs.benchmarks.get("quantization")
    if records is None:
        return not_run("quantization", "int8 quantisation of the trained networks", "quantization", columns)
    file = BENCHMARK_FILES["quantization"]
    rows = [[label(record["model"]), label(record["size"]),
             *(ours(records, file, f"{index}.scores.{v}.without_threshold.mean_iou", 4) for v in QUANTIZED_VARIANTS),
             ours(records, file, f"{index}.int8_mean_iou_loss_points", 2),
             ours(records, file, f"{index}.int8_edges_fp32_mean_iou_loss_points", 2),
             label(record["int8_variant"]) if record["int8_kept"] else yes_no(False),
             ours(records, file, f"{index}.times.onnxruntime_int8.speedup_vs_eager", 2),
             ours(records, file, f"{index}.times.onnxruntime_int8_edges_fp32.speedup_vs_eager", 2)]
            for index, record in enumerate(records)]
    notes = ["The networks the pipeline trained (models/seg/<network>/model.pt, at their trained width), "
             "calibrated on train images, scored on the whole val split with the evaluate stage's code; eager "
             "equals metrics/segmentation.json. edges fp32: the first and last layers left in float (per-layer "
             "exclusion). An int8 path is kept only where it loses ≤ 1 mIoU point; the kept column names the "
             "fastest that does."]
    if records:
        ceiling = records[0]["int8_ceiling"]
        instructions = ", ".join(ceiling["cpu_int8_instructions"]) or "none (no VNNI or AMX)"
        notes.append(f"What int8 can gain on this CPU: one {ceiling['layer']} runs {ceiling['int8_speedup']:.2f}x "
                     f"faster in int8 than in fp32 in ONNX Runtime ({ceiling['fp32_ms']:.1f} → {ceiling['int8_ms']:.1f}"
                     f" ms); the CPU's int8 dot-product instructions: {instructions}.")
    return Table("quantization", "int8 quantisation of the trained networks (val split)", "Fig. 2's metric",
                 source("quantization", records), columns, rows, notes)


def training_table(inputs: ReportInputs) -> Table:
    columns = ("training", "stage", "ms per step", *(f"{part} share" for part in TRAINING_STEP_PARTS), "samples/s")
    training = inputs.benchmarks.get("training")
    if training is None:
        return not_run("training-steps", "Where a training step's time goes", "training", columns)
    file = BENCHMARK_FILES["training"]
    rows = [[label(record["training"]), label(record["stage"]), ours(training, file, f"records.{index}.ms_per_step", 1),
             *(ours(training, file, f"records.{index}.parts.{part}.share", 3) for part in TRAINING_STEP_PARTS),
             ours(training, file, f"records.{index}.samples_per_s", 1)]
            for index, record in enumerate(training["records"])]
    return Table("training-steps", "Where a training step's time goes", PERFORMANCE_DOC, source("training", training),
                 columns, rows, ["The training stages' own loaders, networks, losses and optimizers (default profile "
                                 "unless the file says otherwise); data = waiting on the DataLoader."])


def realtime_table(inputs: ReportInputs) -> Table:
    columns = ("network", "path", "reading", "frames", "frame ms (median)", "p99 ms", "fps", "camera fps")
    realtime = inputs.benchmarks.get("realtime")
    if realtime is None:
        return not_run("realtime", "The robot's per-frame path", "realtime", columns)
    file, rows = BENCHMARK_FILES["realtime"], []
    for index, record in enumerate(realtime["records"]):
        head = [label(record["network"]), label(record["path"]), label(record.get("reading", "inline"))]
        if "total" not in record:
            rows.append([*head, label(f"failed: {record.get('error', 'no times')}"),
                         *(not_measured() for _ in columns[4:])])
            continue
        total = f"records.{index}.total"
        rows.append([*head, label(record.get("frames", realtime["runs"])),
                     ours(realtime, file, f"{total}.ms_median", 1),
                     ours(realtime, file, f"{total}.ms_p99", 1) if "ms_p99" in record["total"] else not_measured(),
                     ours(realtime, file, f"{total}.fps", 2), ours(realtime, file, f"records.{index}.camera_fps", 0)])
    return Table("realtime", "The robot's per-frame path: read, ROI, network, policy", "Sec. V-B",
                 source("realtime", realtime), columns, rows, [str(realtime["note"])] if realtime.get("note") else [])


def soak_table(inputs: ReportInputs) -> Table:
    columns = ("model", "backend", "frames", "RSS after warm-up MB", "RSS last MB", "growth MB", "MB per 1000 frames")
    soak = inputs.benchmarks.get("soak")
    if soak is None:
        return not_run("soak", "Memory of src.inference over a long video", "soak", columns)
    file = BENCHMARK_FILES["soak"]
    row = [label(soak["model"]), label(soak["backend"]), ours(soak, file, "frames", 0),
           *(ours(soak, file, key, digits) for key, digits in (("rss_after_warmup_mb", 1), ("rss_last_mb", 1),
                                                               ("growth_mb", 1), ("slope_mb_per_1000_frames", 2)))]
    return Table("soak", "Memory of src.inference over a long video", "Sec. V-B", source("soak", soak), columns, [row],
                 [f"`{soak['command']}` in a child process, its VmRSS sampled every {soak['sample_every']} frames; "
                  f"growth counts from frame {soak['warmup_frames']} (after compiling and the allocator's first "
                  "pools)."])


def peaks(stage_mib: list[float], worker_mib: list[float]) -> str:
    """Peak memory at each factor: the stage's, and its largest worker's where it had workers."""
    return ", ".join(f"{stage:.0f}" + (f" / {worker:.0f}" if worker else "")
                     for stage, worker in zip(stage_mib, worker_mib, strict=True))


def scaling_table(inputs: ReportInputs) -> Table:
    """benchmarks/scaling.py: each stage's time and peak memory at several release sizes."""
    columns = ("stage", "factors", "seconds", "time slope", "peak MiB (stage / largest worker)", "memory spread",
               "linear and flat")
    scaling = inputs.benchmarks.get("scaling")
    title = "How each stage's cost grows with the data"
    if scaling is None:
        return not_run("scaling", title, "scaling", columns)
    file = BENCHMARK_FILES["scaling"]
    rows = []
    for index, row in enumerate(scaling["summary"]):
        slope = row["time_slope"]
        rows.append([label(row["stage"]), label(", ".join(f"{factor}x" for factor in row["factors"])),
                     label(", ".join(f"{seconds:.1f}" for seconds in row["seconds"])),
                     ours(scaling, file, f"summary.{index}.time_slope", 2) if slope is not None else not_measured(),
                     label(peaks(row["peak_rss_mib"], row["worker_peak_rss_mib"])),
                     ours(scaling, file, f"summary.{index}.memory_spread", 2),
                     yes_no(slope is not None and slope <= LINEAR_SLOPE and row["memory_spread"] <= FLAT_MEMORY)])
    return Table("scaling", title, PERFORMANCE_DOC, source("scaling", scaling), columns, rows,
                 [f"`{scaling['command']}`: the synthesizer's releases at each factor times the {scaling['profile']} "
                  "profile's image and patch counts, each stage in its own process as dvc repro runs it (the "
                  f"trainings: one epoch; the data stages on {scaling['workers']} worker processes). Time slope: "
                  "the log-log slope of the seconds over the factor (1 = linear); "
                  f"memory spread: the largest peak resident memory over the smallest (1 = flat). Linear and flat: "
                  f"slope ≤ {LINEAR_SLOPE} and spread ≤ {FLAT_MEMORY}."])


def winograd_tables(inputs: ReportInputs) -> list[Table]:
    """benchmarks/winograd.py: per SegNet layer shape, direct vs Winograd; and the trained network's agreement."""
    layer_columns = ("in channels", "out channels", "size", "layers", "direct ms", "Winograd ms", "speed-up",
                     "direct max |error|", "Winograd max |error|", "replaced")
    trained_columns = ("path", "val mIoU", "max |Δ| vs eager", "logits within 1e-4", "pixels labelled as eager",
                       "images pooled as eager", "max |Δ| on those")
    winograd = inputs.benchmarks.get("winograd")
    if winograd is None:
        return [not_run("winograd-layers", "Winograd F(2x2, 3x3) per SegNet layer", "winograd", layer_columns),
                not_run("winograd-trained", "Fast fp32 paths on the trained SegNet", "winograd", trained_columns)]
    file = BENCHMARK_FILES["winograd"]
    layers = [[*(ours(winograd, file, f"layers.{index}.{key}", 0) for key in ("in_channels", "out_channels")),
               label(layer["size"]), ours(winograd, file, f"layers.{index}.layers", 0),
               *(ours(winograd, file, f"layers.{index}.{key}", 2) for key in ("direct_ms", "winograd_ms",
                                                                            "winograd_speedup")),
               *(ours(winograd, file, f"layers.{index}.{key}", 1, scientific=True)
                 for key in ("direct_max_error", "winograd_max_error")), yes_no(layer["replaced"])]
              for index, layer in enumerate(winograd["layers"])]
    trained = winograd["trained"]
    rows = [[label("eager"), ours(winograd, file, "trained.eager_val_mean_iou.without_threshold", 4),
             *(not_measured() for _ in trained_columns[2:])]]
    rows += [[label(path), ours(winograd, file, f"trained.paths.{path}.val_mean_iou.without_threshold", 4),
              ours(winograd, file, f"trained.paths.{path}.max_abs_diff_vs_eager", 1, scientific=True),
              ours(winograd, file, f"trained.paths.{path}.logits_within_tolerance", 6),
              ours(winograd, file, f"trained.paths.{path}.label_agreement_vs_eager", 6),
              ours(winograd, file, f"trained.paths.{path}.images_pooling_as_eager", 0),
              ours(winograd, file, f"trained.paths.{path}.max_abs_diff_where_pooling_as_eager", 1, scientific=True)]
             for path in WINOGRAD_TRAINED_PATHS]
    return [Table("winograd-layers", f"Winograd F(2x2, 3x3) per SegNet layer at {winograd['size']}", PERFORMANCE_DOC,
                  source("winograd", winograd), layer_columns, layers,
                  ["Each distinct 3x3 convolution of the study-width SegNet, compiled as in the compiled path (conv + "
                   "ReLU), direct (oneDNN) vs Winograd (src/inference/winograd.py), timed interleaved; errors are "
                   f"against a float64 convolution. compiled_winograd replaces the layers with ≥ "
                   f"{winograd['wide_channels']} input and output channels: the wide ones, where the GEMMs dominate "
                   "the transforms' memory traffic."]),
            Table("winograd-trained", "Fast fp32 paths on the trained SegNet (val split)", "Fig. 2's metric",
                  source("winograd", winograd), trained_columns, rows,
                  [f"The pipeline's trained SegNet ({trained['val_images']} val images at {trained['size']}) against "
                   "its eager network. compiled_winograd_everywhere makes every 3x3 convolution a Winograd one, "
                   "stricter than the deployed rule (the trained width has no layer that wide). Folding alone, the "
                   "study's deployment step, already moves some outputs by far more than 1e-4: where two values of "
                   "a 2x2 max-pooling window are within rounding of each other, any reordering of the arithmetic "
                   "can pick the other one, and the decoder's unpooling puts the value elsewhere. So each path is "
                   "also shown on the images where every pooling picked eager's pixels (for this comparison the "
                   "pooling runs outside the compiled graph, to record its choice)."])]


def performance_tables(inputs: ReportInputs) -> dict[str, Table]:
    tables = [targets_table(inputs), inference_table(inputs), quantization_table(inputs), *winograd_tables(inputs),
              training_table(inputs), realtime_table(inputs), soak_table(inputs), scaling_table(inputs)]
    return {table.key: table for table in tables}
