"""Label mapping to Table D.1 and median-frequency weights (App. C.3)."""

from __future__ import annotations

import dataclasses
from dataclasses import asdict

import numpy as np
import pytest
import yaml
from omegaconf import OmegaConf

from src.core.config import as_settings
from src.core.config.data import LabelMapping
from src.core.errors import ConfigError
from src.data.labels import (
    DEFAULT_MAPPING,
    MAPPING_KEY,
    TERRAIN_LABELS,
    UNLABELLED,
    ade150_table,
    load_mapping,
    lookup_table,
    map_ade150,
    map_opensurfaces,
)
from src.data.weights import median_frequency_weights


def test_ade150_real_indices_map_to_table_d1():
    annotation = np.array([[0, 47, 35, 7], [12, 10, 53, 14]], np.uint8)
    expected = [[6, 0, 2, 4], [4, 5, 6, 6]]   # other, sand, stone, road, sidewalk, grass, path, earth
    np.testing.assert_array_equal(map_ade150(annotation), expected)


def test_ade150_out_of_range_index_is_an_error():
    with pytest.raises(ValueError, match="151"):
        map_ade150(np.array([[151]], np.uint8))


def test_opensurfaces_substances_map_from_the_red_channel():
    label = np.zeros((1, 5, 3), np.uint8)
    label[0, :, 0] = [22, 34, 43, 45, 0]     # Metal, Stone, Wood, Wood - painted, unlabelled
    label[0, :, 1] = 99                      # object name id: ignored
    np.testing.assert_array_equal(map_opensurfaces(label), [[3, 2, 1, 1, 6]])


@pytest.mark.parametrize("path_class, label", [("unlabelled", 6), ("sand", 0), ("road_sidewalk", 4)])
def test_ade_path_class_is_a_config_choice(path_class, label):
    names = {53: "path", 47: "sand"}
    mapping = dataclasses.replace(load_mapping(DEFAULT_MAPPING), ade20k={"sand": "sand"})
    table = ade150_table(names, mapping, path_class)
    assert table[53] == label and table[47] == 0


def test_the_default_mapping_is_the_composed_terrain_mapping(smoke_params):
    assert asdict(load_mapping(DEFAULT_MAPPING)) == smoke_params["terrain"]["mapping"]
    assert as_settings(LabelMapping, smoke_params["terrain"]["mapping"], MAPPING_KEY) == load_mapping(DEFAULT_MAPPING)


def test_unknown_class_in_the_mapping_names_the_key(tmp_path):
    mapping = tmp_path / "mapping.yaml"
    mapping.write_text(f"labels: {list(TERRAIN_LABELS)}\nade20k:\n  lava: stone\n")
    with pytest.raises(ConfigError, match=r"^config key terrain\.mapping\.ade20k: unknown class 'lava'"):
        lookup_table({1: "sand"}, load_mapping(mapping).ade20k, "ade20k")


@pytest.mark.parametrize("form", ["file", "dict", "DictConfig"])
def test_unknown_terrain_label_in_the_mapping(tmp_path, form):
    mapping = tmp_path / "mapping.yaml"
    mapping.write_text(f"labels: {list(TERRAIN_LABELS)}\nade20k:\n  sand: beach\n")
    values = yaml.safe_load(mapping.read_text())
    given = {"file": mapping, "dict": values, "DictConfig": OmegaConf.create(values)}[form]
    with pytest.raises(ConfigError, match=r"^config key terrain\.mapping\.ade20k\.sand: maps to unknown label "
                                          r"'beach'") as raised:
        load_mapping(given) if form == "file" else as_settings(LabelMapping, given, MAPPING_KEY)
    assert "\n" not in str(raised.value)


def test_unlisted_classes_are_unlabelled():
    table = lookup_table({1: "sand", 2: "sky"}, {"sand": "sand"}, "ade20k")
    assert table.tolist() == [UNLABELLED, 0, UNLABELLED]


def test_median_frequency_weights_by_hand():
    # freq = [1, 1, 2, 4] / 8; median 0.1875 -> weights 1.5, 1.5, 0.75, 0.375
    np.testing.assert_allclose(median_frequency_weights([1, 1, 2, 4]), [1.5, 1.5, 0.75, 0.375])


def test_median_class_has_weight_one_and_order_follows_rarity():
    weights = median_frequency_weights([10, 300, 50, 20, 1000])
    assert weights[2] == pytest.approx(1.0)
    assert list(np.argsort(weights)) == [4, 1, 2, 3, 0]


def test_absent_class_gets_zero_weight_and_is_left_out_of_the_median():
    np.testing.assert_allclose(median_frequency_weights([0, 1, 3]), [0.0, 2.0, 2.0 / 3.0])


def test_weights_reject_empty_or_negative_counts():
    with pytest.raises(ValueError):
        median_frequency_weights([0, 0])
    with pytest.raises(ValueError):
        median_frequency_weights([1, -1])
