"""Float math whose result does not depend on the CPU's SIMD dispatch.

The synthetic datasets must have the same bytes on every x86 CPU: DVC hashes them. NumPy picks
AVX-512, AVX2 or SSE loops for its transcendental ufuncs at run time (exp, log, power, arccos,
float32 sin and cos, ...), OpenCV does the same in resize, warpAffine, GaussianBlur, pow and
distanceTransform, and glibc's libm (behind float64 np.sin / np.cos and Python's math module)
has an FMA variant it uses where the CPU has FMA: each variant rounds the last bits its own way.

The functions here are built from operations that IEEE 754 rounds exactly, the same in every
implementation: + - * /, sqrt, floor, rint, frexp, ldexp, comparisons, casts and gathers. Each
is its own NumPy call, so no compiler can fuse a multiply and an add into an FMA. The results
match NumPy's and OpenCV's to float precision (tests/data/test_dispatch_levels.py); only the
last bits differ, the same on every CPU.

Plumbing for the synthesizer (src/data/textures.py, src/data/synthetic/), not part of the
thesis method.
"""

from __future__ import annotations

import functools

import numpy as np

__all__ = ["sin", "cos", "exp", "log", "power", "unit_power", "resize", "gaussian_blur",
           "warp_affine", "sample", "distance_to_zero"]

# fdlibm's (Sun Microsystems, 1993) constants and minimax polynomials, evaluated as written there.
_TWO_OVER_PI = 6.36619772367581382433e-01
_PIO2 = (1.57079632673412561417e+00, 6.07710050630396597660e-11, 2.02226624871116645580e-21)  # 33+33+53 bits
_SIN = (-1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04,
        2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10)
_COS = (4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05,
        -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11)
_INV_LN2 = 1.44269504088896338700e+00
_LN2_HI, _LN2_LO = 6.93147180369123816490e-01, 1.90821492927058770002e-10
_EXP = (1.66666666666666019037e-01, -2.77777777770155933842e-03, 6.61375632143793436117e-05,
        -1.65339022054652515390e-06, 4.13813679705723846039e-08)
_LOG_EVEN = (3.999999999940941908e-01, 2.222219843214978396e-01, 1.531383769920937332e-01)
_LOG_ODD = (6.666666666666735130e-01, 2.857142874366239149e-01, 1.818357216161805012e-01,
            1.479819860511658591e-01)
_SQRT_HALF = 7.07106781186547524401e-01
_CUBIC_A = np.float32(-0.75)  # OpenCV's bicubic kernel


def _polynomial(z: np.ndarray, coefficients: tuple[float, ...]) -> np.ndarray:
    """c0 + c1 z + c2 z^2 + ... by Horner's rule."""
    out = np.full_like(z, coefficients[-1])
    for c in coefficients[-2::-1]:
        out = out * z + c
    return out


def _like(result: np.ndarray, x) -> np.ndarray:
    """float32 for float32 input, else float64; a NumPy scalar for a scalar input."""
    if np.asarray(x).dtype == np.float32:
        result = result.astype(np.float32)
    return result[()] if result.ndim == 0 else result


def _sine(x, quarter_turns: int) -> np.ndarray:
    """sin(x + quarter_turns pi/2) in float64, within about an ulp for |x| < 1e6: x = k pi/2 + r
    with |r| <= pi/4 (pi/2 in three parts, so that k pi/2 is exact), fdlibm's kernels on r."""
    x = np.asarray(x, np.float64)
    k = np.rint(x * _TWO_OVER_PI)
    r = ((x - k * _PIO2[0]) - k * _PIO2[1]) - k * _PIO2[2]
    z = r * r
    sin_r = r + (z * r) * _polynomial(z, _SIN)
    half = 0.5 * z
    w = 1.0 - half
    cos_r = w + (((1.0 - w) - half) + (z * z) * _polynomial(z, _COS))
    quadrant = (k.astype(np.int64) + quarter_turns) & 3
    out = np.where(quadrant & 1, cos_r, sin_r)
    return np.where(quadrant & 2, -out, out)


_TABLE_STEPS = 4096  # per turn; a power of two, so that a step index wraps with a bit mask


