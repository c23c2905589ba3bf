"""Tests of the depth -> roughness ground truth (thesis App. D.2)."""

import numpy as np
import pytest

from src.data.roughness import _knn_indices, _smallest_eigenvectors, back_project, roughness_map


def intrinsics(fx=20.0, fy=22.0, cx=7.3, cy=5.6):
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def cloud_by_hand(depth, K):
    """Valid mask and (N, 3) points, written pixel by pixel from the thesis' formulas."""
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    mask = np.zeros(depth.shape, bool)
    pts = []
    for v in range(depth.shape[0]):
        for u in range(depth.shape[1]):
            z = float(depth[v, u])
            if np.isfinite(z) and z > 0:
                mask[v, u] = True
                pts.append(((u - cx) * z / fx, (v - cy) * z / fy, z))
    return mask, np.array(pts, dtype=np.float64).reshape(-1, 3)


def brute_force(points, k):
    """Roughness of each point and whether its k-neighbour set is unambiguous (no tie at rank k)."""
    dist = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=-1)
    order = np.argsort(dist, axis=1, kind="stable")
    ranked = np.take_along_axis(dist, order, axis=1)
    if len(points) > k:
        clear = ranked[:, k] - ranked[:, k - 1] > 1e-9 * ranked[:, k]
    else:
        clear = np.ones(len(points), bool)
    rough = np.empty(len(points))
    for i, p in enumerate(points):
        nbrs = points[order[i, :k]]
        centroid = nbrs.mean(axis=0)
        cov = (nbrs - centroid).T @ (nbrs - centroid) / k
        normal = np.linalg.eigh(cov)[1][:, 0]
        rough[i] = abs(normal @ (p - centroid))
    return rough, clear


def random_patch(rng, shape=(12, 15), n_bad=10):
    v, u = np.indices(shape)
    depth = 1.2 + 0.05 * np.sin(u / 3.0 + rng.uniform(0, 6)) + 0.03 * v / shape[0]
    depth = depth + 0.004 * rng.standard_normal(shape)
    bad = rng.choice(depth.size, n_bad, replace=False)
    depth.flat[bad] = rng.choice([0.0, -0.5, np.nan, np.inf, -np.inf], n_bad)
    return depth


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("k", [3, 9, 14])
def test_matches_brute_force(seed, k):
    rng = np.random.default_rng(seed)
    depth = random_patch(rng)
    K = intrinsics(fx=rng.uniform(15, 30), fy=rng.uniform(15, 30))
    out = roughness_map(depth, K, k=k)

    mask, pts = cloud_by_hand(depth, K)
    ref, clear = brute_force(pts, k)
    assert np.array_equal(np.isnan(out), ~mask)
    assert clear.mean() > 0.95  # continuous random depth: ties are (practically) absent
    # atol: k = 3 points always span their plane exactly (true roughness 0), so
    # only rounding is compared there; 1e-12 of the depth is far below any roughness.
    np.testing.assert_allclose(out[mask][clear], ref[clear], rtol=1e-9, atol=1e-12 * np.nanmedian(pts[:, 2]))


def test_back_project_formula():
    K = intrinsics(fx=40.0, fy=25.0, cx=3.5, cy=1.25)
    depth = np.arange(1.0, 31.0).reshape(5, 6)  # 5 rows (v), 6 columns (u)
    depth[2, 4] = 0.0
    cloud = back_project(depth, K)
    assert cloud.shape == (5, 6, 3) and cloud.dtype == np.float64
    v, u = 3, 5
    z = depth[v, u]
    np.testing.assert_allclose(cloud[v, u], [(u - 3.5) * z / 40.0, (v - 1.25) * z / 25.0, z], rtol=1e-15)
    assert np.isnan(cloud[2, 4]).all()
    mask, pts = cloud_by_hand(depth, K)
    np.testing.assert_allclose(cloud[mask], pts, rtol=1e-15)


def plane_depth(shape, K, normal, offset):
    """Depth seen through K of the plane {X : normal . X = offset}: z = offset / (normal . ray)."""
    v, u = np.indices(shape, dtype=np.float64)
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones(shape)], axis=-1)
    return offset / (rays @ np.asarray(normal, dtype=np.float64))


@pytest.mark.parametrize("normal", [(0.0, 0.0, 1.0), (0.3, -0.2, 1.0), (-0.5, 0.4, 0.8)])
def test_plane_has_zero_roughness(normal):
    K = intrinsics()
    depth = plane_depth((14, 16), K, normal, offset=1.5)
    assert np.all(depth > 0)
    out = roughness_map(depth, K)
    assert np.isfinite(out).all()
    assert np.abs(out).max() < 1e-9 * np.median(depth)


