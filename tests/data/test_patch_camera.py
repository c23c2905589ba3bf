"""A GeoMat patch's camera: the patch's own or its photo's (with the crop's position), and the
footprint check that shows a wrong camera or depth unit."""

from __future__ import annotations

import io
import json
from dataclasses import replace

import numpy as np
import pytest
import scipy.io

from src.core.config.data import RoughnessSettings
from src.core.errors import DataError
from src.data.build_roughness import build_roughness_dataset, ground_truth
from src.data.patch_camera import crop_camera, footprint_cm, principal_point_offset
from src.data.synthetic.geomat_writer import photo_camera, render_patch

SCALE, SIZE = 400, 100


def write_patch(path, fields):
    buffer = io.BytesIO()
    scipy.io.savemat(buffer, fields)
    path.write_bytes(buffer.getvalue())
    return path


def settings(smoke_settings, **changes) -> RoughnessSettings:
    return replace(smoke_settings.roughness, **changes)


def test_the_crop_camera_back_projects_each_pixel_where_the_photo_camera_does():
    """Brute force: a patch pixel (u, v) is the photo pixel x + (u + 0.5) * crop / size - 0.5; the
    ray through it with the photo's camera equals the ray with the crop's camera."""
    photo = photo_camera()
    origin = (2700, 130)
    camera = crop_camera(photo, origin, (SCALE, SCALE), (SIZE, SIZE))
    v, u = np.mgrid[0:SIZE, 0:SIZE].astype(np.float64)
    photo_u = origin[0] + (u + 0.5) * SCALE / SIZE - 0.5
    photo_v = origin[1] + (v + 0.5) * SCALE / SIZE - 0.5
    np.testing.assert_allclose((u - camera[0, 2]) / camera[0, 0], (photo_u - photo[0, 2]) / photo[0, 0], atol=1e-12)
    np.testing.assert_allclose((v - camera[1, 2]) / camera[1, 1], (photo_v - photo[1, 2]) / photo[1, 1], atol=1e-12)
    assert principal_point_offset(photo, (SIZE, SIZE)) > 1     # far from a 100x100 patch's centre


def test_a_patch_with_its_photo_camera_gets_the_roughness_of_the_same_patch_with_its_own(tmp_path, smoke_settings):
    origin = (3100, 2400)
    fields = render_patch(np.random.default_rng(5), "Gravel", SCALE, SIZE, 2.0, 0.4, origin)
    photo_file = write_patch(tmp_path / f"Gravel_001_{SCALE}x{SCALE}_000.mat", fields)
    own = {**fields, "Intrinsics": crop_camera(fields["Intrinsics"], origin, (SCALE, SCALE), (SIZE, SIZE))}
    del own["Location"]
    own_file = write_patch(tmp_path / f"Gravel_002_{SCALE}x{SCALE}_000.mat", own)
    from_photo = ground_truth(photo_file, smoke_settings.roughness)
    from_own = ground_truth(own_file, settings(smoke_settings, camera="patch"))   # off-axis: auto cannot tell
    assert (from_photo.camera, from_own.camera) == ("photo", "patch")
    np.testing.assert_array_equal(from_photo.arrays["valid"], from_own.arrays["valid"])
    np.testing.assert_allclose(from_photo.arrays["roughness"], from_own.arrays["roughness"], rtol=1e-5, atol=1e-7)
    assert from_photo.footprint_cm == pytest.approx(from_own.footprint_cm)
    # The photo's camera taken for the patch's (camera=patch) gives another ground truth, much too narrow a patch.
    forced = ground_truth(photo_file, settings(smoke_settings, camera="patch", mm_per_photo_pixel=[1e-6, 1e6]))
    assert forced.footprint_cm < from_own.footprint_cm / 3
    assert not np.allclose(forced.arrays["roughness"], from_own.arrays["roughness"], rtol=0.1)


