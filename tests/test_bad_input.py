"""Bad input (issue 2): each case is a one-line error naming the file, or a counted skip where
real datasets are known to hold such files; never a half-written output."""

from __future__ import annotations

import io
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.io

from src.atomic import atomic_directory
from src.data.geomat import read_patch
from src.data.images import read_color_image, write_png
from src.data.roughness_dataset import build_roughness_dataset
from src.data.terrain_dataset import build_terrain_dataset
from src.errors import DataError

REPOSITORY = Path(__file__).resolve().parents[1]


def _terrain(raw: Path, tmp_path: Path, smoke_params: dict, **overrides):
    data = {"ade20k_root": str(raw / "ade20k" / "ADEChallengeData2016"), "ade20k_layout": "sceneparsing",
            "opensurfaces_root": str(raw / "opensurfaces")}
    terrain = {**smoke_params["terrain"], "mapping": str(REPOSITORY / "conf/mapping/terrain.yaml"), **overrides}
    out = tmp_path / "terrain"
    out.mkdir()
    return build_terrain_dataset(data, terrain, 0, out)


def _first_ade(raw: Path, kind: str) -> Path:
    folder = "images" if kind == "image" else "annotations"
    return sorted((raw / "ade20k" / "ADEChallengeData2016" / folder / "training").iterdir())[0]


def _skips(stats: dict) -> dict[str, str]:
    return {Path(item["file"]).name: item["detail"] for item in stats["skipped"]["files"]}


def test_corrupt_image_is_a_counted_skip(raw_copy, tmp_path, smoke_params):
    image = _first_ade(raw_copy, "image")
    image.write_bytes(b"definitely not a jpeg")
    stats = _terrain(raw_copy, tmp_path, smoke_params)
    assert "not a readable image" in _skips(stats)[image.name]
    assert stats["skipped"]["by_reason"]["unreadable or invalid file"] == 1


def test_truncated_jpeg_is_refused(raw_copy):
    image = _first_ade(raw_copy, "image")
    image.write_bytes(image.read_bytes()[: image.stat().st_size // 2])
    with pytest.raises(DataError, match=rf"{image.name}: truncated JPEG"):
        read_color_image(image)


def test_annotation_of_another_size_is_a_counted_skip(raw_copy, tmp_path, smoke_params):
    annotation = _first_ade(raw_copy, "annotation")
    write_png(annotation, np.zeros((7, 9), np.uint8))
    stats = _terrain(raw_copy, tmp_path, smoke_params)
    assert "(the format has them equal)" in _skips(stats)[annotation.name]


def test_opensurfaces_label_with_another_aspect_ratio_is_a_counted_skip(raw_copy, tmp_path, smoke_params):
    label = sorted((raw_copy / "opensurfaces" / "photos-labels").iterdir())[0]
    write_png(label, np.zeros((128, 20, 3), np.uint8))
    assert "aspect ratio" in _skips(_terrain(raw_copy, tmp_path, smoke_params))[label.name]


def test_out_of_range_annotation_index(raw_copy, tmp_path, smoke_params):
    annotation = _first_ade(raw_copy, "annotation")
    image_shape = read_color_image(_first_ade(raw_copy, "image")).shape[:2]
    write_png(annotation, np.full(image_shape, 200, np.uint8))
    assert "class index 200 out of range 0..150" in _skips(_terrain(raw_copy, tmp_path, smoke_params))[annotation.name]
    strict = tmp_path / "strict"
    strict.mkdir()
    with pytest.raises(DataError, match=rf"{annotation.name}: class index 200"):
        _terrain(raw_copy, strict, smoke_params, on_bad_file="error")


def test_unknown_class_in_the_mapping_file(raw_copy, tmp_path, smoke_params):
    mapping = tmp_path / "terrain.yaml"
    text = (REPOSITORY / "conf/mapping/terrain.yaml").read_text().replace("  grass: grass\n", "  lava: grass\n", 1)
    mapping.write_text(text)
    with pytest.raises(DataError, match=r"terrain.yaml: ade20k: unknown class 'lava'"):
        _terrain(raw_copy, tmp_path, smoke_params, mapping=str(mapping))


def _write_mat(path: Path, **fields) -> None:
    buffer = io.BytesIO()
    scipy.io.savemat(buffer, fields)
    path.write_bytes(buffer.getvalue())


def _first_patch(raw: Path) -> Path:
    return sorted((raw / "geomat" / "train").rglob("*_400x400_*.mat"))[0]


@pytest.mark.parametrize("field", ["Depth", "Intrinsics"])
def test_mat_missing_a_field(raw_copy, field):
    path = _first_patch(raw_copy)
    fields = {k: v for k, v in scipy.io.loadmat(path).items() if not k.startswith("__") and k != field}
    _write_mat(path, **fields)
    with pytest.raises(DataError, match=rf"{path.name}: missing field\(s\) {field}"):
        read_patch(path)


def test_depth_all_invalid_is_a_counted_skip(raw_copy, smoke_params, tmp_path):
    path = _first_patch(raw_copy)
    fields = {k: v for k, v in scipy.io.loadmat(path).items() if not k.startswith("__")}
    fields["Depth"] = np.zeros_like(fields["Depth"])
    _write_mat(path, **fields)
    stats = build_roughness_dataset(str(raw_copy / "geomat"), smoke_params["roughness"], tmp_path / "out")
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


@pytest.mark.parametrize("stage, root_key", [("build_terrain", "ade20k_root"), ("build_roughness", "geomat_root")])
@pytest.mark.parametrize("root_kind", ["missing", "empty"])
def test_missing_or_empty_root_is_one_line_and_writes_nothing(tmp_path, smoke_params, stage, root_key, root_kind):
    import yaml

    root = tmp_path / "no such root"
    if root_kind == "empty":
        root.mkdir()
    params = {**smoke_params, "data": {**smoke_params["data"], root_key: str(root)}}
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))
    (tmp_path / "conf" / "mapping").mkdir(parents=True)
    (tmp_path / "conf/mapping/terrain.yaml").write_bytes((REPOSITORY / "conf/mapping/terrain.yaml").read_bytes())
    result = subprocess.run([sys.executable, "-m", f"stages.{stage}"], cwd=tmp_path, capture_output=True,
                            text=True, env={"PYTHONPATH": str(REPOSITORY), "PATH": ""}, check=False)
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and str(root) in lines[0] and ("does not exist" in lines[0] or "is empty" in lines[0])
    assert not (tmp_path / "data").exists() or not any((tmp_path / "data").rglob("*.json"))
