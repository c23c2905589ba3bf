"""The study's dataset selection (Sec. IV-A.1, App. D.1): of the images that hold enough terrain (the
candidates), pick `terrain.selection.images` so that the six terrain classes end up as evenly
represented as the candidates allow ("maximum variability in the scenes and minimal imbalance
between the terrain classes": 1380 images in the study), and let each source label only the classes
the study took from it (OpenSurfaces: wood and metal, "to accommodate the sparsity" of ADE20K).

Rule `uniform` (greedy): start from nothing and repeatedly add the candidate that brings the running
per-class pixel shares closest to equal shares (squared distance to 1/6 each). A greedy pass is
deterministic, needs no tuning, and, unlike a max/min share ratio, stays defined while a class is
still absent. The thesis does not give its procedure, nor any scene labels to measure variability
by, so variability is left to the candidates' seeded order: it breaks ties, and with `random` it is
the whole rule (a seeded subset, the plain baseline the balanced pick can be compared with).
Median-frequency weights (App. C.3) then take care of the imbalance that is left."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from src.core.config.data import SelectionSettings
from src.core.terrain_classes import NUM_TERRAIN_CLASSES, TERRAIN_CLASSES, TERRAIN_LABELS, UNLABELLED

SELECTION_STREAM = 1380            # the seed stream of the candidates' order (apart from the 65/35 split's)


@dataclass(frozen=True)
class Candidate:
    """An image kept by the terrain-share filter: its sample name, source and per-label pixel histogram."""

    name: str
    source: str
    pixel_counts: np.ndarray       # one count per label of Table D.1 (seven, unlabelled last)


def restrict_classes(labels: np.ndarray, classes: list[str]) -> np.ndarray:
    """`labels` with every terrain class not in `classes` set to unlabelled: a source labels only the
    classes the study took from it (Sec. IV-A.1: OpenSurfaces for wood and metal)."""
    table = np.full(len(TERRAIN_LABELS), UNLABELLED, dtype=labels.dtype)
    for name in classes:
        table[TERRAIN_LABELS.index(name)] = TERRAIN_LABELS.index(name)
    return table[labels]


def class_shares(pixel_counts: np.ndarray) -> np.ndarray:
    """Each terrain class's share of the terrain pixels (unlabelled left out), per row of a
    (..., 7) histogram; a row without terrain pixels has all shares 0."""
    terrain = np.asarray(pixel_counts, dtype=np.float64)[..., :NUM_TERRAIN_CLASSES]
    total = terrain.sum(axis=-1, keepdims=True)
    return np.divide(terrain, total, out=np.zeros_like(terrain), where=total > 0)


def imbalance(pixel_counts: np.ndarray) -> np.ndarray | float:
    """The rule's objective: squared distance of the class shares to equal shares (0 = balanced,
    5/6 = one class only), per row of a (..., 7) histogram."""
    distance = np.sum((class_shares(pixel_counts) - 1.0 / NUM_TERRAIN_CLASSES) ** 2, axis=-1)
    return float(distance) if np.ndim(distance) == 0 else distance


def greedy_uniform(counts: np.ndarray, target: int) -> list[int]:
    """Rows of `counts` (candidates in their seeded order) added one at a time, each the one that
    leaves the running histogram closest to equal class shares; the first such row wins a tie."""
    running = np.zeros(counts.shape[1], np.float64)
    taken = np.zeros(len(counts), bool)
    chosen = []
    for _ in range(target):
        scores = imbalance(running + counts)
        scores[taken] = np.inf
        best = int(np.argmin(scores))
        chosen.append(best)
        taken[best] = True
        running += counts[best]
    return chosen


def select(candidates: list[Candidate], settings: SelectionSettings, seed: int) -> list[Candidate]:
    """The selected candidates, in their order of selection: every candidate when `settings.images`
    is None or not below their number, else `images` of them by `settings.balance`."""
    if settings.images is None or settings.images >= len(candidates):
        return list(candidates)
    order = np.random.default_rng([seed, SELECTION_STREAM]).permutation(len(candidates))
    if settings.balance == "random":
        return [candidates[i] for i in order[: settings.images]]
    counts = np.stack([candidates[i].pixel_counts for i in order]).astype(np.float64)
    return [candidates[order[row]] for row in greedy_uniform(counts, settings.images)]


def histogram(group: list[Candidate]) -> np.ndarray:
    """The per-label pixel counts of `group` together."""
    return sum((item.pixel_counts for item in group), np.zeros(len(TERRAIN_LABELS), np.int64))


def shares_by_class(group: list[Candidate]) -> dict[str, float]:
    """{terrain class: share of the terrain pixels} over `group` (for stats.json)."""
    return dict(zip(TERRAIN_CLASSES, map(float, class_shares(histogram(group))), strict=True))


def selection_stats(candidates: list[Candidate], selected: list[Candidate], settings: SelectionSettings) -> dict:
    """stats.json's `selection`: the settings, candidates and selected images per source, and the class
    shares and imbalance before (candidates) and after (selected) the selection."""
    return {
        "images": settings.images,
        "balance": settings.balance,
        "sources": {source: list(classes) for source, classes in settings.sources.items()},
        "by_source": {source: {"candidates": sum(item.source == source for item in candidates),
                               "selected": sum(item.source == source for item in selected)}
                      for source in settings.sources},
        "class_shares": {"candidates": shares_by_class(candidates), "selected": shares_by_class(selected)},
        "imbalance": {"candidates": imbalance(histogram(candidates)), "selected": imbalance(histogram(selected))},
    }
