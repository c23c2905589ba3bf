"""The data stages write the same bytes whatever SIMD code the CPU's libraries pick.

NumPy, OpenCV, glibc's libm and OpenBLAS choose AVX-512, AVX2 or SSE code at run time, and their
float results differ in the last bits between those; DVC hashes the data stages' outputs, so an
AVX2 machine must write what an AVX-512 one does. The smoke profile's synthesize, synthesize_camera,
build_terrain and build_roughness run in a subprocess at every NumPy dispatch level this CPU has, with
OpenCV's optimised code off, and with the other libraries held to older CPUs' code; every
written file must have the same hash in all. Then src/data/portable_math.py, which makes this
so, against the NumPy and OpenCV functions it replaces."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np
import pytest

from src.data import portable_math as pm
from src.data.roughness import _smallest_root
from src.data.synthetic.opensurfaces_writer import box_corners
from tests.helpers import REPOSITORY

# The data stages on the smoke profile (params.json in the working folder), paths relative to it so
# that index.csv names the same files in every run; prints the hash of every file it wrote, and what
# NumPy and OpenCV say they run.
CHILD = r"""
import hashlib, json, os, sys
from dataclasses import replace
from pathlib import Path
import cv2
if os.environ.get("TSRE_TEST_CV2_UNOPTIMIZED"):
    cv2.setUseOptimized(False)
import numpy as np
from src.core.atomic import write_json
from src.core.config import as_params
from src.data.build_roughness import build_roughness_dataset
from src.data.synthetic.ade20k_writer import write_ade20k
from src.data.synthetic.camera_writer import write_camera_split
from src.data.synthetic.geomat_writer import write_geomat
from src.data.synthetic.opensurfaces_writer import write_opensurfaces
from src.data.build_terrain import build_terrain_dataset
params = as_params(json.loads(Path("params.json").read_text()))
config, seed, raw = params.synthesize, params.seed, Path("raw")
ade_root = raw / "ade20k" / "ADEChallengeData2016"
write_ade20k(ade_root, config.ade20k, seed)
write_opensurfaces(raw / "opensurfaces", config.opensurfaces, seed)
write_geomat(raw / "geomat", config.geomat, seed)
write_camera_split(Path("camera"), params.camera_split, seed)
Path("terrain").mkdir()
data = replace(params.data, ade20k_root=str(ade_root), opensurfaces_root=str(raw / "opensurfaces"))
write_json(Path("terrain/stats.json"), build_terrain_dataset(data, params.terrain, 0, Path("terrain")))
write_json(Path("roughness/stats.json"), build_roughness_dataset(str(raw / "geomat"), params.roughness,
                                                                 Path("roughness")))
files = {path.as_posix(): hashlib.sha256(path.read_bytes()).hexdigest()
         for path in sorted(Path(".").rglob("*")) if path.is_file() and path.name != "params.json"}
try:
    from numpy._core._multiarray_umath import __cpu_features__
except ImportError:
    from numpy.core._multiarray_umath import __cpu_features__