@pytest.mark.parametrize("normal", [(0.3, 0.1, 1.0), (0.7, -0.5, 1.0), (-0.2, 0.9, 0.6)])
def test_a_tilted_plane_is_flat_to_float64_rounding_on_a_geomat_sized_patch(normal):
    """A 100x100 patch seen with fx = fy = 120: the roughness of a plane at any tilt is rounding noise.

    A depth *linear in the pixel coordinates* (z = 1.2 + 0.3 u + 0.1 v) is not a plane: a plane's
    inverse depth is linear in them (plane_depth). That surface is curved, and the few micrometres
    roughness_map gives it are its curvature, the same as a brute-force fit measures."""
    K = np.array([[120.0, 0.0, 49.5], [0.0, 120.0, 49.5], [0.0, 0.0, 1.0]])
    depth = plane_depth((100, 100), K, normal, offset=1.2)
    assert np.all(depth > 0)
    assert np.abs(roughness_map(depth, K)).max() < 1e-13 * depth.max()
    v, u = np.indices((100, 100), dtype=np.float64) / 100
    curved = 1.2 + 0.3 * u + 0.1 * v
    cloud = back_project(curved, K).reshape(-1, 3)
    indices = _knn_indices(cloud, 9)
    expected = [abs(np.linalg.svd(cloud[row] - cloud[row].mean(0))[2][-1] @ (cloud[i] - cloud[row].mean(0)))
                for i, row in enumerate(indices)]
    np.testing.assert_allclose(roughness_map(curved, K).ravel(), expected, rtol=1e-6, atol=1e-15)


def test_single_bump_values_derived_by_hand():
    # Fronto-parallel plane z0 seen with fx = fy = f and the principal point on
    # pixel (c, c): the points form a square grid of spacing s = z0 / f in the
    # plane z = z0.  The pixel at the principal point is moved towards the camera
    # by h; it stays on the optical axis (x = y = 0), so the grid stays regular.
    z0, f, c, h = 2.0, 500.0, 5, 0.3 * 2.0 / 500.0
    s = z0 / f
    K = intrinsics(fx=f, fy=f, cx=c, cy=c)
    depth = np.full((11, 11), z0)
    depth[c, c] -= h
    out = roughness_map(depth, K, k=9)

    # An interior point's 9 nearest are its 3x3 block: distances 0, s (x4) and
    # sqrt(2) s (x4), the next ones at 2 s.  With h = 0.3 s the bump is still at
    # sqrt(s^2 + h^2) < 2 s of its edge neighbours and sqrt(2 s^2 + h^2) < 2 s
    # of its diagonal ones, so no neighbour set changes.
    #
    # Blocks that do not contain the bump lie in the plane: roughness 0.
    # Block centred on the bump: centroid at z0 - h/9; dz = -8h/9 for the bump,
    # +h/9 for the other eight.  x, y offsets are symmetric and the bump has
    # dx = dy = 0, so the scatter matrix is diag(6 s^2, 6 s^2, 8 h^2 / 9) and
    # the normal is z (8 h^2 / 9 < 6 s^2): roughness 8h/9.
    #
    # Block centred on an edge neighbour, bump at dx = -s, dy = 0 (others alike
    # by symmetry): centroid again at z0 - h/9 and xy of the centre, so
    # Sxx = 6 s^2, Sxz = sum dx dz = (h/9) sum dx - h (-s) = s h, Szz = 8 h^2 / 9,
    # and Syz = Sxy = 0: the normal lies in the x-z plane, the eigenvector of the
    # smallest eigenvalue mu of [[A, B], [B, D]] with A = 6 s^2, B = s h,
    # D = 8 h^2 / 9, i.e. n ~ (B, mu - A).  The query point has dx = 0,
    # dz = h/9, so its roughness is |n_z| h / 9.
    # Diagonal neighbour, bump at dx = dy = -s: Sxz = Syz = s h, Sxy = 0; along
    # w = (x + y)/sqrt(2) the same 2x2 problem with B = sqrt(2) s h (the other
    # horizontal direction is decoupled with variance 6 s^2 > mu), again |n_z| h / 9.
    def tilted(B):
        A, D = 6 * s**2, 8 * h**2 / 9
        mu = (A + D) / 2 - np.sqrt(((A - D) / 2) ** 2 + B**2)
        return abs(mu - A) / np.hypot(B, mu - A) * h / 9

    expected = np.zeros_like(depth)
    expected[c - 1:c + 2, c - 1:c + 2] = tilted(np.sqrt(2) * s * h)
    expected[c, c - 1] = expected[c, c + 1] = expected[c - 1, c] = expected[c + 1, c] = tilted(s * h)
    expected[c, c] = 8 * h / 9
    assert 0 < tilted(np.sqrt(2) * s * h) < tilted(s * h) < h / 9
    np.testing.assert_allclose(out, expected, rtol=1e-9, atol=1e-12 * z0)


