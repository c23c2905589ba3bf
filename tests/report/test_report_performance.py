"""The report's performance section (the benchmarks' latest results and their targets) and
its stages-and-params section (each input traced to the stage and params that wrote it, from
dvc.lock). Fixture inputs in tmp_path; every number shown is checked against its JSON."""

from __future__ import annotations

import hashlib
import json
import math
import re

import pytest
import yaml

from src.core.atomic import write_json
from src.core.errors import DataError
from src.core.outputs import Timing, TimingRecord
from src.report.cells import at
from src.report.formatting import format_number
from src.report.hand_run_files import BENCHMARK_SCHEMAS
from tests.helpers import example
from tests.report.test_report import cells_by_source, parse, render, write, write_report_inputs

INFERENCE = [
    {"model": "reference", "device": "test CPU", "gemm_gflops_per_s": 300.0, "conv3x3_gflops_per_s": 290.0,
     "threads": 2},
    {"model": "enet_roughness", "size": "192x384", "path": "eager", "ms_median": 47.0, "ms_min": 45.0,
     "ms_max": 50.0, "fps": 21.28},
    {"model": "enet_roughness", "size": "192x384", "path": "compiled", "ms_median": 31.0, "ms_min": 30.0,
     "ms_max": 33.0, "fps": 32.26, "speedup_vs_eager": 1.52, "max_abs_diff_vs_eager": 2e-6,
     "label_agreement_vs_eager": 1.0, "speedup_vs_reference": 1.33},
    {"model": "enet_roughness", "size": "192x384", "path": "onnxruntime", "skipped": "RuntimeError: no <b>ORT</b>"},
    {"model": "public-enet", "size": "192x384", "path": "eager", "ms_median": 41.2, "ms_min": 40.0, "ms_max": 43.0,
     "fps": 24.27, "reference_file": "PyTorch-ENet/models/enet.py", "timed_with": "enet_roughness"},
    {"model": "enet_roughness_realtime", "size": "192x384", "path": "aot_compiled", "ms_median": 16.5,
     "ms_min": 16.0, "ms_max": 17.0, "fps": 60.6, "speedup_vs_eager": 2.6, "max_abs_diff_vs_eager": 2e-6,
     "label_agreement_vs_eager": 1.0},
    {"model": "enet", "size": "192x384", "path": "compiled", "ms_median": 14.0, "ms_min": 13.0, "ms_max": 15.0,
     "fps": 71.4, "speedup_vs_eager": 2.1, "max_abs_diff_vs_eager": 1e-6},
    {"model": "enet", "size": "192x384", "path": "onnxruntime_int8", "ms_median": 21.0, "ms_min": 20.0, "ms_max": 22.0,
     "fps": 47.6, "speedup_vs_eager": 1.4, "max_abs_diff_vs_eager": 0.3},
    {"model": "segnet", "size": "256x512", "path": "eager", "ms_median": 660.0, "ms_min": 650.0, "ms_max": 700.0,
     "fps": 1.52},
    {"model": "segnet", "size": "256x512", "path": "folded", "ms_median": 640.0, "ms_min": 630.0, "ms_max": 650.0,
     "fps": 1.56, "speedup_vs_eager": 1.03, "max_abs_diff_vs_eager": 3e-5},
    {"model": "segnet", "size": "256x512", "path": "compiled", "ms_median": 600.0, "ms_min": 590.0, "ms_max": 610.0,
     "fps": 1.67, "speedup_vs_eager": 1.1, "max_abs_diff_vs_eager": 4e-5},
    {"model": "segnet", "size": "256x512", "path": "compiled_winograd", "ms_median": 470.0, "ms_min": 460.0,
     "ms_max": 480.0, "fps": 2.13, "speedup_vs_eager": 1.41, "max_abs_diff_vs_eager": 1e-3,
     "label_agreement_vs_eager": 1.0},
    {"model": "segnet", "size": "256x512", "path": "onnxruntime_int8", "ms_median": 350.0, "ms_min": 340.0,
     "ms_max": 360.0, "fps": 2.86, "speedup_vs_eager": 1.9, "max_abs_diff_vs_eager": 0.2,
     "label_agreement_vs_eager": 0.9812},
]
CEILING = {"layer": "3x3 conv 512->512 at 32x64", "fp32_ms": 30.0, "int8_ms": 20.0, "int8_speedup": 1.5,
           "cpu_int8_instructions": []}