print(json.dumps({"files": files, "numpy": __cpu_features__, "cv2_optimized": cv2.useOptimized()}))
"""

# Older CPUs' code in the other libraries: glibc's libm without FMA (the name without "_Usable",
# glibc >= 2.33; an older glibc ignores it), OpenCV without AVX / AVX2 / AVX-512 dispatch, Intel
# IPP's SSE4.2 build, OpenBLAS's generic x86-64 kernels, libjpeg-turbo's SSE2 code.
OLD_LIBRARIES = {
    "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA,-AVX512F",
    "OPENCV_CPU_DISABLE": "SSE4.1,SSE4.2,POPCNT,AVX,FP16,AVX2,FMA3,AVX_VNNI,AVX512-SKX,AVX512-CLX",
    "OPENCV_IPP": "sse42",
    "OPENBLAS_CORETYPE": "Prescott",
    "JSIMD_FORCESSE2": "1",
}
CHOOSERS = ("NPY_DISABLE_CPU_FEATURES", "NPY_ENABLE_CPU_FEATURES", "TSRE_TEST_CV2_UNOPTIMIZED", *OLD_LIBRARIES,
            "JSIMD_FORCENONE", "JSIMD_FORCEAVX2")   # what picks the code: none inherited from the caller


def numpy_levels() -> dict[str, str]:
    """NPY_DISABLE_CPU_FEATURES for each NumPy dispatch level below this CPU's best, down to the
    baseline: {level: the dispatch targets it disables}. Targets the CPU lacks are left out."""
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    except ImportError:    # NumPy < 2
        from numpy.core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    found = [target for target in __cpu_dispatch__ if __cpu_features__.get(target)]
    return {f"numpy {found[i - 1] if i else 'baseline'}": " ".join(found[i:]) for i in range(len(found))}


def levels() -> dict[str, dict[str, str]]:
    """The environment of every run: the default, each NumPy level, OpenCV unoptimised, old libraries."""
    runs = {"default": {}}
    runs.update({name: {"NPY_DISABLE_CPU_FEATURES": disabled} for name, disabled in numpy_levels().items()})
    runs["cv2.setUseOptimized(False)"] = {"TSRE_TEST_CV2_UNOPTIMIZED": "1"}
    runs["old libraries"] = OLD_LIBRARIES
    return runs


def run_stages(folder: Path, params: dict, environment: dict[str, str]) -> dict:
    """The child's report (file hashes, NumPy's CPU features, cv2.useOptimized()) for one run."""
    folder.mkdir()
    (folder / "params.json").write_text(json.dumps(params))
    env = {key: value for key, value in os.environ.items() if key not in CHOOSERS}
    env.update(PYTHONPATH=str(REPOSITORY), **environment)
    done = subprocess.run([sys.executable, "-c", CHILD], cwd=folder, env=env, capture_output=True, text=True,
                          check=False, timeout=600)
    assert done.returncode == 0, f"{environment} failed:\n{done.stderr[-4000:]}"
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_data_stages_write_the_same_bytes_at_every_dispatch_level(tmp_path, smoke_params):
    runs = levels()
    with ThreadPoolExecutor(max_workers=max(1, min(len(runs), os.cpu_count() or 1))) as pool:
        futures = {name: pool.submit(run_stages, tmp_path / f"run{index}", smoke_params, environment)
                   for index, (name, environment) in enumerate(runs.items())}
        reports = {name: future.result() for name, future in futures.items()}
    for name, disabled in numpy_levels().items():          # the levels took effect
        assert not any(reports[name]["numpy"][target] for target in disabled.split()), name
    assert reports["cv2.setUseOptimized(False)"]["cv2_optimized"] is False
    reference = reports["default"]["files"]
    assert any(path.startswith("raw/geomat/") for path in reference) and "terrain/stats.json" in reference
    assert any(path.startswith("roughness/train/") for path in reference)
    assert any(path.startswith("camera/images/") for path in reference)
    for name, report in reports.items():
        files = report["files"]
        differ = sorted(path for path in set(reference) | set(files) if reference.get(path) != files.get(path))
        assert not differ, f"{name}: {len(differ)} of {len(reference)} files differ from the default run: {differ[:10]}"


# --------------------------------------------------------------------------- #
# portable_math against what it replaces
# --------------------------------------------------------------------------- #
RNG = np.random.default_rng(7)


def test_sin_cos_match_numpy_to_an_ulp():
    x = np.concatenate([RNG.uniform(-800.0, 800.0, 20000), RNG.uniform(-1.0, 1.0, 2000),
                        [0.0, np.pi / 4, np.pi / 2, np.pi, -3 * np.pi / 4, 1e-300]])
    for mine, numpy_function in ((pm.sin, np.sin), (pm.cos, np.cos)):
        np.testing.assert_allclose(mine(x), numpy_function(x), rtol=0, atol=2.3e-16)
        single = mine(x.astype(np.float32))
        assert single.dtype == np.float32
        np.testing.assert_allclose(single, numpy_function(x.astype(np.float32).astype(np.float64)), atol=4e-7)
    assert isinstance(pm.cos(0.3), np.float64) and pm.cos(0.3) == pytest.approx(np.cos(0.3), rel=1e-15)


def test_exp_log_power_match_numpy():
    x = RNG.uniform(-700.0, 700.0, 20000)
    np.testing.assert_allclose(pm.exp(x), np.exp(x), rtol=3e-16)
    positive = np.exp(RNG.uniform(-700.0, 700.0, 20000))
    np.testing.assert_allclose(pm.log(positive), np.log(positive), rtol=3e-16)
    base, exponent = RNG.uniform(0.0, 10.0, 20000), RNG.uniform(-2.0, 2.0, 20000)
    np.testing.assert_allclose(pm.power(base, exponent), np.power(base, exponent), rtol=1e-14)
    with np.errstate(divide="ignore", invalid="ignore"):
        assert pm.log(np.array([0.0, 1.0, np.inf, -1.0])).tolist()[:3] == [-np.inf, 0.0, np.inf]
        assert np.isnan(pm.log(-1.0))
    assert pm.exp(np.array([0.0, -800.0])).tolist() == [1.0, 0.0] and pm.power(0.0, 1.3) == 0.0
    assert pm.power(np.float32(0.5), 2.0).dtype == np.float32


@pytest.mark.parametrize("exponent", [0.85, 1.0, 1.18])
def test_unit_power_matches_cv2_pow(exponent):
    x = RNG.random((60, 70, 3), dtype=np.float32)
    x[0, 0] = [0.0, 1.0, 1e-7]
    out = pm.unit_power(x, exponent)
    assert out.dtype == np.float32 and out.shape == x.shape
    np.testing.assert_allclose(out, cv2.pow(x, exponent), atol=2e-5)


@pytest.mark.parametrize("cubic", [True, False])
@pytest.mark.parametrize("shape", [(677, 913), (30, 40), (67, 200), (1, 91), (5, 3)])
def test_resize_matches_cv2(cubic, shape):
    image = RNG.random((67, 91), dtype=np.float32) - np.float32(0.5)
    flag = cv2.INTER_CUBIC if cubic else cv2.INTER_LINEAR
    out = pm.resize(image, shape, cubic)
    assert out.shape == shape and out.dtype == np.float32
    np.testing.assert_allclose(out, cv2.resize(image, shape[::-1], interpolation=flag), atol=1e-5)
    double = RNG.standard_normal((10, 12))     # cv2's SIMD code rounds to float32 steps here too
    np.testing.assert_allclose(pm.resize(double, shape, cubic),
                               cv2.resize(double, shape[::-1], interpolation=flag), atol=1e-5)


@pytest.mark.parametrize("sigma", [0.55, 0.7, 0.8, 2.3])
@pytest.mark.parametrize("shape", [(256, 300), (1, 1), (3, 3), (5, 200), (200, 5)])
def test_gaussian_blur_matches_cv2(sigma, shape):
    image = RNG.random(shape, dtype=np.float32)
    out = pm.gaussian_blur(image, sigma)
    assert out.shape == shape and out.dtype == np.float32
    np.testing.assert_allclose(out, cv2.GaussianBlur(image, (0, 0), sigma), atol=1e-6)


@pytest.mark.parametrize("cubic", [True, False])
def test_warp_affine_matches_cv2(cubic):
    """On a map whose sample positions are multiples of 1/32 px, cv2's own rounding of them is exact."""
    grid = RNG.random((80, 90), dtype=np.float32) - np.float32(0.5)
    flags = (cv2.INTER_CUBIC if cubic else cv2.INTER_LINEAR) | cv2.WARP_INVERSE_MAP
    for matrix in ([[0.75, 0.25, 3.5], [-0.25, 0.75, 20.0]], [[1.25, -0.25, 10.0], [0.25, 1.0, -10.0]],
                   [[-1.0, 0.25, 60.0], [0.25, -1.0, 70.0]]):
        matrix = np.array(matrix)    # the last two sample beyond the grid's edges: BORDER_REFLECT_101
        expected = cv2.warpAffine(grid, matrix, (120, 100), flags=flags, borderMode=cv2.BORDER_REFLECT101)
        np.testing.assert_allclose(pm.warp_affine(grid, matrix, (100, 120), cubic), expected, atol=1e-6)


