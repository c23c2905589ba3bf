"""Timing (Table B.1, Table A.1, Sec. V.B): src/inference/timing.py, the `benchmark` stage,
`python -m benchmarks.inference` and `python -m benchmarks.operators`. Never asserts on wall-clock
times, only on counts, schema and agreement."""

from __future__ import annotations

import copy
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from benchmarks import inference, operators
from src.core.config import as_params
from src.core.errors import ConfigError
from src.inference.network_timing import benchmark
from src.inference.timing import (
    count_gflops,
    max_abs_difference,
    select_device,
    speedup,
    time_interleaved,
    time_paths,
    time_runs,
    torch_threads,
)
from src.models import build_model

REPOSITORY = Path(__file__).resolve().parents[2]
RECORD_KEYS = {"model", "size", "path", "ms_median", "ms_min", "ms_max", "fps", "gflops", "params"}


@pytest.fixture
def benchmark_params(smoke_params) -> dict:
    """The smoke profile with every network, both paths, tiny sizes and one thread."""
    params = copy.deepcopy(smoke_params)
    params["benchmark"].update({"models": ["fcn8s", "segnet", "enet", "segnet_roughness", "enet_roughness"],
                                "sizes": [[32, 64], [24, 40]], "paths": ["eager", "folded"], "width": 0.125,
                                "warmup": 1, "runs": 2, "threads": 1, "device": "cpu"})
    return params


def test_time_runs_calls_warmup_plus_runs_times_and_returns_runs_values():
    calls = []
    times = time_runs(lambda: calls.append(1), runs=4, warmup=3)
    assert len(calls) == 7
    assert len(times) == 4 and all(t >= 0 for t in times)
    assert len(time_runs(lambda: None, runs=1, warmup=0)) == 1


def test_time_interleaved_warms_each_up_then_calls_each_once_a_round_in_shuffled_orders():
    calls = []
    functions = {name: (lambda name=name: calls.append(name)) for name in "abc"}
    times = time_interleaved(functions, runs=12, warmup=2)
    assert calls[:6] == ["a", "a", "b", "b", "c", "c"]
    rounds = [tuple(calls[start:start + 3]) for start in range(6, len(calls), 3)]
    assert len(rounds) == 12 and all(sorted(order) == ["a", "b", "c"] for order in rounds)
    # no function always follows the same other (a rotation of one order would keep every neighbour)
    followers = {name: {order[order.index(name) + 1] for order in rounds if order[-1] != name} for name in "abc"}
    assert all(len(after) == 2 for after in followers.values()), followers
    assert {name: len(values) for name, values in times.items()} == {"a": 12, "b": 12, "c": 12}
    calls.clear()
    time_interleaved(functions, runs=12, warmup=2)
    assert [tuple(calls[start:start + 3]) for start in range(6, len(calls), 3)] == rounds   # seeded


def test_speedup_is_the_median_of_same_round_ratios():
    # round 2 was a slow spell for both paths: the per-round ratio is still 2
    assert speedup([10.0, 50.0, 10.0], baseline=[20.0, 100.0, 20.0]) == 2.0
    assert speedup([20.0, 20.0, 40.0], baseline=[10.0, 10.0, 10.0]) == 0.5


def test_time_paths_yields_one_result_per_path_and_folded_agrees():
    torch.manual_seed(0)
    model = build_model("enet", 6).eval()
    results = list(time_paths(model, torch.randn(1, 3, 32, 48), ["folded", "eager", "folded_channels_last"],
                              runs=1, warmup=0, device=torch.device("cpu")))
    assert [r["path"] for r in results] == ["folded", "eager", "folded_channels_last"]
    assert "max_abs_diff_vs_eager" not in results[1]
    assert results[0]["max_abs_diff_vs_eager"] < 1e-4 and results[2]["max_abs_diff_vs_eager"] < 1e-4
    assert results[0]["speedup_vs_eager"] > 0 and "speedup_vs_eager" not in results[1]
    with pytest.raises(ValueError, match="unknown path"):
        list(time_paths(model, torch.randn(1, 3, 8, 8), ["compiled"], 1, 0, torch.device("cpu")))


def test_gflops_and_differences():
    convolution = torch.nn.Conv2d(3, 4, 3, padding=1, bias=False)
    assert count_gflops(convolution, torch.randn(1, 3, 10, 10)) == pytest.approx(2 * 3 * 4 * 9 * 100 / 1e9)
    assert max_abs_difference((torch.zeros(2), torch.ones(2)), (torch.zeros(2), torch.zeros(2))) == 1.0


def test_torch_threads_restores_the_previous_count():
    before = torch.get_num_threads()
    with torch_threads(1) as threads:
        assert threads == torch.get_num_threads() == 1
    assert torch.get_num_threads() == before