QUANTIZATION = [{"model": model, "size": "256x512", "int8_mean_iou_loss_points": loss,
                 "int8_edges_fp32_mean_iou_loss_points": edges, "max_loss_points": 1.0, "int8_kept": kept,
                 "int8_variant": variant, "int8_ceiling": CEILING, "device": "test CPU",
                 "scores": {v: {"without_threshold": {"mean_iou": m}} for v, m in
                            (("eager", 0.4967), ("onnxruntime", 0.4967), ("onnxruntime_int8", 0.4967 - loss / 100),
                             ("onnxruntime_int8_edges_fp32", 0.4967 - edges / 100))},
                 "times": {"eager": {"ms_median": 150.0}, "onnxruntime": {"ms_median": 140.0},
                           "onnxruntime_int8": {"ms_median": 80.0, "speedup_vs_eager": 1.87},
                           "onnxruntime_int8_edges_fp32": {"ms_median": 90.0, "speedup_vs_eager": 1.66}}}
                for model, loss, edges, kept, variant in (("segnet", 0.73, 0.5, True, "onnxruntime_int8"),
                                                          ("enet", 1.54, 1.2, False, None))]
TRAINING = {"device": "test CPU", "records": [
    {"training": name, "stage": stage, "ms_per_step": ms, "data_loading_share": share, "samples_per_s": 3.9,
     "parts": {part: {"share": value} for part, value in zip(("data", "to_device", "forward_loss", "backward",
                                                              "optimizer"), (share, 0.0, 0.4, 0.5, 0.1 - share),
                                                             strict=True)}}
    for name, stage, ms, share in (("segnet", "train_segmentation@segnet", 2593.4, 0.014),
                                   ("roughness", "train_roughness@sgd-berhu", 1111.0, 0.006))]}
ROUGHNESS = {"patches": 2255, "points_per_s": 986034, "seconds": 22.4, "projected_2255_s": 22.4, "target_s": 30.0}
REALTIME = {"device": "test CPU", "note": "per frame", "records": [
    {"network": "enet_roughness", "path": "onnx", "reading": "ahead", "frames": 600, "camera_fps": 30.0,
     "total": {"ms_median": 44.2, "fps": 22.6, "ms_p99": 52.0}},
    {"network": "enet_roughness", "path": "compiled", "reading": "ahead", "frames": 600, "camera_fps": 30.0,
     "total": {"ms_median": 27.0, "fps": 37.0, "ms_p99": 31.5}},
    {"network": "enet_roughness", "path": "eager", "reading": "inline", "error": "RuntimeError: no frames"}]}
SOAK = {"frames": 10000, "backend": "compiled", "model": "untrained enet + roughness branch", "growth_mb": 1.2,
        "slope_mb_per_1000_frames": 0.05, "device": "test CPU"}
WINOGRAD = {"size": "256x512", "wide_channels": 256, "device": "test CPU", "layers": [
    {"in_channels": c, "out_channels": k, "size": size, "layers": n, "replaced": c >= 256 and k >= 256,
     "direct_ms": d, "winograd_ms": w, "winograd_speedup": round(d / w, 2), "direct_max_error": 3e-6,
     "winograd_max_error": 1e-6} for c, k, size, n, d, w in ((64, 64, "256x512", 2, 40.0, 130.0),
                                                            (512, 512, "32x64", 5, 30.0, 16.5))],
    "trained": {"val_images": 137, "size": "96x192", "tolerance": 1e-4,
                "eager_val_mean_iou": {"without_threshold": 0.4967},
                "paths": {path: {"max_abs_diff_vs_eager": diff, "logits_within_tolerance": within,
                                 "label_agreement_vs_eager": 0.9999, "images_pooling_as_eager": agree,
                                 "max_abs_diff_where_pooling_as_eager": there,
                                 "val_mean_iou": {"without_threshold": 0.4967}}
                          for path, diff, within, agree, there in (
                              ("folded", 0.4, 0.99998, 119, 1.1e-5), ("compiled", 0.5, 0.99997, 120, 2e-5),
                              ("compiled_winograd_everywhere", 0.3, 0.99996, 121, 9e-6))}}}