def test_distance_to_zero_is_the_exact_euclidean_distance():
    seeds = np.full((120, 160), 255, np.uint8)
    seeds[RNG.integers(0, 120, 40), RNG.integers(0, 160, 40)] = 0
    out = pm.distance_to_zero(seeds)
    assert out.dtype == np.float32
    np.testing.assert_allclose(out, cv2.distanceTransform(seeds, cv2.DIST_L2, cv2.DIST_MASK_PRECISE), atol=1e-5)


def test_smallest_root_is_the_trigonometric_one():
    r = np.concatenate([RNG.uniform(-1.0, 1.0, 20000), [-1.0, 0.0, 0.5, 1.0 - 1e-6]])
    np.testing.assert_allclose(_smallest_root(r), np.cos(np.arccos(r) / 3 + 2 * np.pi / 3), rtol=0, atol=1e-13)
    assert abs(_smallest_root(np.array([1.0]))[0] + 0.5) < 1e-8      # the double root


def test_box_corners_match_cv2_box_points():
    for degrees in (-25.0, 0.0, 13.7, 25.0):
        expected = cv2.boxPoints(((100.3, 50.2), (40.5, 20.25), degrees))
        np.testing.assert_allclose(box_corners((100.3, 50.2), (40.5, 20.25), degrees), expected, atol=1e-4)


def test_elementwise_results_do_not_depend_on_the_array_around_them():
    """Exact operations only: an element's bits do not depend on its alignment or on the array's
    length (where SIMD loops hand the tail to other code)."""
    x = RNG.uniform(-50.0, 50.0, 1001)
    for function in (pm.sin, pm.cos, pm.exp, pm.log):
        whole = function(np.abs(x) if function is pm.log else x)
        part = function(np.abs(x[1:8]) if function is pm.log else x[1:8])
        assert np.array_equal(whole[1:8], part)
