"""Ground-truth roughness from a depth image (thesis App. D.2, Sec. IV-A.2).

The depth image is back-projected to an organized point cloud with the pinhole
model.  For every valid point its k nearest valid neighbours (k = 9 in the
thesis) are found with Open3D; a plane is fitted through their centroid with
the normal taken as the eigenvector of the smallest eigenvalue of their
covariance (Gennery's least-squares plane, what PCL computes in the thesis),
and the roughness of the point is its absolute distance to that plane.

As with PCL's ``nearestKSearch`` on the cloud itself, the query point is one
of its own k neighbours (at distance 0).  Pixels whose depth is not a finite
positive number are invalid: they get NaN and are never anyone's neighbour.

Everything is vectorised: one k-NN index and one batched query per image,
then the plane fits of all points at once in NumPy.
"""

from __future__ import annotations

import numpy as np
import open3d.core as o3c

__all__ = ["back_project", "roughness_map"]


def _check_inputs(depth: np.ndarray, intrinsics: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    depth = np.asarray(depth)
    camera = np.asarray(intrinsics, dtype=np.float64)
    if depth.ndim != 2:
        raise ValueError(f"depth must be a 2-D HxW array, got shape {depth.shape}")
    if camera.shape != (3, 3):
        raise ValueError(f"intrinsics must be a 3x3 matrix, got shape {camera.shape}")
    fx, fy, cx, cy = camera[0, 0], camera[1, 1], camera[0, 2], camera[1, 2]
    if not np.all(np.isfinite([fx, fy, cx, cy])) or fx <= 0 or fy <= 0:
        raise ValueError(
            f"intrinsics need finite fx, fy > 0 and finite cx, cy; got fx={fx}, fy={fy}, cx={cx}, cy={cy}"
        )
    return depth, camera


def back_project(depth: np.ndarray, intrinsics: np.ndarray) -> np.ndarray:
    """Organized point cloud (HxWx3, float64) of an HxW depth image.

    x = (u - cx) z / fx, y = (v - cy) z / fy, z = depth, with u the column and
    v the row index; the camera's skew entry is ignored, as in the thesis.  Invalid
    depth (<= 0, NaN, inf) gives a NaN point.
    """
    depth, camera = _check_inputs(depth, intrinsics)
    z = depth.astype(np.float64)
    z[~(np.isfinite(z) & (z > 0))] = np.nan
    v, u = np.indices(z.shape, dtype=np.float64)
    x = (u - camera[0, 2]) * z / camera[0, 0]
    y = (v - camera[1, 2]) * z / camera[1, 1]
    return np.stack([x, y, z], axis=-1)


def _knn_indices(points: np.ndarray, k: int) -> np.ndarray:
    """(N, k) indices of the k nearest points of each of the N points (itself included)."""
    tensor_points = o3c.Tensor.from_numpy(np.ascontiguousarray(points, dtype=np.float64))
    search = o3c.nns.NearestNeighborSearch(tensor_points)
    if not search.knn_index():
        raise RuntimeError("Open3D failed to build the k-NN index")
    indices, _ = search.knn_search(tensor_points, k)
    return indices.numpy()


def _newton_step(t: np.ndarray, r: np.ndarray) -> np.ndarray:
    """One Newton step towards a root of 4 t^3 - 3 t - r."""
    return t - (4.0 * t * t * t - 3.0 * t - r) / (12.0 * t * t - 3.0)


def _smallest_root(r: np.ndarray) -> np.ndarray:
    """The smallest root t, in [-1, -1/2], of 4 t^3 - 3 t = r (|r| <= 1): cos(arccos(r) / 3 + 2 pi / 3).

    Only arithmetic, because np.arccos and np.cos give other last bits on other CPUs (SIMD
    dispatch, libm's FMA variant) and the roughness ground truth must have the same bytes
    everywhere. A cubic in s = sqrt((1 - r) / 2) starts within 2e-4 of the root, on the side
    t < -1/2 where the cubic is increasing and concave: from there a Newton step lands at or
    below the root, and every further step moves up towards it. Three steps reach float64
    precision (later steps only move by an ulp either way) except near r = 1 (two equal
    eigenvalues, a double root, where each step halves the error): there steps go on while
    they move up by more than 1e-15.
    """
    s = np.sqrt((1.0 - r) * 0.5)
    t = -0.5001441069858494 + s * (-0.5742369662858878 + s * (0.09510518868362289 - 0.020834594101451803 * s))
    for _ in range(3):
        previous, t = t, _newton_step(t, r)
    active = np.flatnonzero(t - previous > 1e-15)
    for _ in range(100):
        if active.size == 0:
            break
        u = t[active]
        moved = _newton_step(u, r[active])
        t[active] = moved
        active = active[moved - u > 1e-15]
    return t


def _smallest_eigenvectors(a, b, c, d, e, f) -> np.ndarray:
    """Unit eigenvectors (3, N) of the smallest eigenvalue of [[a,d,e],[d,b,f],[e,f,c]].

    Closed form (the trigonometric eigenvalue q + 2 p cos(arccos(r) / 3 + 2 pi / 3), its cosine
    found as the root of the Chebyshev cubic by `_smallest_root`; then the null vector of
    C - eigenvalue*I as the longest cross product of two of its rows); it is ~20x faster than a
    batched ``np.linalg.eigh``, which still handles the rare ill-conditioned cases
    (near-collinear or coincident neighbours).
    """
    q = (a + b + c) / 3
    p2 = (a - q) ** 2 + (b - q) ** 2 + (c - q) ** 2 + 2 * (d * d + e * e + f * f)
    with np.errstate(invalid="ignore", divide="ignore"):
        p = np.sqrt(p2 / 6)
        A, B, C, D, E, F = (a - q) / p, (b - q) / p, (c - q) / p, d / p, e / p, f / p
        half_det = (A * (B * C - F * F) - D * (D * C - F * E) + E * (D * F - B * E)) / 2
        eigenvalue = q + 2 * p * _smallest_root(np.clip(half_det, -1, 1))
    m0, m1, m2 = a - eigenvalue, b - eigenvalue, c - eigenvalue
    # Rows of M = C - eigenvalue*I are (m0,d,e), (d,m1,f), (e,f,m2); their pairwise cross products.
    candidates = np.stack([
        np.stack([d * f - e * m1, e * d - m0 * f, m0 * m1 - d * d]),
        np.stack([d * m2 - e * f, e * e - m0 * m2, m0 * f - d * e]),
        np.stack([m1 * m2 - f * f, f * e - d * m2, d * f - m1 * e]),
    ])  # (3 candidates, 3 coords, N)
    norms = np.sqrt((candidates**2).sum(axis=1))
    best = norms.argmax(axis=0)
    cols = np.arange(a.size)
    normal = candidates[best, :, cols].T / norms[best, cols]
    # Conditioning: the longest cross product is ~ the product of the two eigen-gaps.
    bad = ~(norms[best, cols] > 1e-3 * p2)
    if bad.any():
        cov = np.stack([np.stack([a, d, e]), np.stack([d, b, f]), np.stack([e, f, c])])
        normal[:, bad] = np.linalg.eigh(np.moveaxis(cov[:, :, bad], -1, 0))[1][:, :, 0].T
    return normal


def _plane_distances(points: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """|n . (p - centroid)| of each point to the plane fitted to its neighbours."""
    coords = np.ascontiguousarray(points.T)               # (3, N)
    neighbours = np.take(coords, indices, axis=1)                # (3, N, k)
    centroid = np.einsum("dnk->dn", neighbours) / indices.shape[1]  # (3, N); faster than mean()
    neighbours -= centroid[:, :, None]
    # Scatter matrix entries (the 1/k of the covariance does not change its eigenvectors).
    xx, yy, zz = (np.einsum("nk,nk->n", neighbours[i], neighbours[i]) for i in range(3))
    xy, xz, yz = (np.einsum("nk,nk->n", neighbours[i], neighbours[j]) for i, j in ((0, 1), (0, 2), (1, 2)))
    normal = _smallest_eigenvectors(xx, yy, zz, xy, xz, yz)
    return np.abs((normal * (coords - centroid)).sum(axis=0))


def roughness_map(depth: np.ndarray, intrinsics: np.ndarray, k: int = 9) -> np.ndarray:
    """Per-pixel roughness (distance to the local k-NN plane) in the depth's units.

    Returns an HxW array, float32 for float32 depth and float64 otherwise, NaN
    at invalid pixels.  Raises ValueError for k < 3, bad shapes or intrinsics,
    and when the image has fewer than k valid pixels.
    """
    if int(k) != k or k < 3:
        raise ValueError(f"k must be an integer >= 3 (a plane needs 3 points), got {k}")
    k = int(k)
    cloud = back_project(depth, intrinsics)
    valid = ~np.isnan(cloud[..., 2])
    n_valid = int(valid.sum())
    if n_valid < k:
        raise ValueError(f"depth has {n_valid} valid pixels, fewer than k={k} neighbours needed")
    points = cloud[valid]
    out = np.full(valid.shape, np.nan)
    out[valid] = _plane_distances(points, _knn_indices(points, k))
    return out.astype(np.float32 if np.asarray(depth).dtype == np.float32 else np.float64, copy=False)