SCALING = {"command": "python -m benchmarks.scaling", "profile": "default", "device": "test CPU", "summary": [
    {"stage": stage, "factors": [1, 4, 16], "seconds": seconds, "time_slope": slope, "peak_rss_mib": memory,
     "memory_spread": round(max(memory) / min(memory), 3), "worker_peak_rss_mib": [0.0, 120.0, 121.0]}
    for stage, seconds, slope, memory in (("build_terrain", [10.0, 41.0, 170.0], 1.02, [300.0, 310.0, 330.0]),
                                          ("synthesize", [5.0, 40.0, 300.0], 1.48, [200.0, 420.0, 900.0]))]}
BENCHMARKS = {"inference": INFERENCE, "quantization": QUANTIZATION, "training": TRAINING, "roughness": ROUGHNESS,
              "realtime": REALTIME, "winograd": WINOGRAD, "soak": SOAK, "scaling": SCALING}


def write_benchmarks(root) -> dict:
    """Each benchmark file: the values above, in a complete record of its schema (src/core/outputs.py)."""
    written = {}
    for name, values in BENCHMARKS.items():
        payload = example(BENCHMARK_SCHEMAS[name], values)
        write(root / f"reports/benchmarks/{name}.json", BENCHMARK_SCHEMAS[name], payload)
        written[f"reports/benchmarks/{name}.json"] = payload
    return written


@pytest.fixture(scope="module")
def with_benchmarks(tmp_path_factory):
    root = tmp_path_factory.mktemp("performance")
    payloads = write_report_inputs(root)
    payloads.update(write_benchmarks(root))
    return root, payloads, render(root)


def _rows(parsed, table: str) -> list[list[str]]:
    return [[cell["value_text"] for cell in row] for row in parsed.tables[table]]


def test_every_benchmark_number_shown_equals_its_json(with_benchmarks):
    _, payloads, html = with_benchmarks
    checked = dict.fromkeys(BENCHMARKS, 0)
    for source, cells in cells_by_source(parse(html)).items():
        file, _, key = source.partition("#")
        if not file.startswith("reports/benchmarks/"):
            continue
        value = at(payloads[file], key)
        for cell in cells:
            digits, scientific = int(cell["data-digits"]), cell.get("data-format") == "e"
            assert cell["value_text"] == format_number(value, digits, scientific=scientific), source
            assert math.isclose(float(cell["data-value"]), value, abs_tol=1e-12), source
        checked[file.split("/")[-1].removesuffix(".json")] += 1
    assert all(count >= 1 for count in checked.values()), checked
    for file in payloads:
        if file.startswith("reports/benchmarks/"):
            assert file in html      # named in the table's source line and in the inputs list


