"""The PyTorch datasets over build_terrain's and build_roughness's files, on tiny datasets written
here in exactly that on-disk format."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from src.core.errors import DataError
from src.data.augmentation import AugmentationSettings
from src.data.datasets import RoughnessDataset, TerrainSegmentationDataset, load_class_weights

HEIGHT, WIDTH, PATCH = 8, 16, 10
STRONG = AugmentationSettings(flip_probability=0.5, photometric_probability=0.5)


def write_terrain(root: Path, split: str = "train", count: int = 6, seed: int = 0) -> dict[str, tuple]:
    """`root/<split>/{images,labels}/<name>.png` as build_terrain writes them; returns name -> (rgb, labels)."""
    rng = np.random.default_rng(seed)
    samples = {}
    for kind in ("images", "labels"):
        (root / split / kind).mkdir(parents=True, exist_ok=True)
    for i in range(count):
        name = f"ade20k_{i:04d}"
        image = rng.integers(0, 256, (HEIGHT, WIDTH, 3), dtype=np.uint8)
        labels = rng.integers(0, 7, (HEIGHT, WIDTH), dtype=np.uint8)
        cv2.imwrite(str(root / split / "images" / f"{name}.png"), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
        cv2.imwrite(str(root / split / "labels" / f"{name}.png"), labels)
        samples[name] = (image, labels)
    return samples


def write_roughness(root: Path, split: str = "train", count: int = 7, seed: int = 0) -> dict[str, dict]:
    """`root/<split>/<name>.npz` as build_roughness writes them; returns name -> arrays."""
    rng = np.random.default_rng(seed)
    (root / split).mkdir(parents=True, exist_ok=True)
    samples = {}
    for i in range(count):
        valid = rng.random((PATCH, PATCH)) > 0.2
        sample = {"image": rng.integers(0, 256, (PATCH, PATCH, 3), dtype=np.uint8),
                  "roughness": np.where(valid, rng.random((PATCH, PATCH)) * 3.7, 0).astype(np.float32),
                  "valid": valid, "class_index": np.int64(i % 19 + 1)}
        name = f"Asphalt_400_{i}"
        np.savez(root / split / f"{name}.npz", **sample)
        samples[name] = sample
    return samples


def batches(dataset, workers: int, batch_size: int = 3) -> list[list[torch.Tensor]]:
    loader = DataLoader(dataset, batch_size=batch_size, shuffle=False, num_workers=workers)
    return [list(batch) for batch in loader]


def assert_same(first, second) -> None:
    assert len(first) == len(second)
    for a, b in zip(first, second, strict=True):
        for x, y in zip(a, b, strict=True):
            assert torch.equal(x, y)


def test_terrain_without_augmentation_gives_the_stored_pixels(tmp_path):
    samples = write_terrain(tmp_path)
    dataset = TerrainSegmentationDataset(tmp_path, "train")
    assert len(dataset) == 6 and dataset.names == sorted(samples)
    for i, name in enumerate(dataset.names):
        image, labels = dataset[i]
        assert image.dtype == torch.float32 and image.shape == (3, HEIGHT, WIDTH)
        assert labels.dtype == torch.int64 and labels.shape == (HEIGHT, WIDTH)
        assert 0.0 <= image.min() and image.max() <= 1.0
        stored_image, stored_labels = samples[name]
        np.testing.assert_array_equal((image * 255).round().byte().permute(1, 2, 0).numpy(), stored_image)
        np.testing.assert_array_equal(labels.numpy(), stored_labels)
    assert torch.equal(dataset[-1][1], dataset[5][1])
    with pytest.raises(IndexError):
        dataset[6]


def test_terrain_augmentation_is_seeded_per_epoch_and_keeps_image_and_labels_aligned(tmp_path):
    write_terrain(tmp_path)
    one, two = (TerrainSegmentationDataset(tmp_path, "train", STRONG, seed=4) for _ in range(2))
    epoch0 = [one[i] for i in range(len(one))]
    assert_same(epoch0, [two[i] for i in reversed(range(len(two)))][::-1])   # order does not matter
    one.set_epoch(1)
    epoch1 = [one[i] for i in range(len(one))]
    assert any(not torch.equal(a[0], b[0]) for a, b in zip(epoch0, epoch1, strict=True))
    one.set_epoch(0)
    assert_same(epoch0, [one[i] for i in range(len(one))])
    other_seed = TerrainSegmentationDataset(tmp_path, "train", STRONG, seed=5)
    assert any(not torch.equal(a[0], other_seed[i][0]) for i, a in enumerate(epoch0))

    flips = TerrainSegmentationDataset(tmp_path, "train", AugmentationSettings(photometric_probability=0.0), seed=4)
    plain = TerrainSegmentationDataset(tmp_path, "train")
    for epoch in range(4):
        flips.set_epoch(epoch)
        for i in range(len(flips)):
            (image, labels), (image0, labels0) = flips[i], plain[i]
            # the only transforms are flips, the same for image and labels
            matches = [(torch.equal(image, image0.flip(d)) and torch.equal(labels, labels0.flip([a - 1 for a in d])))
                       for d in ([], [2], [1], [1, 2])]
            assert any(matches)
    assert flips[0][0].dtype == torch.float32 and flips[0][1].dtype == torch.int64


def test_terrain_dataloader_batches_do_not_depend_on_workers(tmp_path):
    write_terrain(tmp_path, count=7)
    dataset = TerrainSegmentationDataset(tmp_path, "train", STRONG, seed=1)
    dataset.set_epoch(3)
    serial = batches(dataset, 0)
    assert [b[0].shape for b in serial] == [(3, 3, HEIGHT, WIDTH)] * 2 + [(1, 3, HEIGHT, WIDTH)]
    assert_same(serial, batches(dataset, 2))


def test_roughness_items_and_augmentation(tmp_path):
    samples = write_roughness(tmp_path)
    plain = RoughnessDataset(tmp_path, "train")
    assert len(plain) == 7 and plain.names == sorted(samples)
    assert plain.class_indices.tolist() == [int(samples[n]["class_index"]) for n in plain.names]
    for i, name in enumerate(plain.names):
        image, roughness, valid = plain[i]
        assert image.dtype == torch.float32 and image.shape == (3, PATCH, PATCH)
        assert roughness.dtype == torch.float32 and roughness.shape == (PATCH, PATCH)
        assert valid.dtype == torch.bool and valid.shape == (PATCH, PATCH)
        np.testing.assert_array_equal((image * 255).round().byte().permute(1, 2, 0).numpy(), samples[name]["image"])
        np.testing.assert_array_equal(roughness.numpy(), samples[name]["roughness"])
        np.testing.assert_array_equal(valid.numpy(), samples[name]["valid"])

    augmented = RoughnessDataset(tmp_path, "train", STRONG, seed=2)
    again = RoughnessDataset(tmp_path, "train", STRONG, seed=2)
    changed = 0
    for epoch in range(3):
        augmented.set_epoch(epoch)
        again.set_epoch(epoch)
        for i in range(len(augmented)):
            image, roughness, valid = augmented[i]
            assert all(torch.equal(x, y) for x, y in zip((image, roughness, valid), again[i], strict=True))
            assert 0.0 <= image.min() and image.max() <= 1.0
            _, roughness0, valid0 = plain[i]
            # flips move roughness and valid together; their values are never changed
            dims = [d for d in ([], [1], [0], [0, 1]) if torch.equal(valid, valid0.flip(d))]
            assert any(torch.equal(roughness, roughness0.flip(d)) for d in dims)
            assert torch.all(roughness[~valid] == 0)
            changed += not torch.equal(image, plain[i][0])
    assert changed > 0
    assert_same(batches(augmented, 0, 25), batches(augmented, 2, 25))


def test_unreadable_png_names_the_file(tmp_path):
    write_terrain(tmp_path)
    broken = tmp_path / "train" / "labels" / "ade20k_0002.png"
    broken.write_bytes(broken.read_bytes()[:30])
    with pytest.raises(DataError, match="ade20k_0002.png") as error:
        TerrainSegmentationDataset(tmp_path, "train")
    assert error.value.path == str(broken)


def test_bad_terrain_folders_are_data_errors(tmp_path):
    with pytest.raises(DataError, match="no samples"):
        TerrainSegmentationDataset(tmp_path, "train")            # no folder at all
    (tmp_path / "train" / "images").mkdir(parents=True)
    (tmp_path / "train" / "labels").mkdir()
    with pytest.raises(DataError, match="no samples") as error:
        TerrainSegmentationDataset(tmp_path, "train")            # empty folders
    assert error.value.path == str(tmp_path / "train")
    write_terrain(tmp_path, count=3)
    (tmp_path / "train" / "labels" / "ade20k_0001.png").unlink()
    with pytest.raises(DataError, match="ade20k_0001") as error:
        TerrainSegmentationDataset(tmp_path, "train")
    assert error.value.path == str(tmp_path / "train")
    write_terrain(tmp_path, count=3)
    cv2.imwrite(str(tmp_path / "train" / "labels" / "ade20k_0000.png"), np.full((HEIGHT, WIDTH), 9, np.uint8))
    with pytest.raises(DataError, match=r"ade20k_0000.png: label value 9"):
        TerrainSegmentationDataset(tmp_path, "train")
    write_terrain(tmp_path, count=3)
    cv2.imwrite(str(tmp_path / "train" / "labels" / "ade20k_0000.png"), np.zeros((HEIGHT, WIDTH + 1), np.uint8))
    with pytest.raises(DataError, match="ade20k_0000.png"):
        TerrainSegmentationDataset(tmp_path, "train")


def test_bad_roughness_files_are_data_errors(tmp_path):
    with pytest.raises(DataError, match="no samples"):
        RoughnessDataset(tmp_path, "val")
    samples = write_roughness(tmp_path, count=3)
    name = sorted(samples)[1]
    (tmp_path / "train" / f"{name}.npz").write_bytes(b"not a zip")
    with pytest.raises(DataError, match=f"{name}.npz"):
        RoughnessDataset(tmp_path, "train")
    sample = dict(samples[name])
    del sample["valid"]
    np.savez(tmp_path / "train" / f"{name}.npz", **sample)
    with pytest.raises(DataError, match="missing array"):
        RoughnessDataset(tmp_path, "train")
    np.savez(tmp_path / "train" / f"{name}.npz", **{**samples[name], "roughness": samples[name]["roughness"][:5]})
    with pytest.raises(DataError, match=f"{name}.npz: roughness must be"):
        RoughnessDataset(tmp_path, "train")


def test_class_weights_in_label_order(tmp_path):
    stats = tmp_path / "stats.json"
    weights = {"grass": 6.0, "metal": 4.0, "road_sidewalk": 5.0, "sand": 1.0, "stone": 3.0, "wood": 2.0}
    stats.write_text(json.dumps({"class_weights": weights, "pixel_counts": {}}))
    loaded = load_class_weights(stats)
    assert loaded.dtype == torch.float32 and loaded.tolist() == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    with pytest.raises(DataError, match="stats.json"):
        load_class_weights(tmp_path / "missing" / "stats.json")
    for text, problem in (("{", "not valid JSON"), ("[]", "class_weights"),
                          (json.dumps({"class_weights": {"sand": 1.0}}), "lacks wood"),
                          (json.dumps({"class_weights": {**weights, "metal": "x"}}), "metal")):
        stats.write_text(text)
        with pytest.raises(DataError, match=problem) as error:
            load_class_weights(stats)
        assert error.value.path == str(stats)
