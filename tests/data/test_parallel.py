"""Both cores for the data stages (src/data/parallel.py): the workers' results come back in the items'
order, a bad file's DataError comes back as its item's result, and the synthesizers, build_terrain and
build_roughness write the same bytes on two workers as on one."""

from __future__ import annotations

import hashlib
from dataclasses import replace
from pathlib import Path

import pytest

from src.core.atomic import write_json
from src.core.errors import DataError
from src.data.build_roughness import build_roughness_dataset
from src.data.build_terrain import build_terrain_dataset
from src.data.parallel import WORKERS_VARIABLE, ordered_map, worker_count
from src.data.synthetic.ade20k_writer import write_ade20k
from src.data.synthetic.camera_writer import write_camera_split
from src.data.synthetic.geomat_writer import write_geomat
from src.data.synthetic.opensurfaces_writer import write_opensurfaces


def square_or_refuse(number: int) -> int:
    """A worker's job: odd numbers are bad files."""
    if number % 2:
        raise DataError(f"file{number}", "odd", reason="odd number")
    return number * number


def divide(number: int) -> float:
    return 1 / number


@pytest.mark.parametrize("workers", [1, 2])
def test_results_come_back_in_order_and_a_data_error_is_a_result(workers):
    results = list(ordered_map(square_or_refuse, list(range(40)), workers))
    assert [result for result in results if not isinstance(result, DataError)] == [n * n for n in range(0, 40, 2)]
    errors = results[1::2]
    assert all(isinstance(error, DataError) for error in errors)
    assert [(error.path, error.problem, error.reason) for error in errors[:2]] == [
        ("file1", "odd", "odd number"), ("file3", "odd", "odd number")]
    assert str(errors[0]) == "file1: odd"


def test_any_other_error_stops_the_map():
    with pytest.raises(ZeroDivisionError):
        list(ordered_map(divide, [1, 2, 0, 4], 2))


def test_the_worker_count_comes_from_the_environment(monkeypatch):
    monkeypatch.setenv(WORKERS_VARIABLE, "3")
    assert worker_count() == 3
    monkeypatch.delenv(WORKERS_VARIABLE)
    assert worker_count() >= 1
    for bad in ("0", "two", "-1"):
        monkeypatch.setenv(WORKERS_VARIABLE, bad)
        with pytest.raises(DataError, match=WORKERS_VARIABLE):
            worker_count()


def digests(folder: Path) -> dict[str, str]:
    return {path.relative_to(folder).as_posix(): hashlib.sha256(path.read_bytes()).hexdigest()
            for path in sorted(folder.rglob("*")) if path.is_file()}


@pytest.mark.slow
def test_two_workers_write_the_serial_bytes(tmp_path, raw_root, smoke_settings):
    data = replace(smoke_settings.data, ade20k_root=str(raw_root / "ade20k" / "ADEChallengeData2016"),
                   opensurfaces_root=str(raw_root / "opensurfaces"))
    written = {}
    for workers in (1, 2):
        out = tmp_path / f"workers{workers}"
        (out / "terrain").mkdir(parents=True)
        write_json(out / "terrain" / "stats.json",
                   build_terrain_dataset(data, smoke_settings.terrain, 0, out / "terrain", workers))
        write_json(out / "roughness" / "stats.json",
                   build_roughness_dataset(str(raw_root / "geomat"), smoke_settings.roughness, out / "roughness",
                                           workers))
        written[workers] = digests(out)
    assert any(path.startswith("terrain/train/images/") for path in written[1])
    assert any(path.startswith("roughness/val/") for path in written[1])
    assert written[2] == written[1]


@pytest.mark.slow
def test_the_synthesizers_write_the_serial_bytes_on_two_workers(tmp_path, raw_root, smoke_settings):
    config, seed = smoke_settings.synthesize, smoke_settings.seed       # raw_root: written on one worker
    write_ade20k(tmp_path / "ade20k" / "ADEChallengeData2016", config.ade20k, seed, workers=2)
    write_opensurfaces(tmp_path / "opensurfaces", config.opensurfaces, seed, workers=2)
    write_geomat(tmp_path / "geomat", config.geomat, seed, workers=2)
    serial = digests(raw_root)
    assert {path.split("/")[0] for path in serial} == {"ade20k", "opensurfaces", "geomat"}
    assert digests(tmp_path) == serial


def test_the_camera_split_has_the_serial_bytes_on_two_workers(tmp_path, smoke_data, smoke_settings):
    write_camera_split(tmp_path, smoke_settings.camera_split, 0, workers=2)   # smoke_data's: one worker, seed 0
    serial = digests(smoke_data / "camera")
    assert len(serial) == 2 * smoke_settings.camera_split.images and digests(tmp_path) == serial
