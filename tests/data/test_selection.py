"""The dataset selection (Sec. IV-A.1): seeded and deterministic, the target count, a lower class
imbalance than the candidates', each source labelling only its classes, and stats.json's record."""

from __future__ import annotations

import csv
from dataclasses import replace

import cv2
import numpy as np
import pytest

from src.core.config import as_settings
from src.core.config.data import SelectionSettings
from src.core.errors import ConfigError
from src.core.outputs import TerrainStats, write_output
from src.core.terrain_classes import TERRAIN_CLASSES, TERRAIN_LABELS, UNLABELLED
from src.data.selection import Candidate, class_shares, imbalance, restrict_classes, select

ALL = list(TERRAIN_CLASSES)
STUDY_SOURCES = {"ade20k": ALL, "opensurfaces": ["wood", "metal"]}


def settings(images: int | None, balance: str = "uniform", sources: dict | None = None) -> SelectionSettings:
    return as_settings(SelectionSettings, {"images": images, "balance": balance, "sources": sources or STUDY_SOURCES},
                       "terrain.selection")


def histogram(**pixels: int) -> np.ndarray:
    counts = np.zeros(len(TERRAIN_LABELS), np.int64)
    for name, count in pixels.items():
        counts[TERRAIN_LABELS.index(name)] = count
    return counts


def grass_heavy_candidates(n: int = 60) -> list[Candidate]:
    """Most images mostly grass (as the real releases are mostly one class), a few of each other class."""
    rng = np.random.default_rng(3)
    items = []
    for i in range(n):
        main = "grass" if i % 3 else TERRAIN_CLASSES[i % len(TERRAIN_CLASSES)]
        counts = histogram(**{main: int(rng.integers(500, 900)), "unlabelled": 200})
        counts[rng.integers(0, len(TERRAIN_CLASSES))] += int(rng.integers(0, 100))
        items.append(Candidate(f"ade20k_{i:03d}", "ade20k", counts))
    return items


def total(group: list[Candidate]) -> np.ndarray:
    return np.sum([item.pixel_counts for item in group], axis=0)


# ------------------------------------------------------------------------------------- the rule

def test_selection_is_deterministic_for_a_seed_and_changes_with_it():
    candidates = grass_heavy_candidates()
    first = [item.name for item in select(candidates, settings(20), seed=0)]
    assert first == [item.name for item in select(candidates, settings(20), seed=0)]
    assert first != [item.name for item in select(candidates, settings(20, "random"), seed=0)]
    random = [item.name for item in select(candidates, settings(20, "random"), seed=0)]
    assert random == [item.name for item in select(candidates, settings(20, "random"), seed=0)]
    assert random != [item.name for item in select(candidates, settings(20, "random"), seed=1)]


def test_equal_candidates_are_tied_and_the_seed_breaks_the_tie():
    candidates = [Candidate(f"ade20k_{i}", "ade20k", histogram(sand=10, grass=10)) for i in range(10)]
    picks = {tuple(item.name for item in select(candidates, settings(3), seed)) for seed in range(5)}
    assert len(picks) > 1


@pytest.mark.parametrize("balance", ["uniform", "random"])
@pytest.mark.parametrize("target", [1, 7, 59])
def test_the_selection_hits_the_target_count_without_repeats(balance, target):
    chosen = select(grass_heavy_candidates(), settings(target, balance), seed=0)
    assert len(chosen) == len({item.name for item in chosen}) == target


def test_the_balanced_pick_is_less_imbalanced_than_the_candidates_and_a_random_pick():
    candidates = grass_heavy_candidates()
    balanced = select(candidates, settings(20), seed=0)
    random = select(candidates, settings(20, "random"), seed=0)
    assert imbalance(total(balanced)) < 0.5 * imbalance(total(candidates))
    assert imbalance(total(balanced)) < imbalance(total(random))
    grass = TERRAIN_LABELS.index("grass")
    assert class_shares(total(balanced))[grass] < class_shares(total(candidates))[grass]


def test_the_greedy_step_prefers_the_missing_class():
    candidates = [Candidate("ade20k_a", "ade20k", histogram(grass=100)),
                  Candidate("ade20k_b", "ade20k", histogram(grass=90)),
                  Candidate("opensurfaces_c", "opensurfaces", histogram(metal=100))]
    for seed in range(5):      # whichever wins the first (tied) pick, the second adds the other class
        names = {item.name for item in select(candidates, settings(2), seed)}
        assert "opensurfaces_c" in names and names & {"ade20k_a", "ade20k_b"}


@pytest.mark.parametrize("target", [None, 60, 61, 1000])
def test_a_target_at_or_above_the_candidates_keeps_them_all_in_order(target):
    candidates = grass_heavy_candidates()
    assert select(candidates, settings(target), seed=0) == candidates


def test_imbalance_is_zero_for_equal_shares_and_largest_for_one_class():
    assert imbalance(histogram(**{name: 50 for name in TERRAIN_CLASSES}, unlabelled=999)) == pytest.approx(0)
    assert imbalance(histogram(sand=10)) == pytest.approx(5 / 6)
    assert class_shares(histogram(unlabelled=10)).tolist() == [0.0] * len(TERRAIN_CLASSES)


