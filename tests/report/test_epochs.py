"""Every score of a training the report shows names the epoch it is of: the epoch the training's
checkpoint rule kept (summary.json), of how many, by which rule, at which learning-rate schedule;
the curves star that epoch, the experiments name their points' rule, and the study-settings table
lists lr_schedule and checkpoint_rule. The fixture's SegNet and sgd-berhu keep their second epoch
of 3 (best_val), the others their last."""

from __future__ import annotations

import json

import pandas as pd
import pytest
import yaml

from src.params import compose_params
from tests.report.test_report import parse, render, write_report_inputs

SEGMENTATION_BEST = "the best val epoch (checkpoint_rule: best_val, highest val mean IoU)"
ROUGHNESS_BEST = "the best val epoch (checkpoint_rule: best_val, lowest val RMSE)"
CONSTANT = "lr_schedule: constant"


@pytest.fixture(scope="module")
def html(tmp_path_factory) -> str:
    """The report of the fixture inputs, rendered once."""
    root = tmp_path_factory.mktemp("epochs") / "repo"
    write_report_inputs(root)
    return render(root)


def test_fig_2_and_table_b3_name_the_epoch_each_network_kept(html):
    tables = parse(html).tables
    notes = {row[0]["value_text"]: row[0]["text"][len(row[0]["value_text"]):] for row in tables["figure-2"]
             if row[1]["value_text"] == "mean IoU"}
    assert notes == {"SegNet": f"weights of epoch 2 of 3, {SEGMENTATION_BEST}, {CONSTANT}",
                     "ENet": f"weights of epoch 3 of 3, {SEGMENTATION_BEST}, {CONSTANT}"}
    assert html.count("Stage evaluate scores the weights each training kept (models/seg/&lt;network&gt;/summary.json): "
                      f"SegNet: epoch 2 of 3, {SEGMENTATION_BEST}, {CONSTANT}; ENet: epoch 3 of 3") == 2   # B.3 too
    assert "last epoch" not in html
    assert "Stale training" not in html


def test_table_b4_names_the_epoch_each_branch_kept(html):
    rows = parse(html).tables["table-b4"]
    kept = {(row[0]["value_text"], row[1]["value_text"]): row[-1]["value_text"] for row in rows}
    assert kept[("SGD", "berHu")] == f"epoch 2 of 3, {ROUGHNESS_BEST}, {CONSTANT}"
    assert kept[("Adam", "Euclidean")] == f"epoch 3 of 3, {ROUGHNESS_BEST}, {CONSTANT}"
    assert kept[("mean baseline", "predict 0.1243 cm")] == "— (not trained)"
    assert "weights scored: the epoch kept" in html


def test_fig_c2_scores_the_kept_epoch_beside_the_best(html):
    parsed = parse(html)
    for row in parsed.tables["figure-c2"]:
        assert row[4]["title"] == f"epoch 2 of 3, {SEGMENTATION_BEST}, {CONSTANT}"
    assert "mean IoU, kept epoch" in html and "class-average accuracy, kept epoch" in html
    assert "each at the epoch its checkpoint rule kept" in html


def test_the_curves_star_the_kept_epoch_and_say_by_which_rule(html):
    assert ("Star: the epoch whose weights the training kept and the tables score (SegNet 2, ENet 3): "
            f"{SEGMENTATION_BEST}; lr_schedule: constant.") in html
    assert ("(adam-berhu 3, adam-euclidean 3, rmsprop-berhu 3, rmsprop-euclidean 3, sgd-berhu 2, sgd-euclidean 3): "
            f"{ROUGHNESS_BEST}; lr_schedule: constant.") in html


def test_the_star_sits_on_the_kept_epochs_point():
    from matplotlib.figure import Figure

    from src.report.figures import mark_kept_epoch

    axes = Figure().add_subplot()
    curve = pd.DataFrame({"epoch": [1, 2, 3], "val_mean_iou": [0.1, 0.3, 0.2]})
    mark_kept_epoch(axes, curve, "val_mean_iou", 2, "#123456")
    star = axes.lines[-1]
    assert star.get_marker() == "*" and list(star.get_xdata()) == [2] and list(star.get_ydata()) == [0.3]
    mark_kept_epoch(axes, curve, "val_mean_iou", 7, "#123456")      # an epoch the curve lacks: no star
    assert len(axes.lines) == 1


def test_the_experiments_name_their_points_rule_schedule_and_epochs(html):
    assert ("Each point&#39;s scores are those of the epoch its training kept, not necessarily the last one: "
            f"segmentation: {SEGMENTATION_BEST} of 4 epochs, lr_schedule: constant") in html
    assert f"roughness: {ROUGHNESS_BEST} of 2 epochs, lr_schedule: constant" in html      # smoke: 2 epochs
    assert "is scored at the epoch its training&#39;s checkpoint rule kept" in html        # the conclusions


def test_a_rule_the_jobs_set_is_the_one_named():
    from types import SimpleNamespace

    from src.core.config import as_params
    from src.report.epochs import sweep_epochs

    params = as_params(yaml.safe_load(compose_params(["profile=smoke"])))
    frame = pd.DataFrame({"overrides": ["segmentation_training.checkpoint_rule=last segmentation_training.epochs=5 "
                                        "model=segnet seed=0", "segmentation_training.checkpoint_rule=last "
                                        "segmentation_training.epochs=5 model=enet seed=0"]})
    summary = pd.DataFrame({"val_mean_iou_mean": [0.3, 0.4], "val_rmse_mean": [None, None]})
    sweep = SimpleNamespace(frame=frame, summary=summary)
    assert sweep_epochs(sweep, params) == (
        "Each point's scores are those of the epoch its training kept, not necessarily the last one: segmentation: "
        "the last epoch (checkpoint_rule: last) of 5 epochs, lr_schedule: constant (its jobs' overrides, else "
        "params.yaml).")


def test_a_training_older_than_params_checkpoint_rule_is_flagged(tmp_path):
    write_report_inputs(tmp_path)
    path = tmp_path / "models/seg/enet/summary.json"
    summary = json.loads(path.read_text())
    summary["checkpoint_rule"] = "last"
    path.write_text(json.dumps(summary))
    page = render(tmp_path)
    assert ("Stale training: params.yaml sets segmentation_training.checkpoint_rule = best_val, but "
            "models/seg/enet/summary.json kept the epoch by last") in page
    assert "the last epoch (checkpoint_rule: last)" in page


def test_the_study_settings_list_the_schedule_and_the_checkpoint_rule():
    from types import SimpleNamespace

    from src.core.config import as_params
    from src.report.study_settings import study_settings_table

    params = as_params(yaml.safe_load(compose_params(["profile=smoke", "roughness_training.lr_schedule=cosine",
                                                      "segmentation_training.checkpoint_rule=last"])))
    inputs = SimpleNamespace(params=params, experiments=[], sweeps=[])
    rows = {row[0].text: [cell.text for cell in row] for row in study_settings_table(inputs).rows}
    assert rows["segmentation_training.lr_schedule"][1:5] == ["fixed (lr_policy)", "constant", "constant",
                                                              "the study's"]
    assert rows["roughness_training.lr_schedule"][1:5] == ["fixed (lr_policy)", "constant", "cosine",
                                                           "ours, not the study's"]
    assert rows["roughness_training.lr_schedule"][7] == "—"          # no experiment compares the two
    for training, rule in (("segmentation_training", "last"), ("roughness_training", "best_val")):
        assert rows[f"{training}.checkpoint_rule"][1:5] == ["not stated", "—", rule, "ours (the study does not say)"]
