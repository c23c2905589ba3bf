"""The frozen network's tap, cached per patch and flip for the roughness branch's training, against the
live forward pass (src/train/tap_cache.py)."""

from __future__ import annotations

import copy

import torch

from src.core.config import as_settings
from src.core.config.data import AugmentationSettings
from src.data.datasets import PHOTOMETRIC, RoughnessDataset
from src.models import build_model
from src.models.terrain_model import TerrainModel
from src.train.checkpoint import save_weights
from src.train.roughness import RoughnessTask
from src.train.tap_cache import SamplesWithVariant, TapCache


def _frozen_model() -> TerrainModel:
    torch.manual_seed(0)
    model = TerrainModel(build_model("segnet", 6, width=0.125))
    model.freeze_segmentation()
    return model


def _assert_same_tap(cached, live) -> None:
    torch.testing.assert_close(cached.features, live.features, rtol=0, atol=1e-6)
    for (cached_indices, cached_size), (live_indices, live_size) in zip(cached.unpool_steps, live.unpool_steps,
                                                                        strict=True):
        assert cached_size == live_size and cached_indices.dtype == torch.int64
        assert torch.equal(cached_indices, live_indices)


def test_a_cached_tap_equals_the_live_forward_in_any_batch(smoke_data):
    model = _frozen_model()
    split = RoughnessDataset(smoke_data / "roughness", "train")
    images = torch.stack([split[i][0] for i in range(len(split))])
    indices, variants = torch.arange(len(split)), torch.zeros(len(split), dtype=torch.int64)
    cache = TapCache(model.branch_tap)
    first = cache(images[:5], indices[:5], variants[:5])           # computed, and kept
    _assert_same_tap(first, model.branch_tap(images[:5]))
    assert len(cache) == 5
    order = torch.tensor([4, 7, 0, 2, 6])                          # three from the cache, two new
    _assert_same_tap(cache(images[order], indices[order], variants[order]), model.branch_tap(images[order]))
    assert len(cache) == 7


def test_a_photometric_draw_is_never_kept(smoke_data):
    model = _frozen_model()
    split = RoughnessDataset(smoke_data / "roughness", "train")
    images = torch.stack([split[i][0] for i in range(3)])
    cache = TapCache(model.branch_tap)
    brighter = (images * 1.1).clamp(0, 1)
    variants = torch.full((3,), PHOTOMETRIC)
    _assert_same_tap(cache(brighter, torch.arange(3), variants), model.branch_tap(brighter))
    assert len(cache) == 0


def test_the_variant_names_the_draw_the_item_was_augmented_with(smoke_data):
    settings = as_settings(AugmentationSettings, {"enabled": True, "flip_probability": 0.5,
                                                  "photometric_probability": 0.3}, "augmentation")
    split = SamplesWithVariant(RoughnessDataset(smoke_data / "roughness", "train", settings, seed=3))
    plain = RoughnessDataset(smoke_data / "roughness", "train")
    seen = set()
    for epoch in range(6):
        split.set_epoch(epoch)
        for index in range(len(split)):
            image, roughness, _, item, variant = split[index]
            original = plain[index][1]
            seen.add(int(variant))
            assert int(item) == index
            if variant == PHOTOMETRIC:
                continue
            flips = [dim for dim, on in ((1, variant & 1), (0, variant & 2)) if on]
            expected = torch.flip(original, flips) if flips else original
            assert torch.equal(roughness, expected)
    assert seen == {PHOTOMETRIC, 0, 1, 2, 3}


def test_training_the_branch_with_the_cache_gives_the_live_losses(smoke_data, smoke_params, tmp_path):
    """One epoch's batch losses through the cache (taps kept from the first pass) against the live tap."""
    params = copy.deepcopy(smoke_params)
    weights = tmp_path / "segnet.pt"
    save_weights(weights, build_model("segnet", 6, **params["models"]["segnet"]))
    from src.core.config import as_params
    task = RoughnessTask("sgd", "berhu", as_params(params), smoke_data / "roughness", weights, tmp_path / "last.pt")
    run, batch_loss, model = task.run, task.batch_loss, task.model
    run.train_set.set_epoch(0)
    items = [run.train_set[i] for i in range(len(run.train_set))]
    batch = [torch.stack(column) for column in zip(*items, strict=True)]
    with torch.no_grad():
        first, again = batch_loss(run.trained, batch), batch_loss(run.trained, batch)
        live = run.trained(model.branch_tap(batch[0]))
        from src.train.losses import berhu
        expected = berhu(live, batch[1], batch[2])
    torch.testing.assert_close(first, expected, rtol=0, atol=1e-7)
    torch.testing.assert_close(again, expected, rtol=0, atol=1e-7)
