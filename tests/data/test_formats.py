"""The synthesized raw data is in the public formats, and the loaders read them (docs/data.md)."""

from __future__ import annotations

import io
import pickle
import time
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
import scipy.io

from src.core.errors import DataError
from src.data import ade20k, geomat, opensurfaces
from src.data.build_roughness import ground_truth
from src.data.images import read_color_image, read_label_png, write_jpeg, write_png
from src.data.synthetic.ade20k_writer import GROUND, OBJECTS, TOP, write_ade20k
from src.data.synthetic.geomat_writer import write_geomat
from src.data.synthetic.opensurfaces_writer import labels_without_photo, write_opensurfaces
from tests.helpers import tree_digest


def test_ade20k_sceneparsing_layout(raw_root, smoke_params):
    root = raw_root / "ade20k" / "ADEChallengeData2016"
    config = smoke_params["synthesize"]["ade20k"]
    assert len(list((root / "images" / "training").glob("ADE_train_*.jpg"))) == config["train_images"]
    assert len(list((root / "images" / "validation").glob("ADE_val_*.jpg"))) == config["val_images"]
    assert (root / "images" / "training" / "ADE_train_00000001.jpg").exists()
    names = ade20k.read_object_info(root / "objectInfo150.txt")
    assert (names[47], names[35], names[7], names[12], names[10], names[53], names[14]) == (
        "sand", "rock, stone", "road, route", "sidewalk, pavement", "grass", "path", "earth, ground")
    samples, problems = ade20k.list_sceneparsing(root)
    assert problems == [] and len(samples) == config["train_images"] + config["val_images"]
    allowed = {0, *GROUND, *TOP, *OBJECTS}
    for sample in samples:
        image = read_color_image(sample.image_path)
        annotation = ade20k.read_sceneparsing_annotation(sample.annotation_path, image.shape[:2])
        assert annotation.dtype == np.uint8 and set(np.unique(annotation)) <= allowed


def test_object_info_parser_strips_stray_spaces(raw_root):
    text = (raw_root / "ade20k" / "ADEChallengeData2016" / "objectInfo150.txt").read_text()
    assert "\n22 \t" in text          # like the public file
    assert ade20k.read_object_info(raw_root / "ade20k" / "ADEChallengeData2016" / "objectInfo150.txt")[22] == "water"


def test_opensurfaces_labels_are_rendered_at_the_label_height(raw_root, smoke_params):
    root = raw_root / "opensurfaces"
    substances = opensurfaces.read_substances(root)
    assert (substances[22], substances[34], substances[43], substances[44], substances[45]) == (
        "Metal", "Stone", "Wood", "Wood - natural color", "Wood - painted")
    samples, problems = opensurfaces.list_photos(root)
    photos = smoke_params["synthesize"]["opensurfaces"]["photos"]
    assert len(samples) == photos     # and the labels whose photo failed to download:
    assert [problem.problem for problem in problems] == ["label PNG without a photo"] * labels_without_photo(photos)
    label_height = smoke_params["synthesize"]["opensurfaces"]["label_height"]
    for sample in samples:
        photo = read_color_image(sample.image_path)
        label = read_label_png(sample.annotation_path, channels=3)
        assert label.shape[0] == label_height != photo.shape[0]
        resized = opensurfaces.read_substance_labels(sample.annotation_path, photo.shape[:2], substances)
        assert resized.shape == photo.shape[:2]
        assert set(np.unique(resized)) <= set(substances) | {0}