def test_the_targets_are_judged_from_the_measured_numbers(with_benchmarks):
    root, payloads, html = with_benchmarks
    rows = {row[0]: row[1:] for row in _rows(parse(html), "performance-targets")}
    by_start = {start: next(v for k, v in rows.items() if k.startswith(start)) for start in
                ("ENet + roughness (the study's branch)", "ENet + roughness (the study's branch) ≥ 2x",
                 "enet at 192x384, int8",
                 "SegNet at 256x512, best fp32", "SegNet, that path", "SegNet at 256x512, int8",
                 "the robot's whole path", "src.inference over a long video", "BN folding", "roughness ground truth",
                 "training")}
    assert by_start["ENet + roughness (the study's branch)"] == ["31.0", "compiled", "no"]              # > 16.7 ms
    table = _rows(parse(html), "performance-targets")
    realtime = next(i for i, row in enumerate(table) if row[0].startswith("ENet + roughness (real-time branch"))
    assert table[realtime][1:] == ["16.5", "aot_compiled", "yes"]               # each branch judged on its own
    assert table[realtime + 1][1:] == ["—", "python -m benchmarks.inference --reference public-enet FILE",
                                       "not measured"]                          # no peer timed in its rounds
    assert by_start["ENet + roughness (the study's branch) ≥ 2x"] == [
        "1.33", "compiled vs public-enet (PyTorch-ENet/models/enet.py)", "no"]
    assert by_start["enet at 192x384, int8"] == [
        "21.0", "val mIoU loss 1.54 points (limit 1), 1.20 with the edges fp32; best fp32: compiled 14.0 ms", "no"]
    # the best p99 of the timed records (an error record is passed over)
    assert by_start["the robot's whole path"] == ["31.5", "compiled, reading ahead, 600 frames", "yes"]
    assert by_start["src.inference over a long video"][::2] == ["1.2", "yes"]
    assert by_start["SegNet at 256x512, best fp32"] == ["1.41", "compiled_winograd", "yes"]
    tolerance = by_start["SegNet, that path"]       # judged on the trained network's stand-in for that path
    assert tolerance[0] == "9.0e-06" and tolerance[2] == "yes, where the pooling agrees"
    assert tolerance[1].startswith("trained SegNet, compiled_winograd_everywhere: max |Δ| on the 121 of 137 val")
    assert "on the other 16, a near-tie picked a neighbour: max |Δ| 3.0e-01, 99.9960% of all logits" in tolerance[1]
    assert "(folding alone: 18 such images, max |Δ| 4.0e-01)" in tolerance[1]
    assert by_start["SegNet at 256x512, int8"] == [                                                    # < 3x
        "1.90", "val mIoU loss 0.73 points (limit 1), 0.50 with the edges fp32", "no"]
    folded = [r["speedup_vs_eager"] for r in payloads["metrics/timing.json"]["records"] if "speedup_vs_eager" in r]
    assert by_start["BN folding"][0] == format_number(min(folded), 3)   # the fixture's networks all have BN
    assert by_start["BN folding"][2] == ("yes" if min(folded) >= 1 else "no")
    assert by_start["roughness ground truth"][0] == "22.4" and by_start["roughness ground truth"][2] == "yes"
    assert by_start["training"] == ["0.014", "segnet", "yes"]


@pytest.mark.parametrize(("with_bn", "floor", "verdict"), [(1.02, 0.95, "yes"), (0.97, 0.95, "within the noise floor"),
                                                          (0.90, 0.95, "no"), (0.97, None, "no")])
def test_folding_is_judged_against_the_noise_floor_of_a_network_without_bn(tmp_path, with_bn, floor, verdict):
    write_report_inputs(tmp_path)
    timing = json.loads((tmp_path / "metrics/timing.json").read_text())
    records = [{"model": "segnet", "size": "256x512", "path": "eager", "ms_median": 10.0, "ms_min": 9.0,
                "ms_max": 11.0, "fps": 100.0},
               {"model": "segnet", "size": "256x512", "path": "folded", "ms_median": 10.0, "ms_min": 9.0,
                "ms_max": 11.0, "fps": 100.0, "max_abs_diff_vs_eager": 3e-6, "speedup_vs_eager": with_bn}]
    if floor is not None:
        records.append({"model": "fcn8s", "size": "256x512", "path": "folded", "ms_median": 10.0, "ms_min": 9.0,
                        "ms_max": 11.0, "fps": 100.0, "max_abs_diff_vs_eager": 0.0, "speedup_vs_eager": floor})
    write(tmp_path / "metrics/timing.json", Timing, {**timing, "records": [example(TimingRecord, r) for r in records]})
    rows = [row for row in _rows(parse(render(tmp_path)), "performance-targets") if row[0].startswith("BN folding")]
    assert rows == [[rows[0][0], format_number(with_bn, 3), "segnet 256x512" + (
        f"; noise floor (a network without BN, folded = eager): {floor:.3f}" if floor is not None else ""), verdict]]


