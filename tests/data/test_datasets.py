"""The built datasets: what build_terrain and build_roughness write, checked against the files."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import scipy.io

from src.data.build_roughness import build_roughness_dataset, ground_truth
from src.data.geomat import read_patch
from src.data.labels import TERRAIN_LABELS, map_ade150
from src.data.roughness import roughness_map
from src.data.weights import median_frequency_weights
from tests.helpers import tree_digest

REPOSITORY = Path(__file__).resolve().parents[2]


@pytest.fixture
def terrain(raw_root, build_terrain, tmp_path):
    out = tmp_path / "terrain"
    return out, build_terrain(raw_root, out)


def test_terrain_files_have_the_profile_size_and_table_d1_labels(terrain, smoke_params):
    out, stats = terrain
    height, width = smoke_params["terrain"]["height"], smoke_params["terrain"]["width"]
    for split in ("train", "val"):
        images = sorted(p.name for p in (out / split / "images").iterdir())
        assert images == sorted(p.name for p in (out / split / "labels").iterdir())
        assert len(images) == stats["images"][split] > 0
        for name in images:
            image = cv2.imread(str(out / split / "images" / name), cv2.IMREAD_UNCHANGED)
            labels = cv2.imread(str(out / split / "labels" / name), cv2.IMREAD_UNCHANGED)
            assert image.shape == (height, width, 3) and labels.shape == (height, width)
            assert labels.max() <= 6


def test_terrain_stats_match_the_written_labels(terrain):
    out, stats = terrain
    for split in ("train", "val"):
        counts = np.zeros(len(TERRAIN_LABELS), np.int64)
        for path in (out / split / "labels").iterdir():
            counts += np.bincount(cv2.imread(str(path), cv2.IMREAD_UNCHANGED).ravel(), minlength=7)
        assert [stats["pixel_counts"][split][name] for name in TERRAIN_LABELS] == counts.tolist()
    train = [stats["pixel_counts"]["train"][name] for name in TERRAIN_LABELS[:6]]
    np.testing.assert_allclose([stats["class_weights"][name] for name in TERRAIN_LABELS[:6]],
                               median_frequency_weights(train))


def test_terrain_split_is_65_35_per_source_and_indexed(terrain, smoke_params):
    out, stats = terrain
    rows = {split: list(csv.DictReader((out / split / "index.csv").open())) for split in ("train", "val")}
    for source, counts in stats["images_by_source"].items():
        in_train = sum(row["sample"].startswith(source) for row in rows["train"])
        assert in_train == round(smoke_params["terrain"]["train_fraction"] * counts["kept"])
    assert all(Path(row["source_file"]).exists() for split in rows.values() for row in split)
    found = sum(c["found"] for c in stats["images_by_source"].values())   # pairs; unpaired files besides
    unpaired = stats["skipped"]["by_reason"].get("unpaired file", 0)
    assert stats["images"]["train"] + stats["images"]["val"] + stats["skipped"]["total"] == found + unpaired


def test_terrain_build_is_deterministic_and_seeded(raw_root, build_terrain, tmp_path, terrain):
    build_terrain(raw_root, tmp_path / "again")
    assert tree_digest(tmp_path / "again") == tree_digest(terrain[0])
    build_terrain(raw_root, tmp_path / "other_seed", seed=1)
    assert tree_digest(tmp_path / "other_seed") != tree_digest(terrain[0])


def test_terrain_threshold_counts_what_it_filters(raw_root, build_terrain, tmp_path):
    """The count of 'too little terrain' equals an independent count over the ADE annotations."""
    threshold = 0.5
    expected = 0
    for path in sorted((raw_root / "ade20k" / "ADEChallengeData2016" / "annotations").rglob("*.png")):
        labels = map_ade150(cv2.imread(str(path), cv2.IMREAD_UNCHANGED))
        expected += np.mean(labels < 6) < threshold
    stats = build_terrain(raw_root, tmp_path / "terrain", min_terrain_fraction=threshold)
    ade_filtered = [item for item in stats["skipped"]["files"]
                    if item["reason"] == "too little terrain" and "ADE_" in item["file"]]
    assert len(ade_filtered) == expected > 0


def test_resized_labels_only_hold_values_of_the_source(terrain, raw_root):
    out, _ = terrain
    for name in ("ADE_train_00000001", "ADE_train_00000002"):
        written = next((out / split / "labels" / f"ade20k_{name}.png" for split in ("train", "val")
                        if (out / split / "labels" / f"ade20k_{name}.png").exists()), None)
        if written is None:
            continue
        source = raw_root / "ade20k" / "ADEChallengeData2016" / "annotations" / "training" / f"{name}.png"
        original = set(np.unique(map_ade150(cv2.imread(str(source), cv2.IMREAD_UNCHANGED))).tolist())
        assert set(np.unique(cv2.imread(str(written), cv2.IMREAD_UNCHANGED)).tolist()) <= original


def test_paths_with_spaces_and_non_ascii_characters(raw_root, build_terrain, tmp_path):
    import shutil

    raw = tmp_path / "räw dätä"
    shutil.copytree(raw_root, raw)
    stats = build_terrain(raw, tmp_path / "tërrain out")
    assert stats["images"]["train"] > 0 and stats["skipped"]["by_reason"].get("unreadable or invalid file") is None


@pytest.fixture(scope="module")
def roughness(raw_root, smoke_settings, tmp_path_factory):
    out = tmp_path_factory.mktemp("roughness") / "roughness"
    return out, build_roughness_dataset(str(raw_root / "geomat"), smoke_settings.roughness, out)


def test_roughness_samples_are_cm_maps_with_a_validity_mask(roughness, raw_root, smoke_settings):
    out, stats = roughness
    for split in ("train", "val"):
        files = sorted((out / split).glob("*.npz"))
        assert len(files) == stats["splits"][split]["patches"] == 19 * 2
        with np.load(files[0], allow_pickle=False) as sample:
            assert sample["image"].shape == (100, 100, 3) and sample["image"].dtype == np.uint8
            assert sample["roughness"].dtype == np.float32 and sample["valid"].dtype == bool
            assert np.all(sample["roughness"][~sample["valid"]] == 0) and np.all(sample["roughness"] >= 0)
    # cm = 100 x the depth's metres, the depth made positive (a patch whose file holds its own camera)
    photo_cameras = json.loads((raw_root / "geomat" / "synthesis.json").read_text())["photo_cameras"]
    patch_file = next(path for path in sorted((raw_root / "geomat").rglob("Train/*_800x800_*.mat"))
                      if path.relative_to(raw_root / "geomat").as_posix() not in photo_cameras)
    patch = read_patch(patch_file, depth_sign=-1.0)
    sample = ground_truth(patch_file, smoke_settings.roughness).arrays
    expected = roughness_map(patch.depth, patch.intrinsics) * 100.0
    np.testing.assert_allclose(sample["roughness"][sample["valid"]], expected[np.isfinite(expected)], rtol=1e-6)


def test_roughness_stats_histogram_counts_every_valid_pixel(roughness):
    _, stats = roughness
    for split in stats["splits"].values():
        histogram = split["histogram"]
        assert sum(histogram["counts"]) + histogram["above_max"] == split["valid_pixels"]
        assert len(histogram["edges_cm"]) == len(histogram["counts"]) + 1
        assert 0 <= split["min_cm"] <= split["percentiles_cm"]["50"] <= split["max_cm"]
    assert stats["left_out"] == {"scale 100 not kept": 19 * 2, "scale 200 not kept": 19 * 2}  # 19 classes x 2 splits


def test_larger_patch_is_resized_with_its_intrinsics(tmp_path, smoke_settings):
    """A 200x200 crop of a plane is resized to 100x100; the plane stays a plane (roughness 0)."""
    size, focal = 200, 400.0
    v, u = np.mgrid[0:size, 0:size].astype(float)
    depth = 2.0 / (1.0 - 0.2 * (u - 99.5) / focal)          # a tilted plane seen by the camera
    buffer = io.BytesIO()
    scipy.io.savemat(buffer, {"Class": np.array([[1.0]]), "Depth": -depth,
                              "Image": np.zeros((size, size, 3), np.uint8),
                              "Intrinsics": np.array([[focal, 0, 99.5], [0, focal, 99.5], [0, 0, 1]]),
                              "Extrinsics": np.zeros((3, 4))})
    path = tmp_path / "Asphalt_001_400x400_000.mat"
    path.write_bytes(buffer.getvalue())
    sample = ground_truth(path, smoke_settings.roughness).arrays
    assert sample["roughness"].shape == (100, 100) and sample["valid"].all()
    assert sample["roughness"].max() < 1e-6