def test_a_photo_camera_without_the_crop_position_is_a_counted_skip_naming_the_keys(tmp_path, smoke_settings):
    fields = render_patch(np.random.default_rng(6), "Asphalt", SCALE, SIZE, 1.0, 0.4, (10, 20))
    del fields["Location"]
    path = write_patch(tmp_path / f"Asphalt_001_{SCALE}x{SCALE}_000.mat", fields)
    message = r"fit neither a patch camera .* set roughness.camera / roughness.crop_field"
    with pytest.raises(DataError, match=message) as error:
        ground_truth(path, smoke_settings.roughness)
    assert error.value.reason == "camera not known"
    with pytest.raises(DataError, match=r"field 'Location' .* is absent"):
        ground_truth(path, settings(smoke_settings, camera="photo"))


def test_the_crop_field_may_give_the_crop_size_too(tmp_path, smoke_settings):
    origin = (500, 600)
    fields = render_patch(np.random.default_rng(7), "Brick", SCALE, SIZE, 1.0, 0.4, origin)
    named = write_patch(tmp_path / f"Brick_001_{SCALE}x{SCALE}_000.mat", fields)
    location = np.array([[*origin, SCALE, SCALE]], float)            # [x, y, width, height]
    sized = write_patch(tmp_path / "Brick_001_000.mat", {**fields, "Location": location})
    np.testing.assert_allclose(ground_truth(sized, smoke_settings.roughness).arrays["roughness"],
                               ground_truth(named, smoke_settings.roughness).arrays["roughness"])


def test_a_wrong_depth_unit_shows_as_an_implausible_footprint(tmp_path, smoke_settings):
    """Depth in millimetres read as metres: every patch 1000x too large on the ground, a counted skip."""
    fields = render_patch(np.random.default_rng(8), "Paving", SCALE, SIZE, 1.0, 0.4)
    path = write_patch(tmp_path / f"Paving_001_{SCALE}x{SCALE}_000.mat", {**fields, "Depth": fields["Depth"] * 1000})
    with pytest.raises(DataError, match=r"implausible footprint: .* mm per photo pixel, outside "
                                        r"roughness.mm_per_photo_pixel \[0.05, 20\]: check depth_to_cm") as error:
        ground_truth(path, smoke_settings.roughness)
    assert error.value.reason == "implausible footprint"
    assert ground_truth(path, settings(smoke_settings, depth_to_cm=0.1)).footprint_cm == pytest.approx(
        ground_truth(write_patch(tmp_path / f"Paving_002_{SCALE}x{SCALE}_000.mat", fields),
                     smoke_settings.roughness).footprint_cm)


def test_footprint_of_a_fronto_parallel_plane_is_its_width():
    """A plane at 2 m seen by f = 1000 px over 100 px: 99 pixel steps of 2 mm = 19.8 cm."""
    depth = np.full((SIZE, SIZE), 2.0)
    camera = np.array([[1000.0, 0, 49.5], [0, 1000.0, 49.5], [0, 0, 1]])
    assert footprint_cm(depth, camera, 100.0) == pytest.approx(19.8)


def test_stats_count_each_camera_and_the_footprint_grows_with_the_scale(raw_root, smoke_settings, tmp_path):
    stats = build_roughness_dataset(str(raw_root / "geomat"), smoke_settings.roughness, tmp_path / "out")
    photo_cameras = json.loads((raw_root / "geomat" / "synthesis.json").read_text())["photo_cameras"]
    kept = [name for name in photo_cameras if "_400x400_" in name or "_800x800_" in name]
    assert stats["cameras"]["photo"] == len(kept) > 0
    assert stats["cameras"]["patch"] + stats["cameras"]["photo"] == sum(s["patches"] for s in stats["splits"].values())
    by_scale = stats["footprint_cm"]["by_scale"]
    assert by_scale["800"]["median"] == pytest.approx(2 * by_scale["400"]["median"], rel=0.25)
    assert by_scale["400"]["mm_per_photo_pixel"] == pytest.approx(1.0, rel=0.25)   # the synthesizer's 1 mm
    by_class = stats["footprint_cm"]["by_class"]
    assert sum(entry["patches"] for entry in by_class.values()) == sum(entry["patches"] for entry in by_scale.values())
