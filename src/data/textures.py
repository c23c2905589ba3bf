"""Procedural material appearance for the embedded synthetic default dataset.

This module is NOT part of the thesis method.  The thesis trains on photographs
(ADE20K scenes and OpenSurfaces material patches); those are not available here,
so the embedded default dataset paints each scene region with a procedurally
generated texture instead.  The goal is images that a small CNN can learn from:
every terrain material has its own *texture* (structure, spatial frequency,
orientation), not only its own colour, and every call draws a new instance
(hue, brightness, scale, orientation) from the caller's random generator.

Terrain materials: sand, wood, stone, metal, asphalt, grass.
Distractors / background: sky, foliage, brick, water, concrete, fabric, earth,
plaster.

All randomness comes from the ``numpy.random.Generator`` passed in, so a given
seed reproduces an image bit for bit, on every CPU: the float math whose last
bits would depend on the CPU's SIMD dispatch (interpolation, blur, distance
transform, sin / cos / exp / pow) goes through ``src.data.portable_math``, made
of exactly rounded operations only.  Everything is vectorised numpy (value noise
= low-resolution random grids interpolated by ``portable_math.resize`` or,
rotated and stretched, by ``portable_math.warp_affine``; cell borders by an exact
Euclidean distance transform); OpenCV only where its result has no rounding to
vary (Voronoi cell labels via ``cv2.distanceTransformWithLabels``, nearest-pixel
remap, grass blades via ``cv2.polylines``), about 2-20 ms per 256x512 material on
one CPU core.  Feature sizes are in pixels and tuned for 256x512 scenes, so a
region keeps its texture scale whatever its size.
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np

from src.core.terrain_classes import TERRAIN_MATERIALS
from src.data import portable_math as pm

__all__ = [
    "MATERIALS",
    "TERRAIN_MATERIALS",
    "DISTRACTOR_MATERIALS",
    "render_material",
    "apply_lighting",
    "shade_height_field",
    "to_uint8",
]

DISTRACTOR_MATERIALS: tuple[str, ...] = (
    "sky", "foliage", "brick", "water", "concrete", "fabric", "earth", "plaster",
)
MATERIALS: tuple[str, ...] = TERRAIN_MATERIALS + DISTRACTOR_MATERIALS

_F32 = np.float32


# --------------------------------------------------------------------------- #
# Small building blocks.  Inside this module colour images are *planar*
# (3, H, W) float32 arrays: numpy broadcasting over a trailing axis of length 3
# is several times slower than over whole image rows.  ``_finish`` converts to
# the public H x W x 3 layout.
# --------------------------------------------------------------------------- #
def _coords(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """Column (x, shape 1xW) and row (y, shape Hx1) pixel coordinates."""
    return np.arange(w, dtype=_F32)[None, :], np.arange(h, dtype=_F32)[:, None]


def _rotated(h: int, w: int, angle: float) -> tuple[np.ndarray, np.ndarray]:
    """Full HxW coordinates along (u) and across (v) the direction ``angle`` (radians)."""
    x, y = _coords(h, w)
    c, s = np.float32(pm.cos(angle)), np.float32(pm.sin(angle))
    return c * x + s * y, c * y - s * x


def _fmod(a: np.ndarray, period: float) -> np.ndarray:
    """``a mod period`` in [0, period) (much faster than ``np.mod`` on float32)."""
    p = np.float32(period)
    return a - np.floor(a / p) * p


def _noise(rng: np.random.Generator, h: int, w: int, along: float, across: float | None = None,
           angle: float = 0.0, cubic: bool = True) -> np.ndarray:
    """One octave of value noise, values roughly in [-0.5, 0.5].

    A random grid with one value every ``along`` pixels in direction ``angle`` and
    every ``across`` pixels perpendicular to it is interpolated up to HxW: by
    ``pm.resize`` when axis-aligned, by one inverse affine ``pm.warp_affine`` otherwise.
    """
    across = along if across is None else across
    # Large features are interpolated at 1/2 or 1/4 resolution first (smooth there), then
    # upsampled linearly: most of the cost is output pixels.
    f = 4 if min(along, across) >= 16 else 2 if min(along, across) >= 8 else 1
    hs, ws = (h, w) if f == 1 else (-(-h // f) + 1, -(-w // f) + 1)
    if angle == 0.0:
        gw = int(np.ceil(ws * f / along)) + 2
        gh = int(np.ceil(hs * f / across)) + 2
        grid = rng.random((gh, gw), dtype=_F32) - np.float32(0.5)
        size = (max(hs, int(round(gh * across / f))), max(ws, int(round(gw * along / f))))
        out = pm.resize(grid, size, cubic)[:hs, :ws]
    else:
        c, s = float(pm.cos(angle)), float(pm.sin(angle))
        # Grid coordinates of the corners of the (upsampled) frame, to size the grid.
        xs, ys = np.array([0.0, ws * f, 0.0, ws * f]), np.array([0.0, 0.0, hs * f, hs * f])
        gu = (c * xs + s * ys) / along
        gv = (c * ys - s * xs) / across
        gw = int(np.ceil(gu.max() - gu.min())) + 4
        gh = int(np.ceil(gv.max() - gv.min())) + 4
        grid = rng.random((gh, gw), dtype=_F32) - np.float32(0.5)
        o = (f - 1) / 2  # low-resolution pixel X lies at full-resolution x = f X + o
        m = np.array([[c * f / along, s * f / along, (c + s) * o / along + 1.5 - gu.min()],
                      [-s * f / across, c * f / across, (c - s) * o / across + 1.5 - gv.min()]])
        out = pm.warp_affine(grid, m, (hs, ws), cubic)
    if f > 1:
        out = pm.resize(out, (hs * f, ws * f), cubic=False)
    return out[:h, :w]


def _fbm(rng: np.random.Generator, h: int, w: int, scale: float, octaves: int = 4,
         persistence: float = 0.5, aspect: float = 1.0, angle: float = 0.0) -> np.ndarray:
    """Multi-octave value noise with zero mean and unit standard deviation.

    ``scale`` is the largest feature size (pixels) along ``angle``; ``aspect`` is the
    ratio across/along (``aspect < 1`` gives streaks along ``angle``).
    """
    out = np.zeros((h, w), _F32)
    amp, size = 1.0, float(scale)
    for _ in range(octaves):
        if size * min(aspect, 1.0) < 0.75:
            break
        out += np.float32(amp) * _noise(rng, h, w, size, size * aspect, angle, cubic=size > 6)
        amp *= persistence
        size *= 0.5
    return _standardise(out)


def _standardise(a: np.ndarray) -> np.ndarray:
    """Zero-mean, unit-std float32 copy; a constant input gives zeros."""
    a = a - np.float32(a.mean())
    sd = float(a.std())
    return (a / np.float32(sd)) if sd > 1e-8 else a


def _grain(rng: np.random.Generator, h: int, w: int, sigma: float = 0.6) -> np.ndarray:
    """Per-pixel grain (uniform noise, slightly blurred), unit standard deviation."""
    g = rng.random((h, w), dtype=_F32)
    if sigma > 0:
        g = pm.gaussian_blur(g, sigma)
    return _standardise(g)


def _smoothstep(e0: float, e1: float, x: np.ndarray) -> np.ndarray:
    """Hermite ramp from 0 (x <= e0) to 1 (x >= e1); e1 < e0 gives a falling ramp."""
    t = np.clip((x - np.float32(e0)) * np.float32(1.0 / (e1 - e0)), 0.0, 1.0)
    return t * t * (np.float32(3.0) - np.float32(2.0) * t)


def _jitter(rng: np.random.Generator, rgb, value: float = 0.1, tint: float = 0.04) -> np.ndarray:
    """Random brightness (log-normal, std ``value``) and per-channel tint of a colour."""
    rgb = np.asarray(rgb, np.float64)
    rgb = rgb * pm.exp(rng.normal(0.0, value)) * pm.exp(rng.normal(0.0, tint, 3))
    return np.clip(rgb, 0.0, 1.0).astype(_F32)


def _lerp_rgb(c0, c1, t: float) -> np.ndarray:
    """Linear interpolation between two RGB colours."""
    c0, c1 = np.asarray(c0, np.float64), np.asarray(c1, np.float64)
    return (c0 + (c1 - c0) * t).astype(_F32)


def _planar(a) -> np.ndarray:
    """An RGB colour as a (3, 1, 1) array; planar images pass through."""
    a = np.asarray(a, _F32)
    return a.reshape(3, 1, 1) if a.ndim == 1 else a


def _paint(shade: np.ndarray, rgb) -> np.ndarray:
    """HxW shading times an RGB colour -> planar (3, H, W) image."""
    return _planar(rgb) * shade.astype(_F32, copy=False)


def _mix(a, b, t: np.ndarray) -> np.ndarray:
    """Per-pixel blend of two planar images or colours with weight t (HxW)."""
    a, b = _planar(a), _planar(b)
    return a + (b - a) * t


def _grad(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Central-difference gradient (d/dx, d/dy) per pixel; works for any image size."""
    a = a.astype(_F32, copy=False)
    return (cv2.Sobel(a, cv2.CV_32F, 1, 0, ksize=1, scale=0.5),
            cv2.Sobel(a, cv2.CV_32F, 0, 1, ksize=1, scale=0.5))


