"""Quirks of the real releases that the loaders must meet, and that the synthesizer writes so the
default run meets them too (docs/data.md)."""

from __future__ import annotations

import io
import os
import pickle
from pathlib import Path

import cv2
import numpy as np
import pytest
import scipy.io

from src.core.config import as_settings
from src.core.config.data import SyntheticOpenSurfacesSettings
from src.core.errors import DataError
from src.data import ade20k, opensurfaces
from src.data.images import exif_orientation_segment, read_color_image, read_label_png, write_jpeg, write_png
from src.data.synthetic.opensurfaces_writer import labels_without_photo, write_opensurfaces

# --- ADE20K full release: a pickle index the restricted unpickler refuses -----------------------

REFUSED = f"{os.system.__module__}.system"      # how pickle names os.system ('posix' on Linux)


class _CallsOsSystem:
    """Pickles as a call of os.system. Only the restricted unpickler ever reads it, which refuses."""

    def __reduce__(self):
        return (os.system, ("echo this must never run",))


def _index_root(root: Path, mat_names: list[str] | None) -> tuple[Path, Path]:
    """A full-release root with a pickle index naming os.system and, with `mat_names`, an
    index_ade20k.mat (struct `index` with `objectnames`, as the 2016 release) beside it."""
    root.mkdir(parents=True)
    pkl, mat = root / "index_ade20k.pkl", root / "index_ade20k.mat"
    pkl.write_bytes(pickle.dumps({"objectnames": ["wall", _CallsOsSystem()]}))
    if mat_names is not None:
        buffer = io.BytesIO()
        scipy.io.savemat(buffer, {"index": {"objectnames": np.array(mat_names, dtype=object)}})
        mat.write_bytes(buffer.getvalue())
    return pkl, mat


def test_a_refused_pickle_index_gives_way_to_the_mat_beside_it(tmp_path, capsys):
    pkl, mat = _index_root(tmp_path / "ADE20K_2021_17_01", ["wall", "floor, flooring", "path"])
    assert ade20k.read_full_object_names(pkl.parent) == ["wall", "floor, flooring", "path"]
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and str(pkl) in lines[0] and str(mat) in lines[0] and REFUSED in lines[0]


def test_a_refused_pickle_index_without_a_mat_says_what_was_refused(tmp_path):
    pkl, _ = _index_root(tmp_path / "ADE20K_2021_17_01", None)
    with pytest.raises(DataError) as caught:
        ade20k.read_full_object_names(pkl.parent)
    message = str(caught.value)
    assert message.startswith(f"{pkl}: the restricted unpickler refused it (refusing to load {REFUSED}")
    assert message.endswith("an index_ade20k.mat beside it would be read instead") and "\n" not in message


# --- OpenSurfaces labels: B is the photo's scene on every pixel -------------------------------------

def test_synthesized_labels_carry_one_scene_id_on_every_pixel(raw_root):
    """The release fills a label with (0, 0, scene) before drawing its shapes (R, G, scene)."""
    unlabelled = 0
    for path in sorted((raw_root / "opensurfaces" / "photos-labels").glob("*.png")):
        label = read_label_png(path, channels=3)
        scenes = np.unique(label[..., 2])
        assert len(scenes) == 1 and scenes[0] > 0, path.name
        background = label[..., 0] == 0
        assert not label[background, 1].any(), path.name
        unlabelled += int(background.sum())
    assert unlabelled > 0                     # so the scene id does sit on unlabelled pixels


def test_the_scene_channel_does_not_label_a_pixel(tmp_path):
    label = np.zeros((16, 24, 3), np.uint8)
    label[..., 2] = 17                          # scene 17 everywhere
    label[:, :12, 0], label[:, :12, 1] = 22, 5  # Metal, some object, on the left half
    write_png(tmp_path / "1.png", label)
    substances = opensurfaces.read_substance_labels(tmp_path / "1.png", (32, 48), {22: "Metal"})
    assert (substances[:, :24] == 22).all() and (substances[:, 24:] == 0).all()


# --- OpenSurfaces photos: an EXIF orientation tag over the stored grid ----------------------------