@pytest.mark.parametrize("orientation", [3, 6, 2], ids=["rotated-180", "rotated-90", "mirrored"])
def test_an_exif_oriented_photo_is_read_on_the_grid_its_label_was_drawn_on(raw_copy, orientation):
    """OpenSurfaces' photos keep their EXIF; the labels are drawn on the stored pixels. OpenCV would
    turn the photo (a 90-degree one then fails the aspect check; 180 or mirrored is mislabelled)."""
    root = raw_copy / "opensurfaces"
    sample = opensurfaces.list_photos(root)[0][0]
    stored = read_color_image(sample.image_path)
    stored[:] = 128
    stored[: stored.shape[0] // 4, : stored.shape[1] // 4] = (250, 10, 10)   # red top-left: which way it is read
    write_jpeg(sample.image_path, stored, quality=95, orientation=orientation)   # EXIF: show me turned
    photo = read_color_image(sample.image_path)
    assert photo.shape == stored.shape
    red = photo[..., 0] > 200
    assert red[2, 2] and not red[2, -3] and not red[-3, 2]
    labels = opensurfaces.read_substance_labels(sample.annotation_path, photo.shape[:2],
                                                opensurfaces.read_substances(root))
    assert labels.shape == photo.shape[:2]


def devkit_csv(names: dict[int, str], rename: dict[int, str] | None = None) -> str:
    """objectInfo150.csv as the SceneParsing devkit writes it: Idx,Ratio,Train,Val,Stuff,Name, a name's
    words joined by ';' (for ', ' and ' ' alike)."""
    rows = ["Idx,Ratio,Train,Val,Stuff,Name"]
    for index, name in sorted(names.items()):
        words = (rename or {}).get(index, name).replace(", ", ";").replace(" ", ";")
        rows.append(f"{index},0.0010,100,10,0,{words}")
    return "\n".join(rows) + "\n"


def test_the_devkit_csv_class_list_gives_the_names_of_the_release(raw_copy, build_terrain, tmp_path):
    root = raw_copy / "ade20k" / "ADEChallengeData2016"
    release = ade20k.read_object_info(root / "objectInfo150.txt")
    (root / "objectInfo150.txt").unlink()
    (root / "objectInfo150.csv").write_text(devkit_csv(release, {21: "auto, automobile, machine, motorcar"}))
    assert ade20k.object_info_file(root) == root / "objectInfo150.csv"
    names = ade20k.read_object_info(root / "objectInfo150.csv")
    assert names[45] == release[45] == "chest of drawers, chest, bureau, dresser"   # words, not ';'
    assert names[35] == "rock, stone" and names[21] == "auto, automobile, machine, motorcar"   # a copy's variant
    assert {k: v for k, v in names.items() if k != 21} == {k: v for k, v in release.items() if k != 21}
    assert build_terrain(raw_copy, tmp_path / "terrain")["images"]["train"] > 0   # the builder finds the CSV
    (root / "objectInfo150.csv").unlink()
    with pytest.raises(DataError, match="no class list \\(objectInfo150.txt or objectInfo150.csv\\)"):
        build_terrain(raw_copy, tmp_path / "again")


def test_geomat_patches_follow_the_format(raw_root, smoke_params):
    config = smoke_params["synthesize"]["geomat"]
    files = sorted((raw_root / "geomat").rglob("*.mat"))
    assert len(files) == len(geomat.CLASSES) * len(config["scales"]) * (
        config["train_per_class_and_scale"] + config["test_per_class_and_scale"])
    assert {geomat.patch_scale(path) for path in files} == set(config["scales"])
    fields = scipy.io.loadmat(files[0])
    assert fields["Depth"].shape == (100, 100) and fields["Image"].shape == (100, 100, 3)
    assert fields["Intrinsics"].shape == (3, 3) and fields["Extrinsics"].shape == (3, 4)
    valid = fields["Depth"][fields["Depth"] != 0]
    assert np.all(valid < 0), "GeoMat stores depth negative"
    patch = geomat.read_patch(files[0], depth_sign=-1.0)
    assert np.all(patch.depth[patch.depth != 0] > 0) and 1 <= patch.class_index <= 19


def test_geomat_listing_keeps_the_study_scales_by_folder(raw_root):
    files, left_out = geomat.list_patches(raw_root / "geomat", [400, 800], {"train": "train", "val": "test"})
    assert all(geomat.patch_scale(p) in (400, 800) for paths in files.values() for p in paths)
    assert all("Train" in p.parts for p in files["train"]) and all("Test" in p.parts for p in files["val"])   # any case
    assert set(left_out) == {"scale 100 not kept", "scale 200 not kept"}


SPLITS = ("train", "val")


def test_the_per_class_archive_layout_reads_like_the_split_first_one(raw_copy, raw_root, smoke_settings, tmp_path):
    """GeoMat ships per-class archives (<Class>/Train/..., as the synthesizer writes it): the split
    folder is any folder of the path, in any case, the scale may be a folder's name, and two patches
    of one output name are a counted skip, not a stop."""
    from src.data.build_roughness import build_roughness_dataset

    settings = smoke_settings.roughness
    per_class = build_roughness_dataset(str(raw_root / "geomat"), settings, tmp_path / "per-class")
    root = raw_copy / "geomat"
    for path in sorted(root.glob("*/*/*.mat")):            # <Class>/<Split>/ -> <split>/<Class>/
        class_name, split = path.parts[-3], path.parts[-2]
        target = root / split.lower() / class_name / path.name
        if "_400x400_" in path.name and split == "Train" and class_name == "Asphalt":
            target = target.parent / "400x400" / path.name.replace("_400x400_", "_")   # the scale in a folder
        target.parent.mkdir(parents=True, exist_ok=True)
        path.rename(target)
    first = next(path for path in sorted(root.glob("*/*/*.mat")) if "_800x800_" in path.name)   # <split>/<Class>/
    split, class_name, file_name = first.relative_to(root).parts
    twin = root / class_name / split.capitalize() / file_name     # the per-class place: the same output name
    twin.parent.mkdir(parents=True, exist_ok=True)
    twin.write_bytes(first.read_bytes())
    split_first = build_roughness_dataset(str(root), settings, tmp_path / "split-first")
    assert split_first["splits"]["train"]["patches"] == per_class["splits"]["train"]["patches"]
    assert split_first["splits"]["val"]["patches"] == per_class["splits"]["val"]["patches"]
    assert split_first["skipped"]["total"] == per_class["skipped"]["total"] + 1
    assert split_first["skipped"]["by_reason"]["output name taken"] == 1
    assert "already gave the output name" in split_first["skipped"]["files"][-1]["detail"]
    names = {split: sorted(p.name for p in (tmp_path / "split-first" / split).glob("*.npz")) for split in SPLITS}
    assert names["val"] == sorted(p.name for p in (tmp_path / "per-class" / "val").glob("*.npz"))
    assert all("_" in name and not name.startswith(("Train", "Test", "train", "test")) for name in names["train"])


def test_patch_scale_from_file_name():
    assert geomat.patch_scale("Asphalt_012_400x400_003.mat") == 400
    assert geomat.patch_scale("Wood_1_800x800.mat") == 800
    assert geomat.patch_scale("Wood_400x800.mat") is None
    assert geomat.patch_scale(Path("Wood") / "800x800" / "Wood_1.mat") == 800     # a folder that names it


@pytest.mark.parametrize("writer, section", [(write_ade20k, "ade20k"), (write_opensurfaces, "opensurfaces"),
                                             (write_geomat, "geomat")])
def test_synthesis_is_deterministic(tmp_path, smoke_settings, monkeypatch, writer, section):
    """Same seed, same bytes, whatever the clock says (MAT headers carry a date); another seed differs."""
    config = getattr(smoke_settings.synthesize, section)
    if section == "geomat":
        config = replace(config, scales=[400])
    writer(tmp_path / "a", config, 3)
    monkeypatch.setattr(time, "asctime", lambda *args: "Thu Jan  1 00:00:00 1970")
    writer(tmp_path / "b", config, 3)
    writer(tmp_path / "c", config, 4)
    assert tree_digest(tmp_path / "a") == tree_digest(tmp_path / "b") != tree_digest(tmp_path / "c")


def mean_ground_truth(path, smoke_settings) -> float:
    """A patch's mean ground-truth roughness (cm), with the camera its file describes."""
    arrays = ground_truth(path, smoke_settings.roughness).arrays
    return float(arrays["roughness"][arrays["valid"]].mean())


def test_synthetic_roughness_follows_the_height_field(raw_root, smoke_settings):
    """The ground truth of build_roughness must rise with the rendered height-field amplitude."""
    import json

    amplitudes = json.loads((raw_root / "geomat" / "synthesis.json").read_text())["height_std_cm"]
    pairs = []
    for relative, amplitude in amplitudes.items():
        if "_400x400_" in relative:
            pairs.append((amplitude, mean_ground_truth(raw_root / "geomat" / relative, smoke_settings)))
    amplitude, roughness = np.array(pairs).T
    rank = lambda values: np.argsort(np.argsort(values))  # noqa: E731
    assert np.corrcoef(rank(amplitude), rank(roughness))[0, 1] > 0.8


def test_synthetic_roughness_shows_in_the_image(raw_root, smoke_settings):
    """The roughness branch can only learn what the image shows: across patches, the image's fine
    detail (mean |Laplacian| of the grey image) must rise with the mean ground-truth roughness."""
    import json

    amplitudes = json.loads((raw_root / "geomat" / "synthesis.json").read_text())["height_std_cm"]
    pairs = []
    for relative in amplitudes:
        if "_400x400_" in relative or "_800x800_" in relative:
            patch = geomat.read_patch(raw_root / "geomat" / relative)
            grey = cv2.cvtColor(patch.image, cv2.COLOR_RGB2GRAY).astype(np.float32)
            detail = np.abs(cv2.Laplacian(grey, cv2.CV_32F)).mean()
            pairs.append((detail, mean_ground_truth(raw_root / "geomat" / relative, smoke_settings)))
    detail, roughness = np.log(np.array(pairs)).T
    assert np.corrcoef(detail, roughness)[0, 1] > 0.75


def _full_release(root, index: str = "mat", protocol: int = 4, scenes=((300, 7), (53, 10)),
                  also_grass: int | None = None):
    """A small ADE20K full release: each scene (top class value, bottom class value) one image; by
    default 'thing 300' over 'thing 7', and 'path' over 'grass'. `also_grass`: a second value the
    index names 'grass' (the full release names some classes at several values)."""
    folder = root / "images" / "training" / "u" / "urban"
    folder.mkdir(parents=True)
    names = [f"thing {i}" for i in range(1, 301)]
    for value, name in ((53, "path"), (10, "grass"), (47, "sand"), (35, "rock, stone"), (7, "road, route"),
                        (12, "sidewalk, pavement")):
        names[value - 1] = name                          # every class the mapping file names
    if also_grass:
        names[also_grass - 1] = "grass"
    for number, (top, bottom) in enumerate(scenes, start=1):
        seg = np.zeros((4, 6, 3), np.uint8)
        for rows, value in ((slice(0, 2), top), (slice(2, 4), bottom)):
            seg[rows, :, 0], seg[rows, :, 1] = (value // 256) * 10, value % 256
        cv2.imwrite(str(folder / f"ADE_train_{number:08d}.jpg"), np.zeros((4, 6, 3), np.uint8))
        write_png(folder / f"ADE_train_{number:08d}_seg.png", seg)
    if index == "mat":
        buffer = io.BytesIO()
        scipy.io.savemat(buffer, {"index": {"objectnames": np.array(names, dtype=object)}})
        (root / "index_ade20k.mat").write_bytes(buffer.getvalue())
    else:
        payload = {"objectnames": names, "filename": np.array(["ADE_train_00000001.jpg"]), "wordnet": np.arange(3)}
        (root / "index_ade20k.pkl").write_bytes(pickle.dumps(payload, protocol=protocol))
    return root


def test_full_release_segmentation_decoding(tmp_path):
    """Full ADE20K: class = R/10 * 256 + G, named by the index's objectnames (j -> names[j-1])."""
    root = _full_release(tmp_path / "ADE20K_2016_07_26")
    samples, problems = ade20k.list_full_release(root)
    object_names = ade20k.read_full_object_names(root)
    mask = ade20k.read_full_annotation(samples[0].annotation_path, (4, 6), len(object_names))
    assert problems == [] and len(object_names) == 300
    assert mask[0, 0] == 300 and object_names[mask[0, 0] - 1] == "thing 300"
    assert mask[3, 0] == 7 and object_names[6] == "road, route"


@pytest.mark.parametrize("protocol", [2, 4, 5])
def test_full_release_pickle_index_loads_without_running_code(tmp_path, protocol):
    root = _full_release(tmp_path / "ADE20K_2021_17_01", index="pkl", protocol=protocol)
    assert ade20k.read_full_object_names(root)[52] == "path"


def test_pickle_index_that_would_run_code_is_refused(tmp_path):
    class Exploit:
        def __reduce__(self):
            return (print, ("this must never run",))

    root = tmp_path / "ADE20K_2021_17_01"
    root.mkdir()
    (root / "index_ade20k.pkl").write_bytes(pickle.dumps({"objectnames": [Exploit()]}))
    with pytest.raises(DataError, match=r"index_ade20k.pkl: the restricted unpickler refused it \(refusing"):
        ade20k.read_full_object_names(root)


def test_a_class_name_at_several_values_of_the_full_release_maps_every_value(tmp_path, raw_root, build_terrain):
    root = _full_release(tmp_path / "ADE20K_2021_17_01", scenes=((290, 10),), also_grass=290)
    out = tmp_path / "terrain"
    stats = build_terrain(raw_root, out, layout="full", ade_root=root, min_terrain_fraction=0.0, height=8, width=12)
    labels = cv2.imread(str(next(out.rglob("labels/ade20k_ADE_train_00000001.png"))), cv2.IMREAD_UNCHANGED)
    assert (labels == 5).all()                             # both values of 'grass' are grass
    assert stats["mapped_names_at_several_values"] == {"ade20k": {"grass": [10, 290]}, "opensurfaces": {}}


@pytest.mark.parametrize("path_class, label", [("unlabelled", 6), ("sand", 0), ("road_sidewalk", 4)])
def test_full_release_through_the_terrain_builder(tmp_path, raw_root, build_terrain, path_class, label):
    root = _full_release(tmp_path / "ADE20K_2021_17_01", index="pkl")
    out = tmp_path / "terrain"
    stats = build_terrain(raw_root, out, layout="full", ade_root=root, path_class=path_class,
                          min_terrain_fraction=0.0, height=8, width=12)
    assert stats["images_by_source"]["ade20k"] == {"found": 2, "kept": 2}
    written = next(out.rglob("labels/ade20k_ADE_train_00000002.png"))
    labels = cv2.imread(str(written), cv2.IMREAD_UNCHANGED)
    assert labels[0, 0] == label and labels[-1, 0] == 5    # path on top, grass below