def test_restrict_classes_unlabels_the_classes_a_source_does_not_give():
    labels = np.arange(len(TERRAIN_LABELS), dtype=np.uint8).repeat(3).reshape(3, -1)
    restricted = restrict_classes(labels, ["wood", "metal"])
    kept = {TERRAIN_LABELS.index("wood"), TERRAIN_LABELS.index("metal")}
    assert restricted.dtype == labels.dtype
    assert np.array_equal(restricted, np.where(np.isin(labels, list(kept)), labels, UNLABELLED))
    assert np.array_equal(restrict_classes(labels, ALL), labels)


@pytest.mark.parametrize(("values", "key"), [
    ({"images": 0}, "terrain.selection.images"),
    ({"balance": "best"}, "terrain.selection.balance"),
    ({"sources": {"ade20k": ALL}}, "terrain.selection.sources"),
    ({"sources": {"ade20k": ALL, "opensurfaces": ["wood", "plastic"]}}, "terrain.selection.sources.opensurfaces"),
    ({"sources": {"ade20k": ALL, "opensurfaces": []}}, "terrain.selection.sources.opensurfaces"),
])
def test_bad_selection_settings_name_their_key(values, key):
    with pytest.raises(ConfigError) as raised:
        as_settings(SelectionSettings, {"images": 10, "balance": "uniform", "sources": STUDY_SOURCES, **values},
                    "terrain.selection")
    assert raised.value.key == key


# --------------------------------------------------------------------------- in build_terrain

@pytest.fixture
def selected(raw_root, build_terrain, tmp_path, smoke_settings):
    """The smoke build with its selection (17 of its 20 candidates) and the same build keeping all."""
    out = tmp_path / "selected"
    stats = build_terrain(raw_root, out)
    everything = build_terrain(raw_root, tmp_path / "all",
                               selection=replace(smoke_settings.terrain.selection, images=None))
    return out, stats, everything


def written(out) -> dict[str, str]:
    return {row["sample"]: split for split in ("train", "val")
            for row in csv.DictReader((out / split / "index.csv").open())}


def test_build_terrain_writes_only_the_selected_images(selected, smoke_params):
    out, stats, everything = selected
    target = smoke_params["terrain"]["selection"]["images"]
    candidates = sum(c["candidates"] for c in stats["selection"]["by_source"].values())
    assert target < candidates == sum(c["kept"] for c in everything["images_by_source"].values())
    names = written(out)
    assert len(names) == stats["images"]["train"] + stats["images"]["val"] == target
    for split in ("train", "val"):
        assert sorted(p.stem for p in (out / split / "images").iterdir()) == sorted(
            name for name, where in names.items() if where == split)
    assert not (out / "pending").exists()
    for source, counts in stats["selection"]["by_source"].items():
        assert stats["images_by_source"][source]["kept"] == counts["selected"] == sum(
            name.startswith(source) for name in names)


def test_candidates_not_selected_are_counted_not_listed(selected):
    _, stats, everything = selected
    left_out = stats["skipped"]["by_reason"]["not selected"]
    assert left_out == sum(c["candidates"] - c["selected"] for c in stats["selection"]["by_source"].values()) > 0
    assert stats["skipped"]["total"] == everything["skipped"]["total"] + left_out
    assert stats["skipped"]["files"] == everything["skipped"]["files"]
    assert "not selected" not in everything["skipped"]["by_reason"]


def test_stats_record_the_selection_and_the_shares_before_and_after(selected, tmp_path, smoke_params):
    _, stats, everything = selected
    record = stats["selection"]
    assert record["images"] == smoke_params["terrain"]["selection"]["images"]
    assert record["balance"] == "uniform" and record["sources"] == STUDY_SOURCES
    assert record["class_shares"]["candidates"] == everything["selection"]["class_shares"]["selected"]
    counts = np.array([stats["pixel_counts"]["train"][name] + stats["pixel_counts"]["val"][name]
                       for name in TERRAIN_LABELS])
    assert list(record["class_shares"]["selected"].values()) == pytest.approx(class_shares(counts).tolist())
    assert record["imbalance"]["selected"] == pytest.approx(imbalance(counts))
    assert record["imbalance"]["selected"] < record["imbalance"]["candidates"]
    write_output(tmp_path / "stats.json", TerrainStats, stats)        # the strict schema takes it


def test_opensurfaces_labels_only_wood_and_metal(selected):
    out, stats, _ = selected
    allowed = {TERRAIN_LABELS.index(name) for name in ("wood", "metal")} | {UNLABELLED}
    photos = [path for split in ("train", "val") for path in (out / split / "labels").glob("opensurfaces_*.png")]
    assert photos
    for path in photos:
        assert set(np.unique(cv2.imread(str(path), cv2.IMREAD_UNCHANGED)).tolist()) <= allowed, path.name
