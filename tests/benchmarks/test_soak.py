"""benchmarks.soak: the real command line in a child process, its memory sampled by frame; the
schema and the growth arithmetic, never the memory a machine happens to use."""

from __future__ import annotations

import json

import pytest

from benchmarks import soak


def test_the_slope_is_the_least_squares_line_per_thousand_frames():
    assert soak.slope_per_thousand([(100, 50.0), (200, 50.5), (300, 51.0)]) == pytest.approx(5.0)
    assert soak.slope_per_thousand([(100, 50.0)]) == 0.0


def test_a_short_soak_samples_the_child_and_writes_its_record(tmp_path, capsys):
    out = tmp_path / "soak.json"
    result = soak.main(["--network", "enet", "--backend", "pytorch", "--frames", "12", "--warmup-frames", "4",
                        "--sample-every", "4", "--frame", "48x96", "--size", "32x64", "--threads", "1",
                        "--out", str(out)])
    assert json.loads(out.read_text()) == json.loads(json.dumps(result))
    assert result["frames"] == 12 and [frame for frame, _ in result["rss_mb"]] == [4, 8, 12]
    assert result["rss_after_warmup_mb"] == result["rss_mb"][0][1] > 10
    assert result["growth_mb"] == pytest.approx(result["rss_last_mb"] - result["rss_after_warmup_mb"], abs=0.01)
    assert result["within_target"] == (result["growth_mb"] <= 5.0)
    assert "soak: 12 frames" in capsys.readouterr().out


def test_a_bad_model_or_setting_is_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit):
        soak.main(["--model", str(tmp_path / "missing.pt"), "--out", str(tmp_path / "soak.json")])
    assert capsys.readouterr().err.strip() == f"error: benchmarks.soak: {tmp_path / 'missing.pt'}: no such model file"
    with pytest.raises(SystemExit, match="--warmup-frames"):
        soak.main(["--frames", "10", "--warmup-frames", "10"])
    assert not (tmp_path / "soak.json").exists()
