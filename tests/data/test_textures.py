"""Tests for the procedural material textures (src/data/textures.py)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from src.data.textures import (
    MATERIALS,
    apply_lighting,
    render_material,
    shade_height_field,
    to_uint8,
)

TERRAIN = ("sand", "wood", "stone", "metal", "asphalt", "grass")


# --------------------------------------------------------------------------- #
# Basic contract
# --------------------------------------------------------------------------- #
def test_materials_list():
    assert set(TERRAIN) <= set(MATERIALS)
    assert {"sky", "foliage", "brick", "water", "concrete", "fabric", "earth", "plaster"} <= set(MATERIALS)
    assert len(set(MATERIALS)) == len(MATERIALS) == 14


@pytest.mark.parametrize("name", MATERIALS)
def test_render_contract(name):
    img = render_material(name, 48, 80, np.random.default_rng(0))
    assert img.shape == (48, 80, 3)
    assert img.dtype == np.float32
    assert np.isfinite(img).all()
    assert img.min() >= 0.0 and img.max() <= 1.0
    assert img.std() > 0.003, "texture should not be a flat colour"


@pytest.mark.parametrize("name", MATERIALS)
def test_render_deterministic_and_seed_dependent(name):
    a = render_material(name, 40, 64, np.random.default_rng(123))
    b = render_material(name, 40, 64, np.random.default_rng(123))
    c = render_material(name, 40, 64, np.random.default_rng(124))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


@pytest.mark.parametrize("shape", [(1, 1), (3, 3), (5, 200), (200, 5)])
def test_render_odd_sizes(shape):
    for name in MATERIALS:
        img = render_material(name, *shape, np.random.default_rng(1))
        assert img.shape == (*shape, 3) and img.dtype == np.float32
        assert np.isfinite(img).all() and img.min() >= 0.0 and img.max() <= 1.0


def test_unknown_material():
    with pytest.raises(ValueError) as err:
        render_material("lava", 8, 8, np.random.default_rng(0))
    msg = str(err.value)
    assert "lava" in msg
    for name in MATERIALS:
        assert name in msg


# --------------------------------------------------------------------------- #
# Distinguishability of the terrain materials
# --------------------------------------------------------------------------- #
def _features(img: np.ndarray, colour: bool = True) -> np.ndarray:
    """Simple hand-made descriptor: mean colour + contrast, gradient and orientation statistics."""
    gray = img.mean(axis=2).astype(np.float64)
    gx = np.diff(gray, axis=1)[:-1, :]
    gy = np.diff(gray, axis=0)[:, :-1]
    sd = gray.std() + 1e-6
    # Local orientation anisotropy: coherence of the structure tensor averaged over 7x7
    # windows (1 = one dominant orientation, 0 = isotropic); rotation invariant.
    jxx, jyy, jxy = (cv2.blur(a, (7, 7)) for a in (gx * gx, gy * gy, gx * gy))
    coherence = (np.sqrt((jxx - jyy) ** 2 + 4 * jxy ** 2) / (jxx + jyy + 1e-12)).mean()
    # Fine-vs-coarse detail: gradient energy at full resolution vs. after 2x2 pooling.
    h2, w2 = gray.shape[0] // 2 * 2, gray.shape[1] // 2 * 2
    pooled = gray[:h2, :w2].reshape(h2 // 2, 2, w2 // 2, 2).mean(axis=(1, 3))
    coarse = np.abs(np.diff(pooled, axis=1)).mean() + np.abs(np.diff(pooled, axis=0)).mean()
    fine = np.abs(gx).mean() + np.abs(gy).mean()
    high_pass = gray - cv2.GaussianBlur(gray, (0, 0), 1.0)
    kurtosis = (((gray - gray.mean()) / sd) ** 4).mean()
    texture = [
        np.log(sd),                              # contrast
        np.log(np.abs(gx).mean() / sd + 1e-9),   # horizontal detail (contrast-normalised)
        np.log(np.abs(gy).mean() / sd + 1e-9),   # vertical detail
        coherence,                               # anisotropy
        np.log(fine / (coarse + 1e-9) + 1e-9),   # spatial frequency
        np.log(kurtosis),                        # speckles / cracks / seams vs. Gaussian grain
        np.log(high_pass.std() / sd + 1e-9),     # share of pixel-scale grain
    ]
    if not colour:
        return np.array(texture)
    r, g, b = img.reshape(-1, 3).mean(axis=0)
    return np.array([r, g, b, r / (g + 1e-6), b / (g + 1e-6)] + texture)


def _loo_nearest_centroid(features: np.ndarray, labels: np.ndarray) -> float:
    """Leave-one-out accuracy of a nearest-centroid classifier on z-scored features."""
    correct = 0
    for i in range(len(labels)):
        train = np.arange(len(labels)) != i
        mu = features[train].mean(axis=0)
        sd = features[train].std(axis=0) + 1e-9
        f = (features - mu) / sd
        classes = np.unique(labels[train])
        centroids = np.stack([f[train][labels[train] == c].mean(axis=0) for c in classes])
        pred = classes[np.argmin(((centroids - f[i]) ** 2).sum(axis=1))]
        correct += int(pred == labels[i])
    return correct / len(labels)


def _terrain_dataset(colour: bool, per_class: int = 8):
    feats, labels = [], []
    for k, name in enumerate(TERRAIN):
        for s in range(per_class):
            img = render_material(name, 64, 128, np.random.default_rng(1000 * k + s))
            feats.append(_features(img, colour))
            labels.append(k)
    return np.array(feats), np.array(labels)


def test_terrain_materials_are_distinguishable():
    feats, labels = _terrain_dataset(colour=True)
    acc = _loo_nearest_centroid(feats, labels)
    assert acc >= 0.9, f"leave-one-out nearest-centroid accuracy {acc:.2f} < 0.90"


def test_terrain_materials_differ_in_texture_not_only_colour():
    """Grey-level, contrast-normalised texture statistics alone separate most classes.

    Chance is 1/6; these crude statistics reach ~0.8 (a CNN does far better), so
    0.7 catches a material degenerating into flat colour or plain noise.
    """
    feats, labels = _terrain_dataset(colour=False)
    acc = _loo_nearest_centroid(feats, labels)
    assert acc >= 0.7, f"texture-only accuracy {acc:.2f} < 0.70"


def test_instances_vary_in_colour_and_orientation():
    """Every call draws a new instance: mean colour varies between seeds."""
    for name in MATERIALS:
        means = np.array([render_material(name, 32, 64, np.random.default_rng(s)).mean(axis=(0, 1))
                          for s in range(6)])
        assert means.std(axis=0).max() > 0.005, name


# --------------------------------------------------------------------------- #
# Height-field shading
# --------------------------------------------------------------------------- #
def _rough_pattern(h=64, w=64, seed=0):
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:h, 0:w]
    return (0.002 * np.sin(x / 3.0) * np.cos(y / 4.0) + 0.001 * rng.standard_normal((h, w)))


def test_shade_flat_is_uniform():
    albedo = np.full((32, 48, 3), 0.6, np.float32)
    out = shade_height_field(np.zeros((32, 48)), albedo, np.array([0.3, -0.2, 1.0]), 0.01)
    assert out.shape == (32, 48, 3) and out.dtype == np.float32
    assert np.ptp(out) < 1e-6
    light = np.array([0.3, -0.2, 1.0]) / np.linalg.norm([0.3, -0.2, 1.0])
    expected = 0.6 * (0.25 + 0.75 * light[2])
    assert np.allclose(out, expected, atol=1e-5)


def test_shade_rougher_field_is_more_varied():
    albedo = np.full((64, 64, 3), 0.7, np.float32)
    light = np.array([1.0, 0.5, 1.0])
    h = _rough_pattern()
    smooth = shade_height_field(h, albedo, light, pixel_size=0.005)
    rough = shade_height_field(4.0 * h, albedo, light, pixel_size=0.005)
    assert rough.std() > smooth.std() * 1.5
    assert smooth.std() > 0.0


def test_shade_light_from_plus_x_brightens_plus_x_facing_slope():
    w = 32
    x = np.arange(w, dtype=np.float64)[None, :].repeat(16, axis=0)
    facing_plus_x = -0.5 * x * 0.01   # height falls towards +x: normal tilts to +x
    facing_minus_x = 0.5 * x * 0.01
    albedo = np.full((16, w, 3), 0.8, np.float32)
    light = np.array([1.0, 0.0, 0.5])
    bright = shade_height_field(facing_plus_x, albedo, light, 0.01)
    dark = shade_height_field(facing_minus_x, albedo, light, 0.01)
    assert bright.mean() > dark.mean() + 0.1


def test_shade_accepts_rgb_albedo_and_clips():
    out = shade_height_field(_rough_pattern(16, 16), np.array([1.0, 0.5, 0.2]),
                             np.array([0.0, 0.0, 1.0]), 0.005, ambient=0.5)
    assert out.shape == (16, 16, 3) and out.min() >= 0.0 and out.max() <= 1.0
    with pytest.raises(ValueError):
        shade_height_field(np.zeros((4, 4)), np.ones((4, 4, 3)), np.zeros(3), 0.01)


# --------------------------------------------------------------------------- #
# Lighting and conversion
# --------------------------------------------------------------------------- #
def test_apply_lighting_range_shape_determinism():
    img = render_material("stone", 64, 96, np.random.default_rng(3))
    a = apply_lighting(img, np.random.default_rng(7))
    b = apply_lighting(img, np.random.default_rng(7))
    c = apply_lighting(img, np.random.default_rng(8))
    assert a.shape == img.shape and a.dtype == np.float32
    assert np.isfinite(a).all() and a.min() >= 0.0 and a.max() <= 1.0
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    assert not np.array_equal(a, img)
    extreme = apply_lighting(np.ones((8, 8, 3), np.float32), np.random.default_rng(0))
    assert extreme.min() >= 0.0 and extreme.max() <= 1.0


def test_to_uint8():
    img = np.array([[[-0.5, 0.0, 0.5], [1.0, 2.0, 0.999]]], np.float32)
    out = to_uint8(img)
    assert out.dtype == np.uint8
    assert out.tolist() == [[[0, 0, 128], [255, 255, 255]]]
