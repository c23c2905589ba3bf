"""`python -m benchmarks.scaling`: the releases scaled by a factor, the stages run one process each in
a folder of their own, the log-log slope and the memory spread of its summary. Shapes and known
analytic cases only, never times."""

from __future__ import annotations

import json

import pytest
import yaml

from benchmarks import scaling
from src.core.outputs import read_output
from src.params import compose_params
from src.report.hand_run_files import ScalingBenchmark


@pytest.fixture(scope="module")
def default_params() -> dict:
    return yaml.safe_load(compose_params(["profile=default"]))


def test_a_factor_multiplies_every_image_and_patch_count_and_the_selection(default_params):
    scaled = yaml.safe_load(compose_params(["profile=default", *scaling.scaled_overrides(default_params, 4)]))
    before, after = default_params["synthesize"], scaled["synthesize"]
    for release, key in (("ade20k", "train_images"), ("ade20k", "val_images"), ("opensurfaces", "photos"),
                         ("geomat", "train_per_class_and_scale"), ("geomat", "test_per_class_and_scale")):
        assert after[release][key] == 4 * before[release][key]
    assert scaled["terrain"]["selection"]["images"] == 4 * default_params["terrain"]["selection"]["images"]
    assert after["ade20k"]["height"] == before["ade20k"]["height"]             # the sizes stay
    assert scaled["segmentation_training"]["epochs"] == scaled["roughness_training"]["epochs"] == 1
    assert scaled["segmentation_training"]["pretrained"] == {"segnet": None, "enet": None}


@pytest.mark.parametrize(("power", "expected"), [(1.0, 1.0), (2.0, 2.0), (0.0, 0.0)])
def test_the_slope_of_a_power_law_is_its_exponent(power, expected):
    factors = [1, 4, 16]
    assert scaling.log_log_slope(factors, [3.0 * f ** power for f in factors]) == pytest.approx(expected, abs=1e-3)


def test_one_factor_has_no_slope():
    assert scaling.log_log_slope([4, 4], [1.0, 2.0]) is None


def test_the_summary_gives_each_stage_its_slope_and_memory_spread():
    records = [{"run": "scaled", "factor": f, "stage": "build_terrain", "seconds": 2.0 * f, "peak_rss_mib": m,
                "worker_peak_rss_mib": w, "summary": ""} for f, m, w in ((1, 100.0, 0.0), (4, 110.0, 90.0),
                                                                         (16, 125.0, 91.0))]
    records.append({"run": "study", "factor": 1, "stage": "build_terrain", "seconds": 50.0, "peak_rss_mib": 900.0,
                    "worker_peak_rss_mib": 95.0, "summary": ""})
    (row,) = scaling.summarise(records)
    assert row["factors"] == [1, 4, 16] and row["time_slope"] == pytest.approx(1.0)
    assert row["memory_spread"] == 1.25                                     # the study-size run is not a factor
    assert row["worker_peak_rss_mib"] == [0.0, 90.0, 91.0]


@pytest.mark.parametrize("stage", scaling.STAGES)
def test_each_stage_command_is_python_that_names_its_stage_function(stage, default_params):
    command = scaling.stage_command(stage, default_params)
    compile(command, stage, "exec")
    module = stage.partition("@")[0]
    assert f"from stages.{module} import " in command and "peak_rss_kib=" in command


def test_a_run_writes_a_record_per_stage_and_factor(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("TSRE_WORKERS", "2")                 # the data stages on workers, whose memory is recorded
    out = tmp_path / "scaling.json"
    report = scaling.main(["--profile", "smoke", "--factors", "1,2", "--stages", "synthesize,build_roughness",
                           "--out", str(out)])
    assert read_output(tmp_path, out.name, ScalingBenchmark) == json.loads(out.read_text())
    assert [(r["factor"], r["stage"]) for r in report["records"]] == [
        (1, "synthesize"), (1, "build_roughness"), (2, "synthesize"), (2, "build_roughness")]
    assert all(r["seconds"] > 0 and r["peak_rss_mib"] > 0 for r in report["records"])
    assert report["workers"] == 2 and all(r["worker_peak_rss_mib"] > 0 for r in report["records"])
    patches = [r["summary"] for r in report["records"] if r["stage"] == "synthesize"]
    assert patches[0] != patches[1]                        # twice the patches at 2x
    assert [row["stage"] for row in report["summary"]] == ["synthesize", "build_roughness"]
    assert "build_roughness" in capsys.readouterr().out


def test_an_unknown_stage_is_refused_before_anything_runs(tmp_path):
    with pytest.raises(SystemExit):
        scaling.main(["--stages", "synthesize,train_everything", "--out", str(tmp_path / "x.json")])
    assert not (tmp_path / "x.json").exists()
