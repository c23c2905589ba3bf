"""Bad input: each case is a one-line error naming the file, or a counted skip where
real datasets are known to hold such files; never a half-written output."""

from __future__ import annotations

import io
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.io
import yaml

from src.core.atomic import atomic_directory
from src.core.config import as_settings
from src.core.config.data import LabelMapping, TerrainSettings
from src.core.errors import ConfigError, DataError
from src.data.build_roughness import build_roughness_dataset
from src.data.geomat import read_patch
from src.data.images import read_color_image, write_png

REPOSITORY = Path(__file__).resolve().parents[2]


def _first_ade(raw: Path, kind: str) -> Path:
    folder = "images" if kind == "image" else "annotations"
    return sorted((raw / "ade20k" / "ADEChallengeData2016" / folder / "training").iterdir())[0]


def _skips(stats: dict) -> dict[str, str]:
    return {Path(item["file"]).name: item["detail"] for item in stats["skipped"]["files"]}


def test_corrupt_image_is_a_counted_skip(raw_copy, tmp_path, build_terrain):
    image = _first_ade(raw_copy, "image")
    image.write_bytes(b"definitely not a jpeg")
    stats = build_terrain(raw_copy, tmp_path / "terrain")
    assert "not a readable image" in _skips(stats)[image.name]
    assert stats["skipped"]["by_reason"]["unreadable or invalid file"] == 1


