"""The pretraining source tasks (src/data/source_tasks.py): the release's own labels, renumbered to the
classes present, without the terrain val split's photos, resized as the camera split's."""

from __future__ import annotations

import csv
import shutil

import cv2
import numpy as np
import pytest

from src.core.config import as_settings
from src.core.config.data import DataSettings
from src.core.errors import DataError
from src.data import ade20k, opensurfaces
from src.data.images import read_color_image
from src.data.source_tasks import present_classes, read_source_task, terrain_val_photos


def _data(smoke_params: dict, raw) -> DataSettings:
    return as_settings(DataSettings, {**smoke_params["data"],
                                      "ade20k_root": str(raw / "ade20k" / "ADEChallengeData2016"),
                                      "opensurfaces_root": str(raw / "opensurfaces")}, "data")


def _val_index(path, photos) -> object:
    with path.open("w", newline="") as handle:
        csv.writer(handle).writerows([("sample", "source_file"), *((f"s{i}", str(p)) for i, p in enumerate(photos))])
    return path


def test_present_classes_renumbers_in_order_and_keeps_unlabelled_last():
    labels = np.array([[5, 2, 5], [7, 2, 7]], np.uint16)           # 7 = unlabelled of 7 classes
    classes, renumbered = present_classes([f"c{i}" for i in range(7)], labels)
    assert classes == ["c2", "c5"]
    assert renumbered.tolist() == [[1, 0, 1], [2, 0, 2]]


@pytest.mark.parametrize("task", ["scenes", "materials"])
def test_the_terrain_val_photos_are_left_out_and_counted(raw_root, smoke_params, tmp_path, task):
    data = _data(smoke_params, raw_root)
    everything = read_source_task(task, data, _val_index(tmp_path / "none.csv", []), (64, 32))
    held = sorted((raw_root / ("ade20k" if task == "scenes" else "opensurfaces")).rglob("*.jpg"))[:3]
    task_set = read_source_task(task, data, _val_index(tmp_path / "val.csv", held), (64, 32))
    assert task_set.held_out == 3 and len(task_set.names) == len(everything.names) - 3
    assert not {path.stem for path in held} & set(task_set.names)
    assert task_set.images.shape == (len(task_set.names), 32, 64, 3) and task_set.images.dtype == np.uint8
    assert task_set.labels.shape == task_set.images.shape[:3]
    assert task_set.labels.max() <= task_set.unlabelled


def test_scenes_labels_are_the_annotation_minus_one_at_the_terrain_size(raw_root, smoke_params, tmp_path):
    data = _data(smoke_params, raw_root)
    task = read_source_task("scenes", data, _val_index(tmp_path / "none.csv", []), (64, 32))
    sample = ade20k.list_sceneparsing(data.ade20k_root)[0][0]
    image = read_color_image(sample.image_path)
    annotation = ade20k.read_sceneparsing_annotation(sample.annotation_path, image.shape[:2])
    expected = cv2.resize(annotation, (64, 32), interpolation=cv2.INTER_NEAREST_EXACT)
    names = ade20k.read_object_info(ade20k.object_info_file(data.ade20k_root))
    got = task.labels[task.names.index(sample.sample_id)]
    as_names = np.array([*task.classes, "unlabelled"])[got]
    assert (as_names == np.array(["unlabelled", *names.values()])[expected]).all()


def test_materials_classes_are_the_substances_present(raw_root, smoke_params, tmp_path):
    data = _data(smoke_params, raw_root)
    task = read_source_task("materials", data, _val_index(tmp_path / "none.csv", []), (64, 32))
    substances = opensurfaces.read_substances(data.opensurfaces_root)
    assert set(task.classes) <= set(substances.values())
    assert sorted(np.unique(task.labels[task.labels < task.unlabelled]).tolist()) == list(range(len(task.classes)))


def test_a_val_index_without_its_column_names_the_file(tmp_path):
    index = tmp_path / "index.csv"
    index.write_text("sample,path\na,b.jpg\n")
    with pytest.raises(DataError, match="index.csv.*source_file"):
        terrain_val_photos(index)


def test_an_unknown_task_is_refused(raw_root, smoke_params, tmp_path):
    with pytest.raises(DataError, match="unknown source task"):
        read_source_task("streets", _data(smoke_params, raw_root), tmp_path / "x.csv", (64, 32))


def test_a_photo_without_its_annotation_is_left_out_and_counted(raw_root, smoke_params, tmp_path):
    shutil.copytree(raw_root / "opensurfaces", tmp_path / "opensurfaces")
    data = _data(smoke_params, tmp_path)
    before = read_source_task("materials", data, _val_index(tmp_path / "none.csv", []), (64, 32))
    label = sorted((tmp_path / "opensurfaces" / "photos-labels").glob("*.png"))[0]
    label.unlink()
    task = read_source_task("materials", data, _val_index(tmp_path / "none.csv", []), (64, 32))
    assert task.unpaired == before.unpaired + 1 and label.stem in before.names and label.stem not in task.names
