"""App. C.2 augmentation: the draws follow the study's probabilities and value sets, and the
transforms (flips on image and targets, a*I+b on the image) do what they say."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from omegaconf import OmegaConf
from scipy.stats import chisquare

from src.core.config import as_settings
from src.core.errors import ConfigError
from src.data.augmentation import AugmentationSettings, adjust, augment, draw, flip

DRAWS = 20_000
STUDY = AugmentationSettings()


@pytest.fixture(scope="module")
def draws() -> list[dict]:
    rng = np.random.default_rng(1234)
    return [draw(rng, STUDY) for _ in range(DRAWS)]


def test_defaults_are_the_study_values():
    assert STUDY.enabled and STUDY.flip_probability == 0.25 and STUDY.photometric_probability == 0.25
    assert list(STUDY.contrast_values) == [0.8, 0.9, 1.0, 1.1, 1.2]
    assert list(STUDY.brightness_values) == list(range(-6, 7))


def test_flip_and_photometric_frequencies(draws):
    for key in ("hflip", "vflip", "photometric"):
        assert abs(np.mean([d[key] for d in draws]) - 0.25) < 0.01, key


def test_flips_are_drawn_independently(draws):
    both = np.mean([d["hflip"] and d["vflip"] for d in draws])
    assert abs(both - 1 / 16) < 0.006      # ~3.5 sigma at n = 20,000
    hflip_given_vflip = np.mean([d["hflip"] for d in draws if d["vflip"]])
    assert abs(hflip_given_vflip - 0.25) < 0.03


def test_contrast_and_brightness_come_from_the_study_sets_uniformly(draws):
    chosen = [d for d in draws if d["photometric"]]
    assert all(d["a"] is None and d["b"] is None for d in draws if not d["photometric"])
    for key, values in (("a", STUDY.contrast_values), ("b", STUDY.brightness_values)):
        counts = Counter(d[key] for d in chosen)
        assert set(counts) == set(values), key        # every value appears, nothing else does
        observed = [counts[v] for v in values]
        assert chisquare(observed).pvalue > 0.001, (key, observed)
    assert all(isinstance(d["b"], int) for d in chosen)


def test_zero_and_one_probabilities_are_exact():
    rng = np.random.default_rng(0)
    never = AugmentationSettings(flip_probability=0.0, photometric_probability=0.0)
    always = AugmentationSettings(flip_probability=1.0, photometric_probability=1.0)
    assert not any(d["hflip"] or d["vflip"] or d["photometric"] for d in (draw(rng, never) for _ in range(500)))
    assert all(d["hflip"] and d["vflip"] and d["photometric"] for d in (draw(rng, always) for _ in range(500)))


def test_hflip_and_vflip_mirror_image_and_targets_alike():
    rng = np.random.default_rng(5)
    image = rng.integers(0, 256, (4, 6, 3), dtype=np.uint8)
    labels = rng.integers(0, 7, (4, 6), dtype=np.uint8)
    roughness = rng.random((4, 6), dtype=np.float32)
    valid = rng.random((4, 6)) > 0.5
    wide = rng.random((4, 6, 7))            # more channels than cv2.flip takes: NumPy path
    for horizontal, vertical, axes in ((True, False, (1,)), (False, True, (0,)), (True, True, (0, 1))):
        for array in (image, labels, roughness, valid, labels.astype(np.int64), labels[..., None], wide):
            flipped = flip(array, horizontal, vertical)
            assert flipped.dtype == array.dtype and flipped.shape == array.shape
            assert flipped.flags.c_contiguous
            np.testing.assert_array_equal(flipped, np.flip(array, axes))


def test_augment_applies_the_same_flip_to_image_and_targets():
    flips_only = AugmentationSettings(flip_probability=1.0, photometric_probability=0.0)
    image = np.arange(5 * 7 * 3, dtype=np.uint8).reshape(5, 7, 3)
    labels = np.arange(35, dtype=np.uint8).reshape(5, 7) % 7
    valid = labels > 2
    out, (out_labels, out_valid) = augment(image, [labels, valid], np.random.default_rng(0), flips_only)
    np.testing.assert_array_equal(out, image[::-1, ::-1])
    np.testing.assert_array_equal(out_labels, labels[::-1, ::-1])
    np.testing.assert_array_equal(out_valid, valid[::-1, ::-1])
    assert out_valid.dtype == np.bool_


def test_contrast_brightness_clips_instead_of_wrapping():
    image = np.array([[[250, 3, 128]]], np.uint8)
    np.testing.assert_array_equal(adjust(image, 1.2, 6), [[[255, 10, 160]]])   # 3*1.2+6 = 9.6 -> 10
    np.testing.assert_array_equal(adjust(image, 0.8, -6), [[[194, 0, 96]]])      # 3*0.8-6 = -3.6 -> 0
    np.testing.assert_array_equal(adjust(np.array([[[0, 10, 255]]], np.uint8), 1.0, -6), [[[0, 4, 249]]])
    levels = np.arange(256, dtype=np.uint8).reshape(16, 16, 1).repeat(3, axis=2)
    for a in STUDY.contrast_values:
        for b in STUDY.brightness_values:
            expected = np.clip(np.rint(levels.astype(np.float64) * a + b), 0, 255)
            np.testing.assert_array_equal(adjust(levels, a, b), expected)


def test_photometric_change_leaves_targets_alone():
    photometric_only = AugmentationSettings(flip_probability=0.0, photometric_probability=1.0,
                                            contrast_values=(1.2,), brightness_values=(6,))
    image = np.full((3, 4, 3), 100, np.uint8)
    labels = np.arange(12, dtype=np.uint8).reshape(3, 4) % 7
    roughness = np.linspace(0, 3.7, 12, dtype=np.float32).reshape(3, 4)
    out, (out_labels, out_roughness) = augment(image, [labels, roughness], np.random.default_rng(0),
                                               photometric_only)
    assert np.all(out == 126)
    np.testing.assert_array_equal(out_labels, labels)
    np.testing.assert_array_equal(out_roughness, roughness)
    assert out_roughness.dtype == np.float32


def test_disabled_augmentation_returns_the_input():
    rng = np.random.default_rng(3)
    image = rng.integers(0, 256, (8, 8, 3), dtype=np.uint8)
    labels = rng.integers(0, 7, (8, 8), dtype=np.uint8)
    state = rng.bit_generator.state
    out, (out_labels,) = augment(image, [labels], rng, AugmentationSettings(enabled=False))
    assert rng.bit_generator.state == state          # disabled: the generator is not touched
    np.testing.assert_array_equal(out, image)
    np.testing.assert_array_equal(out_labels, labels)
    nothing = AugmentationSettings(flip_probability=0.0, photometric_probability=0.0)
    for seed in range(20):
        out, (out_labels,) = augment(image, [labels], np.random.default_rng(seed), nothing)
        np.testing.assert_array_equal(out, image)
        np.testing.assert_array_equal(out_labels, labels)


def test_same_seed_same_output_and_seeds_differ():
    image = np.random.default_rng(9).integers(0, 256, (16, 16, 3), dtype=np.uint8)
    labels = np.random.default_rng(10).integers(0, 7, (16, 16), dtype=np.uint8)
    always = AugmentationSettings(flip_probability=0.5, photometric_probability=1.0)
    first = [augment(image, [labels], np.random.default_rng([7, i]), always) for i in range(20)]
    again = [augment(image, [labels], np.random.default_rng([7, i]), always) for i in range(20)]
    for (a, (la,)), (b, (lb,)) in zip(first, again, strict=True):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(la, lb)
    assert len({a.tobytes() for a, _ in first}) > 1


def test_augment_checks_its_inputs():
    with pytest.raises(ValueError, match="HxWx3 uint8"):
        augment(np.zeros((4, 4, 3), np.float32), [], np.random.default_rng(0), STUDY)
    with pytest.raises(ValueError, match="does not match"):
        augment(np.zeros((4, 4, 3), np.uint8), [np.zeros((4, 5))], np.random.default_rng(0), STUDY)


@pytest.mark.parametrize("form", [dict, OmegaConf.create], ids=["dict", "DictConfig"])
def test_settings_from_a_section(form):
    settings = as_settings(AugmentationSettings, form({"enabled": True, "flip_probability": 0.5,
                                                      "contrast_values": [0.9, 1.1], "brightness_values": [-2, 2]}),
                           "augmentation")
    assert settings == AugmentationSettings(flip_probability=0.5, contrast_values=[0.9, 1.1], brightness_values=[-2, 2])
    assert as_settings(AugmentationSettings, form({}), "augmentation") == STUDY       # missing keys: the study's
    assert as_settings(AugmentationSettings, STUDY, "augmentation") is STUDY


@pytest.mark.parametrize("form", [dict, OmegaConf.create], ids=["dict", "DictConfig"])
@pytest.mark.parametrize(("params", "key"), [
    ({"flip_probability": 1.5}, "flip_probability"),
    ({"photometric_probability": -0.1}, "photometric_probability"),
    ({"photometric_probability": float("nan")}, "photometric_probability"),
    ({"contrast_values": []}, "contrast_values"),
    ({"contrast_values": [0.0]}, "contrast_values"),
    ({"brightness_values": [1.5]}, "brightness_values"),
    ({"enabled": "sometimes"}, "enabled"),        # OmegaConf reads yes/no, true/false, on/off as a bool
    ({"flip_prob": 0.2}, "flip_prob"),
], ids=["flip>1", "photometric<0", "photometric-nan", "no-contrast", "zero-contrast", "fractional-brightness",
        "enabled-string", "unknown-key"])
def test_range_checks(params, key, form):
    """A bad value is refused with one ConfigError line naming the key (the schema's job now)."""
    with pytest.raises(ConfigError, match=rf"^config key augmentation\.{key}\b") as raised:
        as_settings(AugmentationSettings, form(params), "augmentation")
    assert "\n" not in str(raised.value)
    assert not isinstance(raised.value, ValueError)
