"""A tilted plane through the whole ground-truth path of build_roughness (App. D.2): a GeoMat patch file
with its camera (the patch's own, or the photo's with the crop's Location), GeoMat's negative depth, the
resize to the patch size with the intrinsics scaled along, and the cm conversion. Its roughness is 0 to
within 1e-9 m at every tilt, scale and camera."""

from __future__ import annotations

import io

import numpy as np
import pytest
import scipy.io

from src.data.build_roughness import ground_truth
from src.data.synthetic.geomat_writer import render_patch


@pytest.mark.parametrize("crop_origin", [None, (300, 200)], ids=["patch camera", "photo camera"])
@pytest.mark.parametrize(("size", "scale"), [(100, 400), (400, 400), (200, 800)])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_tilted_plane_patch_has_zero_roughness_to_a_nanometre(tmp_path, smoke_settings, crop_origin, size, scale,
                                                                 seed):
    fields = render_patch(np.random.default_rng(seed), "Asphalt", scale, size, amplitude_cm=0.0,
                          albedo_contrast=0.4, crop_origin=crop_origin)   # no relief: the tilted plane alone
    depth = -fields["Depth"]
    assert np.ptp(depth) > 1e-3 * depth.mean()                          # tilted: its depth varies
    path = tmp_path / "Asphalt" / "Train" / f"Asphalt_001_{scale}x{scale}_000.mat"
    path.parent.mkdir(parents=True)
    buffer = io.BytesIO()
    scipy.io.savemat(buffer, fields)
    path.write_bytes(buffer.getvalue())
    truth = ground_truth(path, smoke_settings.roughness)
    assert truth.camera == ("patch" if crop_origin is None else "photo")
    roughness_m = truth.arrays["roughness"][truth.arrays["valid"]] / smoke_settings.roughness.depth_to_cm
    assert roughness_m.size > 0.95 * smoke_settings.roughness.patch_size ** 2     # a few SfM holes at most
    assert np.abs(roughness_m).max() < 1e-9
