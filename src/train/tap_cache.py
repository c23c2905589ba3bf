"""The frozen network's features at the branch's tap, computed once per training patch and flip.

While the roughness branch trains, the segmentation weights stay fixed (Sec. III-B), so what the branch
reads from a patch (BranchTap: the pool2 features and the pooling indices to unpool with) is the same
every epoch it is drawn with the same flips. The cache keeps it per (patch, flips) and runs the frozen
layers only for what it has not seen. A patch drawn with the brightness / contrast change of App. C.2
gets the live forward pass every time: its pixels change from draw to draw, so caching it buys nothing.
The branch's result does not change: a cached tap equals the live one (tests/train/test_tap_cache.py)."""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch.utils.data import Dataset

from src.data.datasets import PHOTOMETRIC, RoughnessDataset
from src.models.layers import BranchTap


class SamplesWithVariant(Dataset):
    """A roughness split whose items also say which patch and which draw they are:
    (image, roughness, valid, index, variant), variant = RoughnessDataset.variant(index)."""

    def __init__(self, split: RoughnessDataset):
        self.split = split

    def set_epoch(self, epoch: int) -> None:
        self.split.set_epoch(epoch)

    def __len__(self) -> int:
        return len(self.split)

    def __getitem__(self, index: int) -> tuple[torch.Tensor, ...]:
        return (*self.split[index], torch.tensor(index), torch.tensor(self.split.variant(index)))


class TapCache:
    """`model.branch_tap` of a batch, from memory where the (patch, variant) was seen before."""

    def __init__(self, branch_tap: Callable[[torch.Tensor], BranchTap]):
        self._branch_tap = branch_tap
        self._store: dict[tuple[int, int], tuple[torch.Tensor, list[torch.Tensor | None]]] = {}
        self._sizes: list[tuple[int, int]] | None = None

    def __len__(self) -> int:
        return len(self._store)

    @torch.no_grad()
    def __call__(self, images: torch.Tensor, indices: torch.Tensor, variants: torch.Tensor) -> BranchTap:
        keys = list(zip(indices.tolist(), variants.tolist(), strict=True))
        missing = [row for row, key in enumerate(keys) if key not in self._store]
        live = self._branch_tap(images[missing]) if missing else None
        if live is not None:
            self._sizes = [size for _, size in live.unpool_steps]
        fresh = {}
        for position, row in enumerate(missing):
            entry = (live.features[position], [None if pooled is None else pooled[position].to(torch.int32)
                                               for pooled, _ in live.unpool_steps])
            fresh[row] = entry
            if keys[row][1] != PHOTOMETRIC:
                self._store[keys[row]] = entry
        entries = [fresh[row] if row in fresh else self._store[key] for row, key in enumerate(keys)]
        features = torch.stack([features for features, _ in entries])
        steps = []
        for level, size in enumerate(self._sizes):
            pooled = [unpool[level] for _, unpool in entries]
            steps.append((None if pooled[0] is None else torch.stack(pooled).long(), size))
        return BranchTap(features, steps)