def test_the_paths_table_picks_the_fastest_fp32_path_and_lists_what_was_skipped(with_benchmarks):
    _, _, html = with_benchmarks
    rows = {(row[0], row[1]): row[2:] for row in _rows(parse(html), "inference-paths")}
    assert rows[("segnet", "256x512")][:2] == ["660.0", "compiled_winograd"]   # the fastest; int8 is not fp32
    assert rows[("segnet", "256x512")][-3:] == ["350.0", "1.90", "0.9812"]
    assert rows[("enet_roughness", "192x384")][1] == "compiled"
    assert "Skipped: enet_roughness 192x384 onnxruntime: RuntimeError: no &lt;b&gt;ORT&lt;/b&gt;" in html


def test_without_the_trained_comparison_the_tolerance_is_judged_on_the_benchmark_network(tmp_path):
    write_report_inputs(tmp_path)
    write_benchmarks(tmp_path)
    (tmp_path / "reports/benchmarks/winograd.json").unlink()
    records = [r for r in INFERENCE if r.get("path") != "compiled_winograd"]
    write(tmp_path / "reports/benchmarks/inference.json", BENCHMARK_SCHEMAS["inference"], records)
    rows = [row for row in _rows(parse(render(tmp_path)), "performance-targets") if row[0].startswith("SegNet, that")]
    assert rows == [[rows[0][0], "4.0e-05", "max |Δ|, untrained network (reports/benchmarks/inference.json)", "yes"]]


def test_the_winograd_tables_show_each_layer_and_the_trained_paths(with_benchmarks):
    _, _, html = with_benchmarks
    parsed = parse(html)
    assert _rows(parsed, "winograd-layers") == [
        ["64", "64", "256x512", "2", "40.00", "130.00", "0.31", "3.0e-06", "1.0e-06", "no"],
        ["512", "512", "32x64", "5", "30.00", "16.50", "1.82", "3.0e-06", "1.0e-06", "yes"]]
    assert _rows(parsed, "winograd-trained") == [
        ["eager", "0.4967", "—", "—", "—", "—", "—"],
        ["folded", "0.4967", "4.0e-01", "0.999980", "0.999900", "119", "1.1e-05"],
        ["compiled", "0.4967", "5.0e-01", "0.999970", "0.999900", "120", "2.0e-05"],
        ["compiled_winograd_everywhere", "0.4967", "3.0e-01", "0.999960", "0.999900", "121", "9.0e-06"]]


def test_benchmarks_not_run_are_said_so(tmp_path):
    write_report_inputs(tmp_path)
    html = render(tmp_path)
    for name in BENCHMARKS:
        if name != "roughness":   # the roughness benchmark has no table of its own, only a target row
            assert f"Not run yet: `python -m benchmarks.{name}` writes reports/benchmarks/{name}.json." in html
    targets = _rows(parse(html), "performance-targets")
    assert [row[0].split(" ")[:2] for row in targets] == [["BN", "folding"]]   # from stage benchmark only


def test_a_run_without_segnet_says_its_targets_are_not_measured(tmp_path):
    write_report_inputs(tmp_path)
    write_benchmarks(tmp_path)
    write_json(tmp_path / "reports/benchmarks/inference.json", [r for r in INFERENCE if r["model"] != "segnet"])
    targets = _rows(parse(render(tmp_path)), "performance-targets")
    segnet = [row for row in targets if row[0].startswith("SegNet at 256x512")]
    assert segnet == [["SegNet at 256x512: best fp32 ≥ 1.3x eager, int8 ≥ 3x", "—",
                       "not in this run: python -m benchmarks.inference --models segnet --sizes 256x512",
                       "not measured"]]