def test_the_stage_writes_one_record_per_model_size_and_path(benchmark_params, tmp_path, capsys):
    output = tmp_path / "metrics" / "timing.json"
    benchmark(as_params(benchmark_params), output)
    timing = json.loads(output.read_text())
    assert {"device", "threads", "torch", "warmup", "runs", "width", "note", "records"} <= set(timing)
    assert timing["threads"] == 1 and timing["runs"] == 2 and timing["warmup"] == 1 and timing["width"] == 0.125
    assert timing["torch"] == torch.__version__ and "untrained" in timing["note"]
    settings = benchmark_params["benchmark"]
    expected = [(m, f"{h}x{w}", p) for m in settings["models"] for h, w in settings["sizes"] for p in settings["paths"]]
    assert [(r["model"], r["size"], r["path"]) for r in timing["records"]] == expected
    for record in timing["records"]:
        folded = record["path"] == "folded"
        assert set(record) == RECORD_KEYS | ({"max_abs_diff_vs_eager", "speedup_vs_eager"} if folded else set())
        assert record["ms_min"] <= record["ms_median"] <= record["ms_max"] and record["fps"] > 0
        assert record["params"] > 0 and record["gflops"] >= 0
        if folded:
            assert record["max_abs_diff_vs_eager"] < 1e-4
    # the width reaches SegNet / FCN-8s and the SegNet inside segnet_roughness, not ENet
    parameters = {r["model"]: r["params"] for r in timing["records"]}
    assert parameters["segnet"] == sum(p.numel() for p in build_model("segnet", 6, width=0.125).parameters())
    assert parameters["enet"] == sum(p.numel() for p in build_model("enet", 6).parameters())
    assert parameters["segnet"] < parameters["segnet_roughness"]
    table = capsys.readouterr().out
    assert "ms median" in table and "segnet_roughness" in table


@pytest.mark.parametrize(("key", "value"), [("runs", 0), ("warmup", -1), ("models", ["segnet", "unet"]),
                                            ("paths", ["eager", "compiled"]), ("sizes", [[32, 0]]),
                                            ("sizes", [32, 64]), ("width", 0), ("threads", 0)])
def test_a_bad_setting_is_a_config_error_naming_its_key(benchmark_params, tmp_path, key, value):
    benchmark_params["benchmark"][key] = value
    with pytest.raises(ConfigError, match=rf"^config key benchmark\.{key}\b"):
        benchmark(as_params(benchmark_params), tmp_path / "timing.json")
    assert not (tmp_path / "timing.json").exists()


@pytest.mark.skipif(torch.cuda.is_available(), reason="the machine has a GPU")
def test_cuda_without_a_gpu_is_a_config_error(benchmark_params, tmp_path):
    benchmark_params["benchmark"]["device"] = "cuda"
    with pytest.raises(ConfigError, match=r"^config key benchmark\.device: cuda was asked for"):
        benchmark(as_params(benchmark_params), tmp_path / "timing.json")
    with pytest.raises(ValueError, match="unknown device"):
        select_device("tpu")


def test_the_script_still_writes_its_records(tmp_path):
    output = tmp_path / "inference.json"
    result = subprocess.run([sys.executable, "-m", "benchmarks.inference", "--models", "enet",
                             "--sizes", "32x64", "--paths", "eager,folded", "--runs", "2", "--warmup", "1",
                             "--threads", "1", "--out", str(output)], cwd=REPOSITORY, capture_output=True, text=True,
                            timeout=120, check=False)
    assert result.returncode == 0, result.stderr
    records = json.loads(output.read_text())
    assert records[0]["model"] == "reference" and {"gemm_gflops_per_s", "conv3x3_gflops_per_s"} <= set(records[0])
    assert [(r["model"], r["size"], r["path"]) for r in records[1:]] == [("enet", "32x64", "eager"),
                                                                         ("enet", "32x64", "folded")]
    keys = {"model", "size", "path", "ms_median", "ms_min", "ms_max", "fps", "gflops", "params", "threads",
            "device", "torch"}
    # every path but eager also records its agreement with eager and its speed-up over it
    assert set(records[1]) == keys
    assert set(records[2]) == keys | {"max_abs_diff_vs_eager", "label_agreement_vs_eager", "speedup_vs_eager"}
    assert records[2]["label_agreement_vs_eager"] == 1.0
    assert records[2]["max_abs_diff_vs_eager"] < 1e-4
    assert records[1]["threads"] == 1


def test_every_path_a_plain_run_times_has_one_way_to_build_it():
    """prepare() builds a path from one of three families; a name in none of them would be 'unknown'."""
    families = (inference.TIMED_PATHS, inference.COMPILED_PATHS, inference.ONNX_PATHS)
    assert sorted(inference.PATHS) == sorted(path for family in families for path in family)
    assert len(set(inference.PATHS)) == len(inference.PATHS)


PEER_FILE = """
from torch import nn


class ENet(nn.Module):                       # the public ENets are built as ENet(num_classes)
    def __init__(self, num_classes):
        super().__init__()
        self.layers = nn.Sequential(nn.Conv2d(3, 8, 3, padding=1), nn.BatchNorm2d(8), nn.ReLU(),
                                    nn.Conv2d(8, num_classes, 1))

    def forward(self, x):
        return self.layers(x)
"""