def test_invalid_pixels_are_nan_and_never_neighbours():
    # Depth ~ 1 with f = 1: neighbouring points are ~1 apart, so the camera
    # centre (0, 0, 0), where a zero depth would land if back-projected, would be
    # among the 9 nearest of the pixels around the principal point.
    rng = np.random.default_rng(7)
    K = intrinsics(fx=1.0, fy=1.0, cx=4.0, cy=3.0)
    depth = 1.0 + 0.2 * rng.random((7, 9))
    bad = [(3, 4), (0, 0), (6, 8), (2, 7), (5, 1)]
    for (v, u), value in zip(bad, [0.0, -1.0, np.nan, np.inf, -np.inf], strict=True):
        depth[v, u] = value
    out = roughness_map(depth, K)

    bad_mask = np.zeros(depth.shape, bool)
    bad_mask[tuple(np.array(bad).T)] = True
    assert np.array_equal(np.isnan(out), bad_mask)

    mask, pts = cloud_by_hand(depth, K)
    ref, clear = brute_force(pts, 9)
    np.testing.assert_allclose(out[mask][clear], ref[clear], rtol=1e-9, atol=1e-15)
    assert clear.sum() >= clear.size - 2
    # The test has teeth: counting the zero-depth pixel as a point at the origin changes values.
    with_origin, _ = brute_force(np.vstack([pts, np.zeros(3)]), 9)
    assert np.abs(with_origin[:-1] - ref).max() > 1e-3


def test_scaling_depth_scales_roughness():
    rng = np.random.default_rng(3)
    depth = random_patch(rng, shape=(20, 18), n_bad=6)
    K = intrinsics()
    base = roughness_map(depth, K)
    for scale in (1000.0, 0.37):
        np.testing.assert_allclose(roughness_map(depth * scale, K), base * scale, rtol=1e-9, atol=0)


def test_shape_dtype_and_determinism():
    rng = np.random.default_rng(4)
    depth = random_patch(rng, shape=(13, 17))
    K = intrinsics()
    out = roughness_map(depth, K)
    assert out.shape == (13, 17) and out.dtype == np.float64
    assert np.array_equal(out, roughness_map(depth, K), equal_nan=True)

    out32 = roughness_map(depth.astype(np.float32), K)
    assert out32.dtype == np.float32 and out32.shape == (13, 17)

    depth_mm = np.round(1000 * np.nan_to_num(depth, nan=0, posinf=0, neginf=0)).clip(0).astype(np.uint16)
    out_mm = roughness_map(depth_mm, K)
    assert out_mm.dtype == np.float64 and np.array_equal(np.isnan(out_mm), depth_mm == 0)


def test_exactly_k_valid_points_and_collinear_points():
    K = intrinsics(cx=1.0, cy=0.0)
    depth = np.zeros((3, 4))
    depth.flat[:9] = 1.0 + 0.01 * np.arange(9) ** 2
    assert np.isfinite(roughness_map(depth, K, k=9)[depth > 0]).all()
    # One image row with cy = 0 and constant depth: all points on one line, so
    # the plane is undetermined (degenerate scatter matrix); the distance is 0.
    line = roughness_map(np.full((1, 12), 2.0), K, k=5)
    np.testing.assert_allclose(line, 0.0, atol=1e-12)


def test_smallest_eigenvectors_match_eigh():
    rng = np.random.default_rng(5)
    pts = rng.standard_normal((500, 9, 3)) * rng.uniform(1e-4, 1, (500, 1, 3))
    d = pts - pts.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", d, d)
    got = _smallest_eigenvectors(*(cov[:, i, j] for i, j in ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))))
    ref = np.linalg.eigh(cov)[1][:, :, 0].T
    np.testing.assert_allclose(np.abs((got * ref).sum(axis=0)), 1.0, atol=1e-9)


@pytest.mark.parametrize(
    "depth, K, k, message",
    [
        (np.ones((5, 5)), intrinsics(), 2, "k must be"),
        (np.ones((5, 5)), intrinsics(), 0, "k must be"),
        (np.ones(25), intrinsics(), 9, "2-D"),
        (np.ones((5, 5, 1)), intrinsics(), 9, "2-D"),
        (np.ones((5, 5)), np.eye(3)[:, :2], 9, "3x3"),
        (np.ones((5, 5)), intrinsics(fx=0.0), 9, "fx"),
        (np.ones((5, 5)), intrinsics(fy=-3.0), 9, "fx"),
        (np.ones((5, 5)), intrinsics(fx=np.nan), 9, "fx"),
        (np.ones((5, 5)), intrinsics(cx=np.inf), 9, "fx"),
        (np.zeros((5, 5)), intrinsics(), 9, "0 valid pixels"),
        (np.full((5, 5), np.nan), intrinsics(), 9, "0 valid pixels"),
        (np.pad(np.ones((2, 4)), ((0, 3), (0, 1))), intrinsics(), 9, "8 valid pixels, fewer than k=9"),
    ],
)
def test_bad_inputs_raise(depth, K, k, message):
    with pytest.raises(ValueError, match=message):
        roughness_map(depth, K, k=k)


def test_back_project_checks_inputs():
    with pytest.raises(ValueError, match="3x3"):
        back_project(np.ones((4, 4)), np.eye(2))
    with pytest.raises(ValueError, match="2-D"):
        back_project(np.ones((2, 4, 4)), intrinsics())
