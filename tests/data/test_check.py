"""`python -m src.data.check`: what the stages' loaders make of a root, before a long job."""

from __future__ import annotations

import json
import shutil

import pytest

from src.data import check
from src.data.build_roughness import build_roughness_dataset

ROOTS = {"ade20k": "ade20k/ADEChallengeData2016", "opensurfaces": "opensurfaces", "geomat": "geomat"}


@pytest.fixture
def smoke_params_file(tmp_path, smoke_params):
    import yaml

    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(smoke_params))
    return path


@pytest.mark.parametrize("dataset", sorted(ROOTS))
def test_the_check_finds_what_the_stage_builds_and_writes_it_as_json(dataset, raw_root, smoke_params_file,
                                                                      tmp_path, build_terrain, smoke_settings, capsys):
    out = tmp_path / "check.json"
    check.main([dataset, str(raw_root / ROOTS[dataset]), "--params", str(smoke_params_file), "--json", str(out)])
    found = json.loads(out.read_text())
    assert found["dataset"] == dataset and found["usable"] > 0
    assert set(found["examples"]) == set(found["skipped"])
    assert f"{found['usable']} usable" in capsys.readouterr().out
    if dataset == "geomat":
        built = build_roughness_dataset(str(raw_root / "geomat"), smoke_settings.roughness, tmp_path / "built")
        assert found["usable"] == sum(split["patches"] for split in built["splits"].values())
        assert found["cameras"] == built["cameras"] and found["footprint_cm"] == built["footprint_cm"]
        assert found["left_out"] == built["left_out"]
    else:
        stats = build_terrain(raw_root, tmp_path / "terrain")
        assert found["usable"] == stats["selection"]["by_source"][dataset]["candidates"]   # before the selection
        assert found["skipped"].get("unpaired file", 0) == sum(
            1 for item in stats["skipped"]["files"]
            if item["reason"] == "unpaired file" and ROOTS[dataset].split("/")[0] in item["file"])


def test_a_root_with_nothing_usable_exits_1_with_every_skip_counted(raw_root, smoke_params_file, tmp_path, capsys):
    root = tmp_path / "geomat"
    shutil.copytree(raw_root / "geomat", root)
    broken = sorted(root.rglob("*_400x400_*.mat")) + sorted(root.rglob("*_800x800_*.mat"))
    for path in broken:
        path.write_bytes(b"not a MAT file")
    with pytest.raises(SystemExit) as exit_:
        check.main(["geomat", str(root), "--params", str(smoke_params_file)])
    assert exit_.value.code == 1
    printed = capsys.readouterr().out
    assert f"0 usable, {len(broken)} skipped" in printed and "not a readable MATLAB v5 file" in printed


def test_a_missing_root_is_one_line_naming_it(tmp_path, smoke_params_file, capsys):
    with pytest.raises(SystemExit) as exit_:
        check.main(["opensurfaces", str(tmp_path / "nowhere"), "--params", str(smoke_params_file)])
    assert exit_.value.code == 1
    error = capsys.readouterr().err.strip()
    assert error.count("\n") == 0 and "nowhere: OpenSurfaces root does not exist" in error