def test_a_reference_network_is_timed_in_the_same_rounds(tmp_path):
    peer = tmp_path / "enet.py"
    peer.write_text(PEER_FILE)
    arguments = ["--models", "enet", "--sizes", "32x64", "--paths", "eager,folded", "--runs", "2", "--warmup", "1",
                 "--threads", "1"]
    records = inference.main([*arguments, "--reference", "public-enet", str(peer),
                              "--out", str(tmp_path / "inference.json")])
    assert [(r["model"], r.get("path")) for r in records] == [("reference", None), ("enet", "eager"),
                                                              ("enet", "folded"), ("public-enet", "eager")]
    peer_record = records[3]
    assert peer_record["reference_file"] == str(peer) and peer_record["timed_with"] == "enet"
    assert peer_record["params"] == 3 * 8 * 9 + 8 + 2 * 8 + 8 * 6 + 6 and peer_record["ms_median"] > 0
    assert all(record["speedup_vs_reference"] > 0 for record in records[1:3])
    (tmp_path / "broken.py").write_text("import not_a_module\n")
    for spec, message in ((str(tmp_path / "missing.py"), "no such file"),
                          (str(tmp_path / "broken.py"), "importing it failed (ModuleNotFoundError"),
                          (f"{peer}:SegNet", "defines no torch.nn.Module class SegNet")):
        with pytest.raises(SystemExit, match=re.escape(message)):
            inference.main([*arguments, "--reference", "peer", spec, "--out", str(tmp_path / "x.json")])
    assert not (tmp_path / "x.json").exists()


def test_the_onnxruntime_paths_are_timed_and_compared_and_a_failing_path_is_skipped(tmp_path, monkeypatch):
    pytest.importorskip("onnxruntime")
    output = tmp_path / "inference.json"
    original = inference.prepare

    def prepare(base, path, *args, **kwargs):
        if path == "folded_channels_last":
            raise RuntimeError("no channels-last kernels here")
        return original(base, path, *args, **kwargs)

    monkeypatch.setattr(inference, "prepare", prepare)
    records = inference.main(["--models", "enet", "--sizes", "32x64", "--paths",
                           "eager,onnxruntime,onnxruntime_int8,folded_channels_last", "--runs", "2", "--warmup", "1",
                           "--threads", "1", "--out", str(output)])
    assert json.loads(output.read_text()) == json.loads(json.dumps(records))
    by_path = {r["path"]: r for r in records[1:]}
    assert list(by_path) == ["eager", "onnxruntime", "onnxruntime_int8", "folded_channels_last"]
    for path in ("onnxruntime", "onnxruntime_int8"):
        record = by_path[path]
        assert record["ms_min"] <= record["ms_median"] <= record["ms_max"] and record["fps"] > 0
        assert record["max_abs_diff_vs_eager"] >= 0 and record["threads"] == 1
    assert by_path["onnxruntime"]["max_abs_diff_vs_eager"] < 1e-3
    assert "python -m benchmarks.quantization" in by_path["onnxruntime_int8"]["accuracy"]
    skipped = by_path["folded_channels_last"]
    assert skipped["skipped"] == "RuntimeError: no channels-last kernels here"
    assert not {"ms_median", "ms_min", "ms_max", "fps", "max_abs_diff_vs_eager"} & set(skipped)
    assert {"model", "size", "gflops", "threads", "device", "torch"} <= set(skipped)


def test_compiled_winograd_is_skipped_for_a_network_without_a_wide_convolution(tmp_path):
    arguments = ["--models", "enet", "--sizes", "32x64", "--paths", "eager,compiled_winograd", "--runs", "1",
                 "--warmup", "0", "--threads", "1", "--out", str(tmp_path / "inference.json")]
    records = inference.main(arguments)
    assert [record.get("path") for record in records] == [None, "eager", "compiled_winograd"]
    assert records[2]["skipped"].startswith("ValueError: no convolution wide enough for Winograd")


def test_a_compile_past_its_deadline_raises():
    import time

    with pytest.raises(inference.CompileTimeout), inference.deadline(0.05):
        time.sleep(1)
    with inference.deadline(5):
        pass  # no alarm left behind
    time.sleep(0.01)


def test_the_operators_script_splits_a_pass_into_operators(tmp_path):
    output = tmp_path / "operators.json"
    records = operators.main(["--models", "enet", "--sizes", "32x64", "--paths", "eager,folded", "--runs", "1",
                              "--top", "3", "--threads", "1", "--out", str(output)])
    assert json.loads(output.read_text()) == json.loads(json.dumps(records))
    assert [(r["model"], r["size"], r["path"]) for r in records] == [("enet", "32x64", "eager"),
                                                                     ("enet", "32x64", "folded")]
    for record in records:
        table = record["operators"]
        times = [o["ms"] for o in table]
        assert len(table) == 3 and times == sorted(times, reverse=True)
        assert all(0 < o["share"] <= 1 and o["calls"] >= 1 for o in table)
        assert 0 < record["convolution_ms"] <= record["self_cpu_ms"] and 0 < record["convolution_share"] <= 1
    with pytest.raises(SystemExit, match="unknown path 'fast'"):
        operators.main(["--paths", "fast", "--out", str(output)])
