"""Reuse of finished trainings (src/train/reuse.py): a training of the same fingerprint is a copy of
the kept one, byte for byte what training again writes; any change of settings, seed, initial
network or data trains again, and TSRE_REUSE=0 always trains."""

from __future__ import annotations

import copy
import hashlib
from pathlib import Path

import pytest

from src.core.config import as_params
from src.train import jobs
from src.train.reuse import TRAINING_FILES


@pytest.fixture
def params(smoke_params) -> dict:
    params = copy.deepcopy(smoke_params)
    params["segmentation_training"]["epochs"] = 1
    params["roughness_training"]["epochs"] = 1
    return params


def digests(folder: Path) -> dict[str, str]:
    return {name: hashlib.sha256((folder / name).read_bytes()).hexdigest() for name in TRAINING_FILES}


def no_training(*_args, **_kwargs):
    raise AssertionError("trained although a finished training of the same fingerprint was kept")


def segmentation(params: dict, smoke_data: Path, out: Path, cache: Path) -> dict:
    return jobs.segmentation_job("segnet", as_params(params), smoke_data / "terrain", out,
                                 out.parent / f"{out.name}.pt", progress=False, cache=cache)


def test_a_segmentation_training_of_the_same_fingerprint_is_a_copy_of_the_kept_one(smoke_data, params, tmp_path,
                                                                                  monkeypatch, capsys):
    first = segmentation(params, smoke_data, tmp_path / "first", tmp_path / "cache")
    fresh = segmentation(params, smoke_data, tmp_path / "fresh", tmp_path / "other-cache")     # trained again
    assert digests(tmp_path / "fresh") == digests(tmp_path / "first")                    # deterministic
    monkeypatch.setattr(jobs, "SegmentationTask", no_training)
    reused = jobs.segmentation_job("segnet", as_params(params), smoke_data / "terrain", tmp_path / "reused",
                                   tmp_path / "r.pt", progress=True, cache=tmp_path / "cache")
    assert digests(tmp_path / "reused") == digests(tmp_path / "first")
    assert reused["val_mean_iou"] == first["val_mean_iou"] == fresh["val_mean_iou"]
    assert "segnet: reused the finished training" in capsys.readouterr().out


@pytest.mark.parametrize("change", [
    lambda p: p.update(seed=1),
    lambda p: p["segmentation_training"].update(learning_rate=0.5),
    lambda p: p["models"]["segnet"].update(width=0.25),
])
def test_another_setting_trains_again(smoke_data, params, tmp_path, monkeypatch, change):
    segmentation(params, smoke_data, tmp_path / "first", tmp_path / "cache")
    monkeypatch.setattr(jobs, "SegmentationTask", no_training)
    change(params)
    with pytest.raises(AssertionError, match="trained although"):
        segmentation(params, smoke_data, tmp_path / "second", tmp_path / "cache")


def test_reuse_switched_off_neither_reuses_nor_keeps(smoke_data, params, tmp_path, monkeypatch):
    segmentation(params, smoke_data, tmp_path / "first", tmp_path / "cache")
    monkeypatch.setenv("TSRE_REUSE", "0")
    segmentation(params, smoke_data, tmp_path / "off", tmp_path / "off-cache")
    assert not (tmp_path / "off-cache").exists()
    monkeypatch.setattr(jobs, "SegmentationTask", no_training)
    with pytest.raises(AssertionError, match="trained although"):
        segmentation(params, smoke_data, tmp_path / "second", tmp_path / "cache")


def test_a_roughness_training_is_reused_only_on_the_same_segmentation_weights(smoke_data, params, tmp_path,
                                                                              monkeypatch):
    cache = tmp_path / "cache"
    segmentation(params, smoke_data, tmp_path / "seg", cache)
    other = copy.deepcopy(params)
    other["seed"] = 3
    segmentation(other, smoke_data, tmp_path / "other-seg", cache)

    def roughness(weights: Path, out: str) -> tuple[dict, dict]:
        return jobs.roughness_job("sgd", "berhu", as_params(params), smoke_data / "roughness", weights, tmp_path / out,
                                  tmp_path / f"{out}.pt", progress=False, cache=cache)

    first, baseline = roughness(tmp_path / "seg" / "model.pt", "rough")
    monkeypatch.setattr(jobs, "RoughnessTask", no_training)
    again, again_baseline = roughness(tmp_path / "seg" / "model.pt", "rough-again")
    assert digests(tmp_path / "rough-again") == digests(tmp_path / "rough")
    assert again["val_rmse"] == first["val_rmse"] and again_baseline == baseline
    with pytest.raises(AssertionError, match="trained although"):
        roughness(tmp_path / "other-seg" / "model.pt", "rough-other")


def test_the_first_kept_training_stays_while_another_job_would_keep_the_same(tmp_path):
    """Parallel sweep jobs that trained the same network both keep it: the second must not replace the
    folder the first kept (a third job may be copying from it), and leaves no staging behind."""
    from src.train.reuse import TRAINING_FILES, keep_training, kept_training

    first, second, cache = tmp_path / "first", tmp_path / "second", tmp_path / "runs"
    for folder, text in ((first, "first"), (second, "second")):
        folder.mkdir()
        for name in TRAINING_FILES:
            (folder / name).write_text(text)
    keep_training("key", first, cache)
    inode = (cache / "key").stat().st_ino
    keep_training("key", second, cache)
    assert kept_training("key", cache) == cache / "key" and (cache / "key").stat().st_ino == inode
    assert all((cache / "key" / name).read_text() == "first" for name in TRAINING_FILES)
    assert sorted(path.name for path in cache.iterdir()) == ["key"]
