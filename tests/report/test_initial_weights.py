"""The report's initial weights: a stand-in of the pretrain stage is shown with the source task it learnt,
and the study's Fig. C.2 claim is judged on the stand-ins when its own files are not given."""

from __future__ import annotations

from types import SimpleNamespace

from src.report import thesis
from src.report.experiments import init_arm
from src.report.tables import init_pair, pretraining_cells

STAND_IN = "models/pretrained/scenes/segnet"
SUMMARY = {"task": "scenes", "num_classes": 16, "epoch": 19, "checkpoint_rule": "best_val", "val_mean_iou": 0.25,
           "val_pixel_accuracy": 0.5, "images": {"train": 190, "val": 34, "terrain_val_left_out": 72, "unpaired": 0}}


def test_a_stand_in_names_its_source_task_and_score_with_their_file():
    inputs = SimpleNamespace(pretraining={STAND_IN: SUMMARY})
    task, mean_iou, accuracy = pretraining_cells(inputs, {"file": f"{STAND_IN}/model.pt"})
    assert task.text.startswith("scenes (16 classes; 190 train + 34 val photos, 72 of the terrain val split")
    assert task.note == f"{STAND_IN}/summary.json"
    assert (mean_iou.value, mean_iou.source, mean_iou.note) == (0.25, f"{STAND_IN}/summary.json#val_mean_iou",
                                                                "epoch 19 (best_val)")
    assert accuracy.value == 0.5


def test_a_users_file_or_none_has_no_source_task():
    inputs = SimpleNamespace(pretraining={STAND_IN: SUMMARY})
    for pretrained in (None, {"file": "segnet_cityscapes.pt"}):
        assert [cell.text for cell in pretraining_cells(inputs, pretrained)] == ["—", "—", "—"]


def test_the_study_s_files_are_judged_when_given_else_their_stand_ins():
    both = {"results": {"cityscapes": [], "sun_rgbd": [], "scenes": [], "materials": []}}
    stand_ins = {"results": {"scenes": [], "materials": []}}
    assert [init_arm(both, name) for name in ("cityscapes", "sun_rgbd")] == ["cityscapes", "sun_rgbd"]
    assert [init_arm(stand_ins, name) for name in ("cityscapes", "sun_rgbd")] == [
        thesis.INIT_STAND_INS["cityscapes"], thesis.INIT_STAND_INS["sun_rgbd"]] == ["scenes", "materials"]


def test_fig_c2_compares_the_study_s_pair_or_its_stand_ins_whatever_the_order_trained():
    stand_ins = {"trained": ["materials", "scenes", "extra"], "results": {"materials": [], "scenes": [], "extra": []}}
    assert init_pair(stand_ins) == ("scenes", "materials")
    one_given = {"trained": ["cityscapes", "scenes", "materials"],
                 "results": {"cityscapes": [], "scenes": [], "materials": []}}
    assert init_pair(one_given) == ("cityscapes", "materials")
    others = {"trained": ["a", "b"], "results": {"a": [], "b": []}}
    assert init_pair(others) == ("a", "b")
