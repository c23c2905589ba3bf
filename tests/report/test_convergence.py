"""The report's convergence targets: each row reads its number from the file a stage (or the seed sweep)
wrote, and says met or not against the target; a target nothing measured says so."""

from __future__ import annotations

from types import SimpleNamespace

import pandas as pd

from src.report.convergence import REFERENCE_ARM, SEED_SWEEP, convergence_table
from src.report.inputs import Sweep

ROUGHNESS = {"baseline": {"rmse": 0.2}, "selected": "sgd-berhu", "models": {"sgd-berhu": {"rmse": 0.15}}}


def sweep(name: str, summary: pd.DataFrame, folder: str = "experiments", swept=("seed",)) -> Sweep:
    return Sweep(name, f"{folder}/{name}/results.csv", None, pd.DataFrame(), swept, summary, {},
                 f"{folder}/{name}/summary.csv")


def inputs_with(experiments=(), sweeps=(), range_ratio=0.6) -> SimpleNamespace:
    return SimpleNamespace(roughness=ROUGHNESS,
                           roughness_summaries={"sgd-berhu": {"val_range_ratio": range_ratio}},
                           experiments=list(experiments), sweeps=list(sweeps))


def rows_by_target(table) -> dict[str, list]:
    return {row[0].text: row for row in table.rows}


def test_the_branch_is_judged_as_a_share_of_the_mean_baseline_and_by_its_range():
    rows = rows_by_target(convergence_table(inputs_with(range_ratio=0.4)))
    share = next(row for text, row in rows.items() if "of the mean baseline" in text)
    assert share[1].value == 0.15 / 0.2 and share[3].text == "yes"
    ratio = next(row for text, row in rows.items() if "range ratio" in text)
    assert (ratio[1].value, ratio[3].text) == (0.4, "no")
    assert ratio[1].source == "models/rough/sgd-berhu/summary.json#val_range_ratio"


def test_the_lowest_reference_arm_of_the_segmentation_experiments_decides():
    high = sweep("networks", pd.DataFrame({"model": ["segnet", "enet"], "seeds": [5, 5], "failed": [0, 0],
                                           "reference": [True, False], "val_mean_iou_mean": [0.5, 0.3]}),
                 swept=("model", "seed"))
    low = sweep("segmentation_lr", pd.DataFrame({"lr": ["1e-2", "1e-3"], "seeds": [5, 5], "failed": [0, 0],
                                                 "reference": [False, True],
                                                 "val_mean_iou_mean": [0.6, REFERENCE_ARM - 0.01]}),
                swept=("lr", "seed"))
    branch = sweep("skip", pd.DataFrame({"seeds": [5], "failed": [0], "reference": [True],
                                         "val_mean_iou_mean": [float("nan")]}))
    row = next(row for text, row in rows_by_target(convergence_table(inputs_with([high, low, branch]))).items()
               if "reference arm" in text)
    assert row[1].value == REFERENCE_ARM - 0.01
    assert row[1].source == "experiments/segmentation_lr/summary.csv#lr=1e-3:val_mean_iou_mean"
    assert row[2].text == "segmentation_lr's reference (lr=1e-3), the lowest of 2 experiments" and row[3].text == "no"


def test_the_seed_spread_comes_from_the_seed_sweep_or_is_not_measured():
    summary = pd.DataFrame({"model": ["segnet", "enet"], "seeds": [5, 5], "failed": [0, 0], "reference": [True, False],
                            "val_mean_iou_mean": [0.78, 0.80], "val_mean_iou_std": [0.015, 0.03]})
    rows = convergence_table(inputs_with(sweeps=[sweep(SEED_SWEEP, summary, "reports/sweeps", ("model", "seed"))])).rows
    segnet, enet = rows[0], rows[1]
    assert (segnet[1].value, segnet[3].text) == (0.015, "yes")
    assert segnet[1].source == f"reports/sweeps/{SEED_SWEEP}/summary.csv#model=segnet:val_mean_iou_std"
    assert (enet[1].value, enet[3].text) == (0.03, "no")
    unmeasured = convergence_table(inputs_with()).rows
    assert [row[1].text for row in unmeasured[:2]] == ["not measured in this run"] * 2
    one_seed = summary.assign(seeds=[1, 1], val_mean_iou_std=[float("nan")] * 2)
    seed_sweep = sweep(SEED_SWEEP, one_seed, "reports/sweeps", ("model", "seed"))
    rows = convergence_table(inputs_with(sweeps=[seed_sweep])).rows
    assert [row[1].text for row in rows[:2]] == ["no spread: fewer than two seeds"] * 2


def test_a_branch_the_run_did_not_train_is_said_to_be_absent():
    inputs = inputs_with()
    inputs.roughness = {**ROUGHNESS, "models": {}}
    rows = [row for row in convergence_table(inputs).rows if "deployed branch" in row[0].text]
    assert [row[1].text for row in rows] == ["not in this run"]