def test_a_malformed_benchmark_file_is_one_line_naming_file_and_key(tmp_path):
    write_report_inputs(tmp_path)
    write_benchmarks(tmp_path)
    broken = [dict(INFERENCE[1], ms_median="fast")]
    write_json(tmp_path / "reports/benchmarks/inference.json", broken)
    with pytest.raises(DataError, match=r"^reports/benchmarks/inference.json: '0.ms_median' is \"fast\""):
        render(tmp_path)
    write_json(tmp_path / "reports/benchmarks/inference.json", {"not": "a list"})
    with pytest.raises(DataError, match=r"^reports/benchmarks/inference.json: input should be a valid list"):
        render(tmp_path)
    write_json(tmp_path / "reports/benchmarks/inference.json", [{k: v for k, v in INFERENCE[1].items() if k != "fps"}])
    with pytest.raises(DataError, match=r"^reports/benchmarks/inference.json: no key '0.fps'$"):
        render(tmp_path)


# ------------------------------------------------------------------------------------- dvc.lock

def _md5(path) -> str:
    return hashlib.md5(path.read_bytes(), usedforsecurity=False).hexdigest()


def test_each_stage_is_shown_with_its_params_and_whether_its_outputs_are_the_recorded_ones(tmp_path):
    write_report_inputs(tmp_path)
    segmentation = _md5(tmp_path / "metrics/segmentation.json")
    lock = {"schema": "2.0", "stages": {
        "evaluate": {"cmd": "python -m stages.evaluate",
                     "params": {"params.yaml": {"evaluate": {"samples": 4}, "inference.confidence_threshold": 0.4}},
                     "outs": [{"path": "metrics/segmentation.json", "md5": segmentation},
                              {"path": "metrics/roughness.json", "md5": "0" * 32},
                              {"path": "evaluation", "md5": "1" * 32 + ".dir"}]},
        "benchmark": {"cmd": "python -m stages.benchmark", "outs": [{"path": "metrics/gone.json", "md5": "2" * 32}]},
        "report": {"cmd": "python -m stages.report", "params": {"params.yaml": {"seed": 0}}}}}
    (tmp_path / "dvc.lock").write_text(yaml.safe_dump(lock))
    html = render(tmp_path)
    section = html[html.index('<section id="lineage">'):]
    text = re.sub(r"\s+", " ", re.sub(r"<[^>]+>", " ", section))
    assert "evaluate.samples = 4" in text and "inference.confidence_threshold = 0.4" in text
    assert f"metrics/segmentation.json {segmentation} (as recorded)" in text
    assert "metrics/roughness.json " + "0" * 32 + " (changed since (rerun `dvc repro`))" in text
    assert "(folder (`dvc status` checks it))" in text and "metrics/gone.json " + "2" * 32 + " (missing)" in text
    assert 'id="stage-evaluate"' in section and 'id="stage-benchmark"' in section
    assert 'id="stage-report"' not in section          # the stage being written is not its own input


def test_no_dvc_lock_is_said_so_and_a_broken_one_is_one_line(tmp_path):
    write_report_inputs(tmp_path)
    assert "No dvc.lock: these inputs were not built by" in render(tmp_path)
    (tmp_path / "dvc.lock").write_text("stages: [unclosed")
    with pytest.raises(DataError, match=r"^dvc.lock: not a readable dvc.lock"):
        render(tmp_path)


def test_the_scaling_table_judges_each_stage_by_its_slope_and_memory_and_the_figure_is_drawn(with_benchmarks):
    _, _, html = with_benchmarks
    rows = _rows(parse(html), "scaling")
    assert [(row[0], row[3], row[-1]) for row in rows] == [("build_terrain", "1.02", "yes"),
                                                          ("synthesize", "1.48", "no")]
    assert "Stage time over the release size" in html


def test_the_benchmark_files_are_listed_among_the_inputs(with_benchmarks):
    root, payloads, html = with_benchmarks
    inputs = html[html.index('<section id="inputs">'):html.index('<section id="lineage">')]
    for name in BENCHMARKS:
        digest = hashlib.sha256((root / f"reports/benchmarks/{name}.json").read_bytes()).hexdigest()
        assert f"reports/benchmarks/{name}.json" in inputs and digest in inputs
    assert json.loads((root / "reports/benchmarks/roughness.json").read_text()) == payloads[
        "reports/benchmarks/roughness.json"]