def _relief(height: np.ndarray, angle: float, strength: float) -> np.ndarray:
    """Cheap directional shading factor ``1 + strength * (slope facing the light)``."""
    gx, gy = _grad(height)
    return np.float32(1.0) + np.float32(strength) * (
        np.float32(-pm.cos(angle)) * gx + np.float32(-pm.sin(angle)) * gy)


def _finish(img: np.ndarray, h: int, w: int) -> np.ndarray:
    """Planar image -> clipped, contiguous float32 H x W x 3."""
    img = np.clip(np.broadcast_to(img, (3, h, w)), 0.0, 1.0).astype(_F32, copy=False)
    return cv2.merge([img[0], img[1], img[2]]).reshape(h, w, 3)


# --------------------------------------------------------------------------- #
# Terrain materials
# --------------------------------------------------------------------------- #
def _sand(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """Beige-tan sand: fine isotropic grain, sparse dark/bright grains, soft wind ripples."""
    base = _jitter(rng, _lerp_rgb((0.80, 0.70, 0.52), (0.70, 0.56, 0.38), rng.random()), 0.1, 0.03)
    period = rng.uniform(12.0, 34.0)
    u, _ = _rotated(h, w, rng.uniform(0.0, np.pi))
    warp = _fbm(rng, h, w, period * 4.0, octaves=2)
    phase = (u + warp * np.float32(period * 0.45)) * np.float32(2 * np.pi / period)
    ripple = pm.sin(phase) + np.float32(0.35) * pm.sin(2 * phase)  # asymmetric crests
    shade = (1.0 + np.float32(rng.uniform(0.02, 0.08)) * ripple
             + np.float32(rng.uniform(0.06, 0.10)) * _grain(rng, h, w, 0.55)
             + np.float32(0.04) * _fbm(rng, h, w, rng.uniform(60, 140), octaves=3))
    specks = _noise(rng, h, w, 1.3, cubic=False)
    shade *= 1.0 - 0.35 * _smoothstep(0.36, 0.46, specks)  # dark mineral grains
    bright = np.float32(0.12) * _smoothstep(-0.38, -0.46, specks)  # quartz glints
    return _finish(_paint(shade, base) + bright, h, w)


def _wood(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """Wooden planks: fibres and growth rings along a random direction, dark seams."""
    angle = rng.uniform(0.0, np.pi)
    light = _jitter(rng, _lerp_rgb((0.72, 0.52, 0.32), (0.45, 0.28, 0.15), rng.random()), 0.12, 0.04)
    dark = light * np.array([0.62, 0.55, 0.50], _F32)
    u, v = _rotated(h, w, angle)
    plank_w = np.float32(rng.uniform(28.0, 80.0))
    plank_len = np.float32(rng.uniform(120.0, 480.0))
    pidx = np.floor(v / plank_w)
    vfrac = v - pidx * plank_w
    pidx = (pidx - pidx.min()).astype(np.intp)
    n = int(pidx.max()) + 1
    tone = np.take(rng.uniform(0.82, 1.15, n).astype(_F32), pidx)
    ring_phase = np.take(rng.uniform(0, 1, n).astype(_F32), pidx)
    u_off = np.take(rng.uniform(0, plank_len, n).astype(_F32), pidx)
    ring_period = np.float32(rng.uniform(5.0, 14.0))
    # Growth rings: stripes along the grain that wander slowly; cubed -> thin latewood.
    wobble = _fbm(rng, h, w, rng.uniform(60, 160), octaves=3, aspect=0.25, angle=angle)
    rings = 0.5 + 0.5 * pm.sin(np.float32(2 * np.pi) * (vfrac / ring_period + ring_phase
                                                         + wobble * np.float32(0.9)))
    rings = rings * rings * rings
    fibres = _noise(rng, h, w, rng.uniform(40, 120), rng.uniform(0.8, 1.8), angle, cubic=False)
    fibres += 0.5 * _noise(rng, h, w, rng.uniform(10, 25), 0.9, angle, cubic=False)
    mix = np.clip(0.75 * rings + 0.6 * fibres, 0.0, 1.0)
    shade = tone * (1.0 + 0.18 * fibres)
    if rng.random() < 0.85:  # plank seams (long edges) and butt joints (short edges)
        edge_v = np.minimum(vfrac, plank_w - vfrac)
        edge_u = _fmod(u + u_off, plank_len)
        edge_u = np.minimum(edge_u, plank_len - edge_u)
        shade *= 0.25 + 0.75 * _smoothstep(0.4, 1.8, np.minimum(edge_v, edge_u))
    return _finish(_mix(light, dark, mix) * shade, h, w)


def _voronoi(rng: np.random.Generator, h: int, w: int, cell: float, jitter: float = 0.8,
             warp: float = 0.25) -> tuple[np.ndarray, np.ndarray, int]:
    """Irregular cells: (label map, distance to the nearest cell border, label count).

    Seeds sit on a jittered grid; nearest-seed labels come from
    ``cv2.distanceTransformWithLabels`` and are domain-warped by smooth noise so
    that borders are not straight; border distance is an exact Euclidean distance
    transform (``pm.distance_to_zero``).
    """
    # Seeds are placed on a canvas padded by one cell (so that border cells are
    # whole) at half resolution; the nearest-neighbour remap back to full
    # resolution also applies the smooth domain warp.
    pad = float(np.ceil(cell))
    ch, cw = int(np.ceil((h + 2 * pad) / 2)), int(np.ceil((w + 2 * pad) / 2))
    gy = int(np.ceil(2 * ch / cell)) + 1
    gx = int(np.ceil(2 * cw / cell)) + 1
    py = (np.arange(gy)[:, None] + jitter * (rng.random((gy, gx)) - 0.5)) * (cell / 2)
    px = (np.arange(gx)[None, :] + jitter * (rng.random((gy, gx)) - 0.5)) * (cell / 2)
    seeds = np.full((ch, cw), 255, np.uint8)
    rows = np.clip(py.ravel(), 0, ch - 1).astype(np.intp)
    cols = np.clip(px.ravel(), 0, cw - 1).astype(np.intp)
    seeds[rows, cols] = 0
    _, labels = cv2.distanceTransformWithLabels(seeds, cv2.DIST_L2, 5,
                                                labelType=cv2.DIST_LABEL_PIXEL)
    n = int(labels.max()) + 1
    x, y = _coords(h, w)
    mx = np.broadcast_to((x + np.float32(pad)) * np.float32(0.5), (h, w))
    my = np.broadcast_to((y + np.float32(pad)) * np.float32(0.5), (h, w))
    if warp > 0:
        amp = np.float32(0.5 * warp * cell)
        mx = mx + amp * _fbm(rng, h, w, cell * 2.0, octaves=2)
        my = my + amp * _fbm(rng, h, w, cell * 2.0, octaves=2)
    labels = cv2.remap(labels.astype(_F32), np.ascontiguousarray(mx), np.ascontiguousarray(my),
                       cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE).astype(np.intp)
    border = np.zeros((h, w), bool)
    border[:, 1:] |= labels[:, 1:] != labels[:, :-1]
    border[1:, :] |= labels[1:, :] != labels[:-1, :]
    if not border.any():
        return labels, np.full((h, w), cell, _F32), n
    dist = pm.distance_to_zero(~border)
    return labels, pm.gaussian_blur(dist, 0.8), n  # blur hides the pixel staircase


def _stone(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """Grey stones: Voronoi cobbles/rocks with dark cracks and per-stone shade."""
    cell = rng.uniform(16.0, 42.0)
    labels, dist, n = _voronoi(rng, h, w, cell, jitter=0.85, warp=rng.uniform(0.06, 0.16))
    grey = rng.uniform(0.45, 0.66)
    base = _jitter(rng, (grey * 1.02, grey, grey * 0.93), 0.05, 0.02)  # warm grey
    tone = np.take(rng.uniform(0.7, 1.2, n).astype(_F32), labels)
    tint = 1.0 + rng.normal(0.0, 0.015, (3, n)).astype(_F32)
    texture = 1.0 + 0.08 * _grain(rng, h, w, 0.7) + 0.06 * _fbm(rng, h, w, cell * 0.6, octaves=3)
    if rng.random() < 0.6:
        # Rounded cobbles: dome height, lit from one side, dark gaps between stones.
        gap = rng.uniform(1.0, 2.5)
        dome = np.sqrt(_smoothstep(gap * 0.5, gap + cell * 0.35, dist))
        shade = (0.55 + 0.45 * dome) * _relief(dome * np.float32(cell * 0.3),
                                               rng.uniform(0, 2 * np.pi), 0.6)
        crack = _smoothstep(gap * 0.4, gap, dist)
    else:
        # Flat rock / flagstones: thin dark cracks only.
        shade = np.float32(1.0)
        crack = _smoothstep(0.3, rng.uniform(1.2, 2.2), dist)
    shade = shade * tone * texture * (0.2 + 0.8 * crack)
    img = _paint(shade, base) * np.stack([np.take(tint[c], labels) for c in range(3)])
    return _finish(img, h, w)


def _metal(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """Bluish-grey brushed metal with specular bands; optional rivets or diamond plate."""
    angle = rng.uniform(0.0, np.pi) if rng.random() < 0.5 else rng.normal(0.0, 0.15)
    grey = rng.uniform(0.5, 0.75)
    base = _jitter(rng, (grey * 0.90, grey * 0.96, grey * 1.07), 0.06, 0.015)  # cool grey
    brushed = _noise(rng, h, w, rng.uniform(80, 300), rng.uniform(0.6, 1.1), angle, cubic=False)
    brushed += 0.6 * _noise(rng, h, w, rng.uniform(15, 40), 0.7, angle, cubic=False)
    bands = _fbm(rng, h, w, rng.uniform(400, 900), octaves=2, aspect=rng.uniform(0.05, 0.15),
                 angle=angle)
    shade = 0.85 + rng.uniform(0.16, 0.28) * brushed + rng.uniform(0.06, 0.14) * bands
    kind = rng.choice(3, p=[0.4, 0.3, 0.3])  # 0 plain, 1 rivets, 2 diamond plate
    height = None
    if kind == 1:
        spacing = np.float32(rng.uniform(28.0, 64.0))
        radius = rng.uniform(2.0, 4.0)
        x, y = _coords(h, w)
        ox, oy = rng.uniform(0, spacing, 2)
        fx = _fmod(x + np.float32(ox), spacing) - spacing / 2
        fy = _fmod(y + np.float32(oy), spacing) - spacing / 2
        r2 = (fx * fx + fy * fy) * np.float32(1.0 / (radius * radius))
        height = np.sqrt(np.clip(1.0 - r2, 0.0, 1.0)) * np.float32(radius)
        # Panel seams every few rivet columns.
        period = spacing * np.float32(rng.integers(2, 5))
        sx = _fmod(x + np.float32(ox) + spacing / 2, period)
        shade = shade * (0.45 + 0.55 * _smoothstep(0.3, 1.5, np.minimum(sx, period - sx)))
    elif kind == 2:
        pitch = np.float32(rng.uniform(12.0, 24.0))
        a, b = _rotated(h, w, rng.uniform(0, np.pi / 2) + np.pi / 4)
        a, b = a / pitch, b / pitch
        ia, ib = np.floor(a), np.floor(b)
        fa, fb = a - ia - 0.5, b - ib - 0.5
        odd = ((ia + ib).astype(np.int32) & 1).astype(bool)
        la, lb = np.float32(1 / (0.42 * 0.42)), np.float32(1 / (0.11 * 0.11))
        fa2, fb2 = fa * fa, fb * fb
        r2 = np.where(odd, fa2 * la + fb2 * lb, fa2 * lb + fb2 * la)
        height = np.sqrt(np.clip(1.0 - r2, 0.0, 1.0)) * (pitch * np.float32(0.15))
    if height is not None:
        height = pm.gaussian_blur(height, 0.7)
        shade = shade * _relief(height, rng.uniform(0, 2 * np.pi), 0.9)
    return _finish(_paint(shade, base), h, w)


def _asphalt(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """Dark grey asphalt: speckled aggregate, stains, optional painted lane line."""
    grey = rng.uniform(0.17, 0.34)
    base = _jitter(rng, (grey, grey, grey * 1.02), 0.05, 0.02)
    grain = _grain(rng, h, w, 0.6)
    shade = 1.0 + 0.18 * grain + 0.05 * _fbm(rng, h, w, rng.uniform(60, 160), octaves=3)
    # Aggregate chips: small bright and dark specks of about 2 px.
    chips = _noise(rng, h, w, rng.uniform(1.4, 2.4), cubic=False)
    dark_chip = _smoothstep(-0.32, -0.44, chips)
    shade *= 1.0 - 0.5 * dark_chip
    chip_rgb = _jitter(rng, (0.62, 0.6, 0.57), 0.1, 0.03)
    img = _mix(_paint(shade, base), chip_rgb,
               _smoothstep(0.30, 0.42, chips) * np.float32(rng.uniform(0.5, 0.9)))
    if rng.random() < 0.5:  # painted lane line, solid or dashed, worn
        u, v = _rotated(h, w, rng.uniform(0, np.pi))
        half = rng.uniform(3.0, 10.0)
        lo, hi = float(v.min()), float(v.max())
        centre = np.float32(rng.uniform(lo + half, hi - half) if hi - lo > 2 * half else (lo + hi) / 2)
        line = _smoothstep(-1.0, 0.5, np.float32(half) - np.abs(v - centre))
        if rng.random() < 0.5:
            dash = rng.uniform(40, 120)
            phase = _fmod(u + np.float32(rng.uniform(0, dash)), dash)
            line = line * _smoothstep(0.0, 1.5, np.float32(dash * 0.55) - phase)
        paint = (0.92, 0.92, 0.88) if rng.random() < 0.6 else (0.92, 0.76, 0.22)
        wear = np.clip(0.85 + 0.35 * _fbm(rng, h, w, 8, octaves=2), 0.0, 1.0)
        paint_img = _paint(1.0 + 0.05 * grain, _jitter(rng, paint, 0.05, 0.02))
        img = _mix(img, paint_img, line * wear * (1.0 - 0.6 * dark_chip))
    return _finish(img, h, w)


def _grass(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """Grass: thousands of thin short blades leaning around vertical, mixed greens."""
    hue = rng.random()
    dark = _jitter(rng, _lerp_rgb((0.08, 0.20, 0.05), (0.16, 0.18, 0.06), hue), 0.12, 0.05)
    green = _jitter(rng, _lerp_rgb((0.25, 0.55, 0.12), (0.42, 0.58, 0.18), hue), 0.12, 0.05)
    straw = _jitter(rng, (0.62, 0.60, 0.30), 0.1, 0.04)
    soil = _finish(_paint(1.0 + 0.25 * _fbm(rng, h, w, 40, octaves=3), dark), h, w)
    # Blades are drawn anti-aliased on an 8-bit canvas (fast in OpenCV), back layers
    # darker than front layers; 2 fractional bits of sub-pixel precision.
    img = np.rint(soil * 255.0).astype(np.uint8)
    lean = rng.normal(0.0, 0.25)
    length = rng.uniform(7.0, 18.0)
    n_layers = 6
    n = n_layers * max(1, int(h * w / rng.uniform(11.0, 17.0)) // n_layers)
    x0 = rng.uniform(-2, w + 2, n)
    y0 = rng.uniform(0, h + length, n)
    ang = lean + rng.normal(0.0, 0.3, n)
    ln = length * rng.uniform(0.6, 1.3, n)
    pts = np.stack([x0, y0, x0 + ln * pm.sin(ang), y0 - ln * pm.cos(ang)], 1)
    pts = np.round(pts * 4).astype(np.int32).reshape(n_layers, -1, 2, 2)
    dry = rng.uniform(0.0, 0.3)
    for k in range(n_layers):
        tip = _lerp_rgb(green, straw, dry * rng.random())
        col = _lerp_rgb(dark, tip, 0.35 + 0.65 * (k + 1) / n_layers) * rng.uniform(0.85, 1.15)
        colour = tuple(float(c) for c in np.clip(col * 255.0, 0, 255))
        cv2.polylines(img, pts[k], False, colour, 1, cv2.LINE_AA, 2)
    return (img.astype(_F32) / np.float32(255.0)).reshape(h, w, 3)


# --------------------------------------------------------------------------- #
# Distractors / background
# --------------------------------------------------------------------------- #
def _sky(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """Sky: smooth zenith-to-horizon gradient with soft clouds (or overcast)."""
    _, y = _coords(h, w)
    if rng.random() < 0.25:  # overcast
        g = rng.uniform(0.6, 0.85)
        zenith = _jitter(rng, (g * 0.9, g * 0.93, g), 0.05, 0.02)
        horizon = _jitter(rng, (g, g, g), 0.05, 0.02)
    else:
        zenith = _jitter(rng, (0.22, 0.42, 0.82), 0.12, 0.06)
        horizon = _jitter(rng, (0.70, 0.80, 0.93), 0.06, 0.03)
    t = pm.power(y / np.float32(max(h - 1, 1)), rng.uniform(0.6, 1.6))
    img = _mix(zenith, horizon, t)  # (3, H, 1): broadcast along rows
    clouds = _fbm(rng, h, w, rng.uniform(80, 260), octaves=5, persistence=0.55,
                  aspect=rng.uniform(0.4, 1.0))
    cover = rng.uniform(-0.6, 1.2)
    mask = _smoothstep(cover, cover + rng.uniform(0.6, 1.4), clouds) * np.float32(rng.uniform(0.6, 1.0))
    underside = 0.78 + 0.22 * _smoothstep(-1.5, 1.5, clouds + 0.5 * _fbm(rng, h, w, 30, 2))
    cloud = _paint(underside, _jitter(rng, (0.97, 0.97, 0.98), 0.04, 0.01))
    return _finish(_mix(img, cloud, mask), h, w)


def _foliage(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """Foliage: three overlapping layers of rounded leaf blobs over dark gaps."""
    leaf = rng.uniform(4.0, 10.0)
    img = _planar(_jitter(rng, (0.04, 0.08, 0.03), 0.2, 0.05))
    green = _jitter(rng, _lerp_rgb((0.20, 0.42, 0.12), (0.45, 0.50, 0.15), rng.random()), 0.12, 0.06)
    for k in range(3):
        blobs = _noise(rng, h, w, leaf * rng.uniform(0.8, 1.3))
        t = rng.uniform(0.02, 0.12)
        mask = _smoothstep(t, t + 0.06, blobs)
        vein = 1.0 + 0.12 * _fbm(rng, h, w, leaf * 0.5, octaves=2)
        leaf_shade = (0.45 + 0.3 * k + 1.2 * np.clip(blobs - t, 0.0, 0.5)) * vein
        col = green * (rng.uniform(0.85, 1.15) * (1.0 + rng.normal(0, 0.05, 3))).astype(_F32)
        img = _mix(img, _paint(leaf_shade, col), mask)
    return _finish(img, h, w)


def _brick(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """Brick wall: running-bond rows of red-brown bricks with light mortar joints."""
    bh = np.float32(rng.uniform(9.0, 22.0))
    bw = np.float32(bh * rng.uniform(2.1, 3.2))
    mortar = rng.uniform(0.8, 2.2)
    u, v = _rotated(h, w, rng.normal(0.0, 0.04))
    v = v + np.float32(rng.uniform(0, bh))
    u = u + np.float32(rng.uniform(0, bw))
    row = np.floor(v / bh)
    us = u + (row - 2 * np.floor(row / 2)) * (bw / 2)  # odd rows shifted half a brick
    col = np.floor(us / bw)
    fy = v - row * bh
    fx = us - col * bw
    edge = np.minimum(np.minimum(fx, bw - fx), np.minimum(fy, bh - fy))
    brick_mask = _smoothstep(mortar * 0.5, mortar * 0.5 + 1.0, edge)
    ri = (row - row.min()).astype(np.intp)
    ci = (col - col.min()).astype(np.intp)
    ncol = int(ci.max()) + 1
    tone = np.take(rng.uniform(0.75, 1.2, (int(ri.max()) + 1) * ncol).astype(_F32), ri * ncol + ci)
    base = _jitter(rng, _lerp_rgb((0.58, 0.24, 0.16), (0.62, 0.42, 0.30), rng.random()), 0.12, 0.05)
    mortar_rgb = _jitter(rng, (0.68, 0.66, 0.61), 0.08, 0.03)
    grain = _grain(rng, h, w, 0.8)
    bricks = _paint(tone * (1.0 + 0.08 * grain + 0.06 * _fbm(rng, h, w, 10, 2)), base)
    return _finish(_mix(_paint(1.0 + 0.06 * grain, mortar_rgb), bricks, brick_mask), h, w)


def _water(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """Water: dark blue-green body, horizontal ripples, sky reflection and glints."""
    _, y = _coords(h, w)
    deep = _jitter(rng, (0.05, 0.18, 0.26), 0.2, 0.08)
    sky = _jitter(rng, (0.45, 0.58, 0.68), 0.1, 0.04)
    t = (1.0 - y / np.float32(max(h - 1, 1))) * np.float32(rng.uniform(0.3, 0.8))
    waves = _fbm(rng, h, w, rng.uniform(15.0, 50.0), octaves=3, aspect=rng.uniform(0.12, 0.3))
    slope = _grad(waves)[1]
    img = _mix(deep, sky, t) * (1.0 + np.float32(rng.uniform(1.0, 2.5)) * slope)
    glint = _smoothstep(0.15, 0.35, slope) * np.float32(rng.uniform(0.3, 0.8))
    return _finish(_mix(img, sky * 1.4, glint), h, w)


def _concrete(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """Concrete: light grey, soft mottling, tiny pores, optional expansion joints."""
    g = rng.uniform(0.55, 0.75)
    base = _jitter(rng, (g, g * 0.99, g * 0.95), 0.05, 0.02)
    shade = (1.0 + 0.06 * _fbm(rng, h, w, rng.uniform(60, 200), octaves=4, persistence=0.6)
             + 0.035 * _grain(rng, h, w, 0.8))
    shade *= 1.0 - 0.35 * _smoothstep(0.38, 0.46, _noise(rng, h, w, 1.6, cubic=False))  # pores
    if rng.random() < 0.6:
        spacing = np.float32(rng.uniform(90.0, 240.0))
        u, v = _rotated(h, w, rng.normal(0, 0.05))
        ju = _fmod(u + np.float32(rng.uniform(0, spacing)), spacing)
        jv = _fmod(v + np.float32(rng.uniform(0, spacing)), spacing)
        d = np.minimum(np.minimum(ju, spacing - ju), np.minimum(jv, spacing - jv))
        shade *= 0.5 + 0.5 * _smoothstep(0.5, 2.0, d)
    return _finish(_paint(shade, base), h, w)


def _fabric(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """Woven fabric: over-under thread pattern, dyed colour, optional stripes, soft folds."""
    pitch = np.float32(rng.uniform(2.5, 6.0))
    u, v = _rotated(h, w, rng.uniform(0, np.pi))
    a, b = u / pitch, v / pitch
    over = ((np.floor(a) + np.floor(b)).astype(np.int32) & 1).astype(bool)
    pi = np.float32(np.pi)
    weave = np.abs(pm.sin(pi * np.where(over, b, a)))  # thread bulges
    dye = _lerp_rgb((0.5, 0.5, 0.5), rng.random(3), rng.uniform(0.2, 0.8)) * rng.uniform(0.35, 1.0)
    c1 = np.clip(dye, 0.04, 0.95).astype(_F32)
    c2 = _lerp_rgb(c1, rng.random(3) * 0.8, rng.uniform(0.3, 0.7)) if rng.random() < 0.5 else c1 * 0.7
    img = _planar(c1)
    if rng.random() < 0.4:  # striped or plaid dye pattern
        period = np.float32(rng.uniform(12, 40))
        stripes = (_fmod(u, period) < period / 2).astype(_F32)
        if rng.random() < 0.5:
            stripes = np.maximum(stripes, (_fmod(v, period) < period / 3).astype(_F32))
        img = _mix(c1, c2, stripes)
    shade = (0.7 + 0.3 * weave) * (1.0 + 0.15 * _fbm(rng, h, w, rng.uniform(60, 180), octaves=2))
    return _finish(img * shade, h, w)


def _earth(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """Bare earth: brown clumpy soil, moist dark patches, small pebbles."""
    base = _jitter(rng, _lerp_rgb((0.42, 0.30, 0.20), (0.30, 0.22, 0.15), rng.random()), 0.15, 0.05)
    clumps = _fbm(rng, h, w, rng.uniform(8, 18), octaves=3, persistence=0.6)
    moist = _smoothstep(0.0, 1.0, _fbm(rng, h, w, rng.uniform(60, 160), octaves=3))
    shade = (1.0 + 0.15 * clumps) * _relief(clumps, rng.uniform(0, 2 * np.pi), 0.5)
    shade = shade * (1.0 - 0.3 * moist) * (1.0 + 0.06 * _grain(rng, h, w, 0.6))
    pebbles = _noise(rng, h, w, rng.uniform(3.0, 6.0))
    peb = _paint(0.8 + 1.2 * np.clip(pebbles - 0.3, 0, 0.2), _jitter(rng, (0.55, 0.5, 0.45), 0.12, 0.04))
    return _finish(_mix(_paint(shade, base), peb, _smoothstep(0.30, 0.36, pebbles)), h, w)


def _plaster(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """Painted plaster wall: pale colour, subtle stucco relief, faint stains."""
    paint = _lerp_rgb((0.93, 0.91, 0.86), rng.random(3), rng.uniform(0.0, 0.35))
    base = _jitter(rng, paint * rng.uniform(0.7, 0.95), 0.06, 0.02)
    stucco = _fbm(rng, h, w, rng.uniform(3.0, 8.0), octaves=2)
    shade = _relief(stucco, rng.uniform(0, 2 * np.pi), rng.uniform(0.05, 0.15))
    shade = shade * (1.0 + 0.04 * _fbm(rng, h, w, rng.uniform(80, 250), octaves=3))
    return _finish(_paint(shade, base), h, w)


_RENDERERS: dict[str, Callable[[int, int, np.random.Generator], np.ndarray]] = {
    "sand": _sand,
    "wood": _wood,
    "stone": _stone,
    "metal": _metal,
    "asphalt": _asphalt,
    "grass": _grass,
    "sky": _sky,
    "foliage": _foliage,
    "brick": _brick,
    "water": _water,
    "concrete": _concrete,
    "fabric": _fabric,
    "earth": _earth,
    "plaster": _plaster,
}
assert tuple(_RENDERERS) == MATERIALS


# --------------------------------------------------------------------------- #
# Public API
# --------------------------------------------------------------------------- #
def render_material(name: str, height: int, width: int, rng: np.random.Generator) -> np.ndarray:
    """Render a new random instance of material ``name``: float32 HxWx3 in [0, 1]."""
    try:
        fn = _RENDERERS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown material {name!r}; expected one of {', '.join(MATERIALS)}") from None
    height, width = int(height), int(width)
    if height < 1 or width < 1:
        raise ValueError(f"height and width must be positive, got {height}x{width}")
    return fn(height, width, rng)


def apply_lighting(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Scene-level photometric variation of a float32 HxWx3 image in [0, 1].

    Applies a smooth illumination gradient, an optional soft cast shadow, an
    exposure change, a colour-temperature shift, a mild gamma and sensor noise.
    Returns float32 in [0, 1] with the input's shape.
    """
    img = np.asarray(image, dtype=_F32)
    if img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"expected an HxWx3 image, got shape {img.shape}")
    h, w = img.shape[:2]
    x, y = _coords(h, w)
    ang = rng.uniform(0, 2 * np.pi)
    cos_ang, sin_ang = float(pm.cos(ang)), float(pm.sin(ang))
    ramp = (np.float32(cos_ang / w) * x + np.float32(sin_ang / h) * y
            - np.float32(0.5 * (cos_ang + sin_ang)))
    illum = 1.0 + np.float32(rng.uniform(0.0, 0.5)) * ramp  # linear gradient, mean ~1
    shadow = np.zeros((h, w), _F32)
    if rng.random() < 0.5:  # soft cast shadow with a blurry, blobby outline
        n = _fbm(rng, h, w, max(h, w) * rng.uniform(0.25, 0.6), octaves=2)
        t = rng.uniform(-0.5, 0.8)
        shadow = _smoothstep(t, t + rng.uniform(0.1, 0.6), n) * np.float32(rng.uniform(0.25, 0.55))
    exposure = pm.exp(rng.normal(0.0, 0.15))
    temp = rng.uniform(-1.0, 1.0)  # > 0 warm, < 0 cool
    gains = (np.array([1.0 + 0.08 * temp, 1.0, 1.0 - 0.08 * temp]) * exposure).astype(_F32)
    lit = illum * (1.0 - shadow)
    blue = np.float32(0.06) * shadow  # shadows are lit by the bluish sky only
    factor = cv2.merge([lit * (gains[0] * (1.0 - blue)), lit * gains[1], lit * (gains[2] * (1.0 + blue))])
    out = np.clip(img * factor.reshape(h, w, 3), 0.0, 1.0)
    out = pm.unit_power(out, float(rng.uniform(0.85, 1.18)))
    sigma = rng.uniform(0.002, 0.015)  # zero-mean sensor noise (uniform, std = sigma)
    noise = rng.random(out.shape, dtype=_F32) - np.float32(0.5)
    out += noise * np.float32(sigma * np.sqrt(12.0))
    return np.clip(out, 0.0, 1.0)


def shade_height_field(height: np.ndarray, albedo: np.ndarray, light_direction: np.ndarray,
                       pixel_size: float, ambient: float = 0.25) -> np.ndarray:
    """Lambertian shading of a height field, so surface roughness shows in the image.

    ``height`` is HxW in the same length unit as ``pixel_size`` (the ground size of
    one pixel).  Axes: x along columns, y along rows, z up out of the image plane;
    ``light_direction`` (3,) points from the surface towards the light and is
    normalised here.  Normals come from ``np.gradient``; the intensity is
    ``ambient + (1 - ambient) * max(0, n . l)`` and the result is
    ``albedo * intensity`` (albedo HxWx3, HxW or an RGB triple), float32 in [0, 1].
    """
    z = np.asarray(height, dtype=np.float64)
    if z.ndim != 2:
        raise ValueError(f"height must be 2-D, got shape {z.shape}")
    if not pixel_size > 0:
        raise ValueError(f"pixel_size must be positive, got {pixel_size}")
    light = np.asarray(light_direction, dtype=np.float64).reshape(-1)
    norm = np.sqrt((light * light).sum()) if light.shape == (3,) else 0.0  # no BLAS: same bits everywhere
    if not norm > 0:
        raise ValueError(f"light_direction must be a non-zero 3-vector, got {light_direction!r}")
    lx, ly, lz = light / norm
    if min(z.shape) >= 2:
        dzdy, dzdx = np.gradient(z, float(pixel_size))
    else:  # degenerate strip: treat as flat along the missing axis
        dzdx = np.gradient(z, float(pixel_size), axis=1) if z.shape[1] > 1 else np.zeros_like(z)
        dzdy = np.gradient(z, float(pixel_size), axis=0) if z.shape[0] > 1 else np.zeros_like(z)
    # Unnormalised normal (-dz/dx, -dz/dy, 1).
    ndotl = (lz - lx * dzdx - ly * dzdy) / np.sqrt(1.0 + dzdx * dzdx + dzdy * dzdy)
    intensity = ambient + (1.0 - ambient) * np.maximum(ndotl, 0.0)
    alb = np.asarray(albedo, dtype=np.float64)
    if alb.ndim == 2:
        alb = alb[..., None]
    out = np.broadcast_to(alb, z.shape + (3,)) * intensity[..., None]
    return np.clip(out, 0.0, 1.0).astype(_F32)


def to_uint8(image: np.ndarray) -> np.ndarray:
    """Clip a [0, 1] float image and round it to uint8 [0, 255]."""
    return np.rint(np.clip(np.asarray(image, dtype=np.float64), 0.0, 1.0) * 255.0).astype(np.uint8)
