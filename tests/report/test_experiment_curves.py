"""The experiments' curves over the seeds (src/report/experiment_curves.py): from small hand-made
histories, each setting's band is the hand-computed mean and sample std per epoch, failed jobs are
left out, and the figure is drawn with a caption that says what ours shows."""

from __future__ import annotations

import base64

import numpy as np
import pandas as pd
import pytest

from src.report.experiment_curves import CURVE_FIGURES, curve_figure, seed_bands
from src.report.inputs import Sweep

# job -> (setting, seed, val_rmse per epoch); job 5 failed
JOBS = {0: ("true", 0, [0.30, 0.20, 0.10]), 1: ("true", 1, [0.34, 0.22, 0.16]), 2: ("true", 2, [0.32, 0.27, 0.13]),
        3: ("false", 0, [0.40, 0.38, 0.30]), 4: ("false", 1, [0.44, 0.36, 0.32]), 5: ("false", 2, [9.0, 9.0, 9.0])}


def sweep() -> Sweep:
    frame = pd.DataFrame({"job": list(JOBS), "roughness_branch.skip": [setting for setting, _, _ in JOBS.values()],
                          "seed": [seed for _, seed, _ in JOBS.values()],
                          "error": [None] * 5 + ["ValueError: boom"]})
    curves = pd.DataFrame([{"job": job, "part": "roughness", "epoch": epoch + 1, "train_loss": 1.0, "val_rmse": value}
                           for job, (_, _, values) in JOBS.items() for epoch, value in enumerate(values)])
    return Sweep("skip", "experiments/skip/results.csv", None, frame, ("roughness_branch.skip", "seed"),
                 info={"figure": "Fig. B.6", "stage": "experiment@skip"}, curves=curves,
                 curves_csv="experiments/skip/curves.csv")


def test_each_band_is_the_mean_and_sample_std_over_the_finished_seeds():
    bands = seed_bands(sweep(), "roughness", "val_rmse")
    assert list(bands) == ["true", "false"]                  # the jobs' order
    with_skip = np.array([JOBS[job][2] for job in (0, 1, 2)])
    without = np.array([JOBS[job][2] for job in (3, 4)])       # job 5 failed: left out
    for band, values in ((bands["true"], with_skip), (bands["false"], without)):
        assert band.epochs.tolist() == [1, 2, 3]
        np.testing.assert_allclose(band.mean, values.mean(axis=0))
        np.testing.assert_allclose(band.std, values.std(axis=0, ddof=1))
        assert band.seeds.tolist() == [len(values)] * 3
    assert bands["false"].std[2] == pytest.approx(np.sqrt(((0.30 - 0.31) ** 2 + (0.32 - 0.31) ** 2) / 1))


def test_one_seed_has_a_line_and_no_band():
    one = sweep()
    one.frame.loc[one.frame["job"] != 0, "error"] = "failed"
    (band,) = seed_bands(one, "roughness", "val_rmse").values()
    assert band.mean.tolist() == JOBS[0][2] and np.isnan(band.std).all()


def test_the_figure_is_a_png_with_the_thesis_and_our_last_epoch_in_its_caption():
    figure = curve_figure(sweep(), CURVE_FIGURES["skip"])
    assert figure.key == "seed-curves-skip" and figure.reference == "Fig. B.6"
    assert base64.b64decode(figure.data_uri.removeprefix("data:image/png;base64,"))[:4] == b"\x89PNG"
    assert "Fig. B.6" in figure.caption and "falls faster" in figure.caption
    assert "true 0.1300 ± 0.0300 (3 seeds); false 0.3100 ± 0.0141 (2 seeds)" in figure.caption
    assert "experiments/skip/curves.csv" in figure.source