def _marked(height: int = 24, width: int = 40) -> np.ndarray:
    image = np.full((height, width, 3), 128, np.uint8)
    image[:6, :6] = (250, 10, 10)               # red top-left: which way it is read
    return image


@pytest.mark.parametrize("orientation, turned", [(3, False), (6, True), (8, True)])
def test_write_jpeg_orientation_is_a_tag_opencv_applies_and_read_color_image_does_not(
        tmp_path, orientation, turned):
    image = _marked()
    write_jpeg(tmp_path / "plain.jpg", image)
    write_jpeg(tmp_path / "tagged.jpg", image, orientation=orientation)
    plain, tagged = (tmp_path / "plain.jpg").read_bytes(), (tmp_path / "tagged.jpg").read_bytes()
    assert tagged == plain[:2] + exif_orientation_segment(orientation) + plain[2:]   # pixels unchanged
    shown = cv2.imread(str(tmp_path / "tagged.jpg"))                                 # OpenCV's default
    assert shown.shape[:2] == ((40, 24) if turned else (24, 40))
    assert shown[..., 2][2, 2] < 200                                                 # red no longer top-left
    stored = read_color_image(tmp_path / "tagged.jpg")
    assert np.array_equal(stored, read_color_image(tmp_path / "plain.jpg")) and stored[2, 2, 0] > 200


@pytest.mark.parametrize("orientation", [0, 9])
def test_write_jpeg_refuses_an_orientation_exif_does_not_define(tmp_path, orientation):
    with pytest.raises(ValueError, match="EXIF orientation must be 1..8"):
        write_jpeg(tmp_path / "x.jpg", _marked(), orientation=orientation)


def _has_orientation_tag(path: Path) -> bool:
    data = path.read_bytes()
    return data[2:4] == b"\xff\xe1" and data[6:12] == b"Exif\x00\x00" and b"\x01\x12" in data[12:30]


def test_the_synthesized_root_has_an_exif_oriented_photo_on_its_label_grid(raw_root):
    root = raw_root / "opensurfaces"
    samples, _ = opensurfaces.list_photos(root)
    oriented = [sample for sample in samples if _has_orientation_tag(sample.image_path)]
    assert [sample.sample_id for sample in oriented] == ["100003"]   # every 8th photo from the 3rd; smoke has 6
    photo = read_color_image(oriented[0].image_path)
    labels = opensurfaces.read_substance_labels(oriented[0].annotation_path, photo.shape[:2],
                                                opensurfaces.read_substances(root))
    assert labels.shape == photo.shape[:2]


# --- OpenSurfaces: labels whose photo failed to download ------------------------------------------

@pytest.mark.parametrize("photos, missing", [(1, 0), (3, 0), (4, 1), (47, 1), (48, 2), (150, 6)])
def test_labels_without_photo_are_one_in_25_and_one_from_4_photos_up(photos, missing):
    assert labels_without_photo(photos) == missing


def test_write_opensurfaces_summary_counts_its_files(tmp_path):
    config = as_settings(SyntheticOpenSurfacesSettings, {"photos": 4, "height": [16, 16], "width": [16, 24],
                                                         "label_height": 16}, "synthesize.opensurfaces")
    summary = write_opensurfaces(tmp_path, config, seed=0)
    assert summary == {"photos": 4, "labels_without_photo": 1, "exif_oriented_photos": 1}
    assert len(list((tmp_path / "photos").glob("*.jpg"))) == 4
    assert len(list((tmp_path / "photos-labels").glob("*.png"))) == 5
    assert sum(_has_orientation_tag(path) for path in (tmp_path / "photos").glob("*.jpg")) == 1


def test_a_synthesized_root_counts_its_labels_without_photo(raw_root, build_terrain, tmp_path):
    root = raw_root / "opensurfaces"
    photos = {path.stem for path in (root / "photos").glob("*.jpg")}
    orphans = sorted(str(path) for path in (root / "photos-labels").glob("*.png") if path.stem not in photos)
    stats = build_terrain(raw_root, tmp_path / "terrain")
    unpaired = sorted(item["file"] for item in stats["skipped"]["files"] if item["reason"] == "unpaired file")
    assert unpaired == orphans and len(orphans) > 0
    assert stats["skipped"]["by_reason"]["unpaired file"] == len(orphans)