@functools.cache
def _sine_table() -> tuple[np.ndarray, np.ndarray]:
    """sin at every 1/_TABLE_STEPS turn (one more at the end) and the steps between them."""
    table = _sine(np.arange(_TABLE_STEPS + 1) * (2 * np.pi / _TABLE_STEPS), 0)
    return table, table[1:] - table[:-1]


def _sine_float32(x: np.ndarray, quarter_turns: int) -> np.ndarray:
    """sin(x + quarter_turns pi/2) of a float32 array by linear interpolation in _sine_table."""
    t = np.asarray(x, np.float64) * (_TABLE_STEPS / (2 * np.pi))
    steps = np.floor(t)
    index = (steps.astype(np.int64) + quarter_turns * (_TABLE_STEPS // 4)) & (_TABLE_STEPS - 1)
    table, step = _sine_table()
    return (np.take(table, index) + np.take(step, index) * (t - steps)).astype(np.float32)


def _sin_or_cos(x, quarter_turns: int):
    if np.asarray(x).dtype == np.float32:
        return _like(np.asarray(_sine_float32(x, quarter_turns)), x)
    return _like(_sine(x, quarter_turns), x)


def sin(x):
    """np.sin with the same bits on every CPU. float64 (and Python floats): within about an ulp.
    float32 (image-sized arrays of phases): float32 out, by linear interpolation in a table of
    4096 steps per turn, within 4e-7 of the exact value and ten times faster."""
    return _sin_or_cos(x, 0)


def cos(x):
    """np.cos with the same bits on every CPU; float32 and float64 as `sin`."""
    return _sin_or_cos(x, 1)


def exp(x):
    """np.exp with the same bits on every CPU, within about an ulp: x = k ln2 + r, |r| <= ln2/2,
    fdlibm's rational approximation of e^r, scaled by 2^k (ldexp is exact)."""
    v = np.clip(np.asarray(x, np.float64), -1100.0, 1100.0)     # beyond: 0 or inf anyway
    k = np.rint(v * _INV_LN2)
    hi = v - k * _LN2_HI                                          # exact: k ln2_hi has 53 bits
    lo = k * _LN2_LO
    r = hi - lo
    t = r * r
    c = r - t * _polynomial(t, _EXP)
    return _like(np.ldexp(1.0 - ((lo - (r * c) / (2.0 - c)) - hi), k.astype(np.int32)), x)


def log(x):
    """np.log with the same bits on every CPU, within about an ulp: x = 2^k m with m in
    [sqrt(1/2), sqrt(2)) (frexp is exact), then fdlibm's series of log(m) = 2 atanh(s)."""
    v = np.asarray(x, np.float64)
    m, k = np.frexp(v)
    low = m < _SQRT_HALF
    m = np.where(low, m * 2.0, m)
    k = (k - low).astype(np.float64)
    f = m - 1.0
    s = f / (2.0 + f)
    z = s * s
    w = z * z
    series = w * _polynomial(w, _LOG_EVEN) + z * _polynomial(w, _LOG_ODD)
    half_f2 = 0.5 * f * f
    out = k * _LN2_HI - ((half_f2 - (s * (half_f2 + series) + k * _LN2_LO)) - f)
    with np.errstate(invalid="ignore"):
        out = np.where(v > 0, out, np.where(v == 0, -np.inf, np.nan))
    return _like(np.where(v == np.inf, np.inf, out), x)


def power(x, exponent):
    """x ** exponent for x >= 0 (0 ** positive = 0) as exp(exponent * log x): within a few ulps,
    the same bits on every CPU. For large float32 images in [0, 1] `unit_power` is faster."""
    v = np.asarray(x, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = exp(np.asarray(exponent, np.float64) * log(v))
    return _like(np.asarray(np.where(v == 0, 0.0, out)), x)


def unit_power(x: np.ndarray, exponent: float, table_size: int = 1 << 14) -> np.ndarray:
    """float32 x ** exponent for x in [0, 1] (clipped), as cv2.pow but the same bits on every CPU:
    linear interpolation in a table of `power` at multiples of 1 / table_size (a power of two, so
    that the index and the fraction are exact). Within 2e-5 for exponents from 0.85 up (the
    error is largest in the first interval), far under a uint8 step."""
    grid = np.arange(table_size + 1, dtype=np.float64) / table_size
    table = power(grid, float(exponent)).astype(np.float32)
    step = table[1:] - table[:-1]
    t = np.clip(np.asarray(x, np.float32), 0.0, 1.0) * np.float32(table_size)
    index = np.minimum(t.astype(np.int32), table_size - 1)
    return np.take(table, index) + np.take(step, index) * (t - index.astype(np.float32))


# --------------------------------------------------------------------------- #
# Interpolation and filtering, as plain sums of gathered arrays times weights.
# --------------------------------------------------------------------------- #
def _cubic_weights(t: np.ndarray) -> tuple[np.ndarray, ...]:
    """OpenCV's bicubic weights (A = -0.75) of the taps at -1, 0, 1, 2 for fractions t (float32)."""
    a, one = _CUBIC_A, np.float32(1.0)
    t1, u = t + one, one - t
    w0 = ((a * t1 - 5 * a) * t1 + 8 * a) * t1 - 4 * a
    w1 = ((a + 2) * t - (a + 3)) * t * t + one
    w2 = ((a + 2) * u - (a + 3)) * u * u + one
    return w0, w1, w2, one - w0 - w1 - w2


@functools.lru_cache(maxsize=1024)
def _resize_taps(src: int, dst: int, cubic: bool) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
    """Source indices and weights of each output position along one axis, as cv2.resize: pixel
    centres aligned (x_src = (x_dst + 0.5) src / dst - 0.5, in float32), taps outside the image
    clamped to its edge; linear: outside the first / last pixel centre, the edge pixel alone.
    Cached (read-only arrays): the same sizes come back often."""
    position = ((np.arange(dst) + 0.5) * (1.0 / (dst / src)) - 0.5).astype(np.float32)
    base = np.floor(position)
    t = position - base
    base = base.astype(np.intp)
    if cubic:
        offsets, weights = (-1, 0, 1, 2), _cubic_weights(t)
    else:
        edge = (base < 0) | (base >= src - 1)
        t = np.where(edge, np.float32(0.0), t)
        base = np.clip(base, 0, src - 1)
        offsets, weights = (0, 1), (np.float32(1.0) - t, t)
    indices = tuple(np.minimum(np.maximum(base + o, 0), src - 1) for o in offsets)
    for array in (*indices, *weights):
        array.flags.writeable = False
    return indices, weights


def _weighted_sum(a: np.ndarray, axis: int, indices: tuple[np.ndarray, ...], weights: tuple[np.ndarray, ...]
                  ) -> np.ndarray:
    """sum_k weights[k] * a[indices[k]] along `axis`, in tap order."""
    shape = (-1, 1) if axis == 0 else (1, -1)
    out = None
    for index, weight in zip(indices, weights, strict=True):
        term = np.take(a, index, axis=axis) * weight.astype(a.dtype, copy=False).reshape(shape)
        out = term if out is None else out + term
    return out


def resize(image: np.ndarray, shape: tuple[int, int], cubic: bool = True) -> np.ndarray:
    """A 2-D float32 / float64 image resized to `shape` (rows, cols): cv2.resize with INTER_CUBIC
    (or INTER_LINEAR), to float precision, the same bits on every CPU. Columns first, then rows."""
    a = np.asarray(image)
    rows, cols = shape
    if a.shape[1] != cols:
        a = _weighted_sum(a, 1, *_resize_taps(a.shape[1], cols, cubic))
    if a.shape[0] != rows:
        a = _weighted_sum(a, 0, *_resize_taps(a.shape[0], rows, cubic))
    return a.copy() if a is image else a


def _reflect101(index: np.ndarray, n: int) -> np.ndarray:
    """Indices mirrored into [0, n) without repeating the edge (OpenCV's BORDER_REFLECT_101)."""
    if n == 1:
        return np.zeros_like(index)
    if index.min() >= 0 and index.max() < n:
        return index
    index = np.abs(index) % (2 * n - 2)
    return (n - 1) - np.abs((n - 1) - index)


def gaussian_blur(image: np.ndarray, sigma: float) -> np.ndarray:
    """cv2.GaussianBlur(image, (0, 0), sigma) of a 2-D float image, to float precision and the
    same bits on every CPU: OpenCV's kernel (2 round(4 sigma) + 1 taps) and border
    (BORDER_REFLECT_101), rows first, each pass a sum of shifted copies times weights."""
    a = np.asarray(image)
    radius = (int(round(sigma * 8 + 1)) | 1) // 2
    if radius == 0:
        return a.copy()
    offsets = np.arange(-radius, radius + 1, dtype=np.float64)
    kernel = exp(offsets * offsets * (-0.5 / (sigma * sigma)))
    kernel = (kernel * (1.0 / kernel.sum())).astype(a.dtype)
    for axis in (1, 0):
        n = a.shape[axis]
        pad = [(0, 0), (0, 0)]
        pad[axis] = (radius, radius)
        padded = np.moveaxis(np.pad(a, pad, mode="reflect"), axis, 0)
        out = padded[radius:radius + n] * kernel[radius]
        for k in range(radius):
            out = out + (padded[k:k + n] + padded[2 * radius - k:2 * radius - k + n]) * kernel[k]
        a = np.moveaxis(out, 0, axis)
    return np.ascontiguousarray(a)


def warp_affine(image: np.ndarray, matrix: np.ndarray, shape: tuple[int, int], cubic: bool = True
                ) -> np.ndarray:
    """out[y, x] = image sampled at matrix @ (x, y, 1), bicubic (or bilinear), BORDER_REFLECT_101:
    cv2.warpAffine(image, matrix, (cols, rows), flags=INTER_CUBIC | WARP_INVERSE_MAP, ...) without
    its 1/32-pixel rounding of the position, the same bits on every CPU. 2-D float image."""
    m = np.asarray(matrix, np.float64)
    rows, cols = shape
    x = np.arange(cols, dtype=np.float64)[None, :]
    y = np.arange(rows, dtype=np.float64)[:, None]
    return sample(image, m[0, 0] * x + (m[0, 1] * y + m[0, 2]), m[1, 0] * x + (m[1, 1] * y + m[1, 2]), cubic)


def sample(image: np.ndarray, sx: np.ndarray, sy: np.ndarray, cubic: bool = True) -> np.ndarray:
    """out[i] = the 2-D float `image` at the float64 pixel position (sx[i], sy[i]), bicubic (OpenCV's
    kernel) or bilinear, BORDER_REFLECT_101 outside; the same bits on every CPU (no FMA, no
    dispatched kernel: products and sums in a fixed order)."""
    a = np.asarray(image)
    fx, fy = np.floor(sx), np.floor(sy)
    tx, ty = (sx - fx).astype(np.float32), (sy - fy).astype(np.float32)
    fx, fy = fx.astype(np.intp), fy.astype(np.intp)
    if cubic:
        offsets, wx, wy = (-1, 0, 1, 2), _cubic_weights(tx), _cubic_weights(ty)
    else:
        one = np.float32(1.0)
        offsets, wx, wy = (0, 1), (one - tx, tx), (one - ty, ty)
    height, width = a.shape
    flat = a.ravel()
    inside = (fx.min() + offsets[0] >= 0 and fx.max() + offsets[-1] < width
              and fy.min() + offsets[0] >= 0 and fy.max() + offsets[-1] < height)
    if inside:      # one flat index, the taps at fixed offsets from it
        base = fy * width + fx
        rows = [j * width for j in offsets]
        columns = list(offsets)
    else:
        base = 0
        rows = [_reflect101(fy + j, height) * width for j in offsets]
        columns = [_reflect101(fx + i, width) for i in offsets]
    out = None
    for row, wj in zip(rows, wy, strict=True):
        line = None
        for column, wi in zip(columns, wx, strict=True):
            term = np.take(flat, base + (row + column)) * wi.astype(a.dtype, copy=False)
            line = term if line is None else line + term
        term = line * wj.astype(a.dtype, copy=False)
        out = term if out is None else out + term
    return out


def distance_to_zero(mask: np.ndarray) -> np.ndarray:
    """float32 Euclidean distance of every pixel to the nearest zero pixel of `mask`: exact
    (scipy.ndimage.distance_transform_edt, integer offsets and one sqrt), where
    cv2.distanceTransform's SIMD passes round differently by CPU."""
    from scipy import ndimage

    return ndimage.distance_transform_edt(np.asarray(mask) != 0).astype(np.float32)