def test_truncated_jpeg_is_a_counted_skip(raw_copy, tmp_path, build_terrain):
    image = _first_ade(raw_copy, "image")
    image.write_bytes(image.read_bytes()[: image.stat().st_size // 2])
    with pytest.raises(DataError, match=rf"{image.name}: corrupt or truncated JPEG"):
        read_color_image(image)
    assert "truncated JPEG" in _skips(build_terrain(raw_copy, tmp_path / "terrain"))[image.name]


def test_jpeg_with_bytes_after_its_end_marker_is_accepted(raw_copy):
    image = _first_ade(raw_copy, "image")
    expected = read_color_image(image)
    image.write_bytes(image.read_bytes() + b"camera trailer \xff\x00 bytes")
    assert np.array_equal(read_color_image(image), expected)


def test_annotation_of_another_size_is_a_counted_skip(raw_copy, tmp_path, build_terrain):
    annotation = _first_ade(raw_copy, "annotation")
    write_png(annotation, np.zeros((7, 9), np.uint8))
    stats = build_terrain(raw_copy, tmp_path / "terrain")
    assert "(the format has them equal)" in _skips(stats)[annotation.name]


def test_opensurfaces_label_with_another_aspect_ratio_is_a_counted_skip(raw_copy, tmp_path, build_terrain):
    label = sorted((raw_copy / "opensurfaces" / "photos-labels").iterdir())[0]
    write_png(label, np.zeros((128, 20, 3), np.uint8))
    assert "aspect ratio" in _skips(build_terrain(raw_copy, tmp_path / "terrain"))[label.name]


def test_out_of_range_annotation_index(raw_copy, tmp_path, build_terrain):
    annotation = _first_ade(raw_copy, "annotation")
    image_shape = read_color_image(_first_ade(raw_copy, "image")).shape[:2]
    write_png(annotation, np.full(image_shape, 200, np.uint8))
    stats = build_terrain(raw_copy, tmp_path / "terrain")
    assert "class index 200 out of range 0..150" in _skips(stats)[annotation.name]
    with pytest.raises(DataError, match=rf"{annotation.name}: class index 200"):
        build_terrain(raw_copy, tmp_path / "strict", on_bad_file="error")


def test_strict_mode_builds_clean_data(raw_root, tmp_path, build_terrain):
    """on_bad_file=error stops at bad files only: the terrain filter still just counts."""
    stats = build_terrain(raw_root, tmp_path / "terrain", on_bad_file="error", min_terrain_fraction=0.5)
    assert stats["skipped"]["by_reason"].get("too little terrain", 0) > 0
    assert set(stats["skipped"]["by_reason"]) <= {"too little terrain", "unpaired file", "not selected"}


@pytest.mark.parametrize("on_bad_file", ["skip", "error"])
def test_unpaired_files_are_counted_in_every_mode(raw_copy, tmp_path, build_terrain, on_bad_file):
    """A label without its photo (a failed download) or a photo without its label is not a bad file."""
    surfaces = raw_copy / "opensurfaces"
    stems = lambda folder: {path.stem for path in (surfaces / folder).iterdir()}  # noqa: E731
    already = len(stems("photos-labels") - stems("photos"))     # the synthesizer writes some, as the release has
    _first_ade(raw_copy, "annotation").unlink()
    sorted((surfaces / "photos").iterdir())[0].unlink()
    stats = build_terrain(raw_copy, tmp_path / "terrain", on_bad_file=on_bad_file)
    assert already > 0 and stats["skipped"]["by_reason"]["unpaired file"] == 2 + already


@pytest.mark.parametrize("section, line", [("ade20k", "  grass: grass\n"), ("opensurfaces", "  Metal: metal\n")])
def test_unknown_class_in_the_mapping_file(raw_copy, tmp_path, build_terrain, section, line):
    text = (REPOSITORY / "conf/mapping/terrain.yaml").read_text().replace(line, "  Lava: grass\n", 1)
    with pytest.raises(ConfigError, match=rf"config key terrain.mapping.{section}: unknown class 'Lava'"):
        build_terrain(raw_copy, tmp_path / "terrain",
                      mapping=as_settings(LabelMapping, yaml.safe_load(text), "terrain.mapping"))


def test_path_class_out_of_range_names_the_key(smoke_params):
    with pytest.raises(ConfigError, match="terrain.path_class"):
        as_settings(TerrainSettings, {**smoke_params["terrain"], "path_class": "beach"}, "terrain")


def _write_mat(path: Path, **fields) -> None:
    buffer = io.BytesIO()
    scipy.io.savemat(buffer, fields)
    path.write_bytes(buffer.getvalue())


def _patch_fields(path: Path) -> dict:
    return {k: v for k, v in scipy.io.loadmat(path).items() if not k.startswith("__")}


def _first_patch(raw: Path) -> Path:
    return sorted((raw / "geomat").rglob("Train/*_400x400_*.mat"))[0]


@pytest.mark.parametrize("field", ["Depth", "Intrinsics"])
def test_mat_missing_a_field(raw_copy, field):
    path = _first_patch(raw_copy)
    _write_mat(path, **{k: v for k, v in _patch_fields(path).items() if k != field})
    with pytest.raises(DataError, match=rf"{path.name}: missing field\(s\) {field}"):
        read_patch(path)


@pytest.mark.parametrize("field, value", [("Class", np.zeros((0, 0))), ("Depth", "not numbers")])
def test_mat_field_of_the_wrong_kind(raw_copy, field, value):
    path = _first_patch(raw_copy)
    _write_mat(path, **{**_patch_fields(path), field: value})
    with pytest.raises(DataError, match=rf"{path.name}: "):
        read_patch(path)


def test_depth_all_invalid_is_a_counted_skip(raw_copy, smoke_settings, tmp_path):
    path = _first_patch(raw_copy)
    fields = _patch_fields(path)
    _write_mat(path, **{**fields, "Depth": np.zeros_like(fields["Depth"])})
    stats = build_roughness_dataset(str(raw_copy / "geomat"), smoke_settings.roughness, tmp_path / "out")
    assert stats["skipped"]["total"] == 1
    assert "0 valid pixels" in stats["skipped"]["files"][0]["detail"]
    assert path.name == Path(stats["skipped"]["files"][0]["file"]).name


def test_not_a_mat_file(raw_copy):
    path = _first_patch(raw_copy)
    path.write_bytes(b"\x00" * 10)
    with pytest.raises(DataError, match=rf"{path.name}: not a readable MATLAB v5 file"):
        read_patch(path)


def test_failed_build_keeps_the_previous_output(tmp_path):
    target = tmp_path / "out"
    target.mkdir()
    (target / "kept.txt").write_text("previous run")
    with pytest.raises(RuntimeError), atomic_directory(target) as staging:
        (staging / "partial.txt").write_text("half")
        raise RuntimeError("crash mid-write")
    assert [p.name for p in tmp_path.iterdir()] == ["out"]
    assert [p.name for p in target.iterdir()] == ["kept.txt"]


@pytest.mark.parametrize("stage, root_key", [("build_terrain", "ade20k_root"), ("build_terrain", "opensurfaces_root"),
                                             ("build_roughness", "geomat_root")])
@pytest.mark.parametrize("root_kind", ["missing", "empty"])
def test_missing_or_empty_root_is_one_line_and_writes_nothing(tmp_path, raw_root, smoke_params, stage, root_key,
                                                              root_kind):
    root = tmp_path / "no such root"
    if root_kind == "empty":
        root.mkdir()
    data = {**smoke_params["data"], "ade20k_root": str(raw_root / "ade20k" / "ADEChallengeData2016"),
            "opensurfaces_root": str(raw_root / "opensurfaces"), "geomat_root": str(raw_root / "geomat"),
            root_key: str(root)}
    (tmp_path / "params.yaml").write_text(yaml.safe_dump({**smoke_params, "data": data}))
    result = subprocess.run([sys.executable, "-m", f"stages.{stage}"], cwd=tmp_path, capture_output=True,
                            text=True, env={"PYTHONPATH": str(REPOSITORY), "PATH": ""}, check=False)
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and str(root) in lines[0] and ("does not exist" in lines[0] or "is empty" in lines[0])
    assert not [p for p in tmp_path.joinpath("data").rglob("*") if p.is_file()]
