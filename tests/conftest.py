"""Shared fixtures: the smoke profile's parameters and raw data synthesized once per session.

OMP_WAIT_POLICY=PASSIVE (unless set): torch's OpenMP threads sleep instead of spinning when they wait,
here and in every process the tests start (stages, dvc, scripts). Same threads, same bytes; on the CI
machine's two shared cores a spinning thread steals the core its partner needs and the smoke trainings
ran several times slower (a smoke `dvc repro` took 319 s instead of 85 s with another process busy).

TSRE_WORKERS=1 (unless set): the data stages run in one process, here and in every process the tests
start. `make test`'s two pytest workers already use both cores; a stage's own workers would only add
their start-up. tests/data/test_parallel.py asks for two workers where it compares them with one."""

from __future__ import annotations

import os
import sys
from dataclasses import replace

if "torch" in sys.modules:        # libgomp reads the setting when torch loads it: before any test imports torch
    import warnings

    warnings.warn("torch was imported before tests/conftest.py: OMP_WAIT_POLICY=PASSIVE applies to subprocesses only",
                  stacklevel=1)
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
os.environ.setdefault("TSRE_WORKERS", "1")

from pathlib import Path  # noqa: E402

import pytest
import yaml

from src.core.config import Params, as_params
from src.data.synthetic.ade20k_writer import write_ade20k
from src.data.synthetic.geomat_writer import write_geomat
from src.data.synthetic.opensurfaces_writer import write_opensurfaces
from src.params import compose_params


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Two workers (pytest-xdist, `make test` runs `-n 2 --dist loadgroup`): each test file runs on one
    worker, so that its module fixtures are built once; every test on the smoke pipeline build runs on the
    same worker, which builds it once. That group, the longest, goes first, so the other worker runs the
    rest meanwhile."""
    on_build = [item for item in items if "smoke_build" in item.fixturenames]
    others = [item for item in items if "smoke_build" not in item.fixturenames]
    items[:] = on_build + others
    for item in on_build:
        item.add_marker(pytest.mark.xdist_group("smoke-build"))
    for item in others:
        item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::")[0]))


@pytest.fixture(scope="session")
def smoke_params() -> dict:
    return yaml.safe_load(compose_params(["profile=smoke"]))


@pytest.fixture(scope="session")
def smoke_settings(smoke_params) -> Params:
    """The smoke profile as the typed settings the code below an entry point takes (change a copy:
    dataclasses.replace)."""
    return as_params(smoke_params)


@pytest.fixture(scope="session")
def raw_root(tmp_path_factory, smoke_settings) -> Path:
    """data/raw of the smoke profile, synthesized once; tests must not modify it (copy first)."""
    root = tmp_path_factory.mktemp("raw")
    config, seed = smoke_settings.synthesize, smoke_settings.seed
    write_ade20k(root / "ade20k" / "ADEChallengeData2016", config.ade20k, seed)
    write_opensurfaces(root / "opensurfaces", config.opensurfaces, seed)
    write_geomat(root / "geomat", config.geomat, seed)
    return root


@pytest.fixture(scope="session")
def smoke_data(tmp_path_factory, raw_root, smoke_settings) -> Path:
    """terrain/, roughness/ and camera/ (build_terrain's, build_roughness's and synthesize_camera's
    outputs) of the smoke profile, built once per session from raw_root; tests must not modify them."""
    from src.core.atomic import write_json
    from src.data.build_roughness import build_roughness_dataset
    from src.data.build_terrain import build_terrain_dataset
    from src.data.synthetic.camera_writer import write_camera_split

    root = tmp_path_factory.mktemp("smoke-data")
    (root / "terrain").mkdir()
    data = replace(smoke_settings.data, ade20k_root=str(raw_root / "ade20k" / "ADEChallengeData2016"),
                   opensurfaces_root=str(raw_root / "opensurfaces"))
    stats = build_terrain_dataset(data, smoke_settings.terrain, 0, root / "terrain")
    write_json(root / "terrain" / "stats.json", stats)
    write_json(root / "roughness" / "stats.json",
               build_roughness_dataset(str(raw_root / "geomat"), smoke_settings.roughness, root / "roughness"))
    write_camera_split(root / "camera", smoke_settings.camera_split, 0)
    return root


@pytest.fixture
def raw_copy(tmp_path, raw_root) -> Path:
    """A private, modifiable copy of the synthesized raw data."""
    import shutil

    target = tmp_path / "raw"
    shutil.copytree(raw_root, target)
    return target


@pytest.fixture
def build_terrain(smoke_settings):
    """build_terrain_dataset on a raw root, with the smoke settings and `terrain` overrides (typed values:
    a nested section as its dataclass, e.g. selection=replace(smoke_settings.terrain.selection, ...))."""
    from src.data.build_terrain import build_terrain_dataset

    def build(raw: Path, out: Path, seed: int = 0, layout: str = "sceneparsing", ade_root: Path | None = None,
              **overrides) -> dict:
        data = replace(smoke_settings.data, ade20k_root=str(ade_root or raw / "ade20k" / "ADEChallengeData2016"),
                       ade20k_layout=layout, opensurfaces_root=str(raw / "opensurfaces"))
        out.mkdir(parents=True)
        return build_terrain_dataset(data, replace(smoke_settings.terrain, **overrides), seed, out)

    return build



@pytest.fixture(scope="session")
def tiny_segmentation_workspace(tmp_path_factory, smoke_params) -> Path:
    """params.yaml (smoke), data/terrain/{train,val} of three 32x64 images each and untrained SegNet / ENet
    weights under models/seg/: what the benchmarks on trained networks read. Tests must not modify it."""
    import copy

    import numpy as np
    import torch

    from src.core.config import as_params
    from src.data.images import write_png
    from src.models.trained import build_segmentation_network
    from src.train.checkpoint import save_weights

    root = tmp_path_factory.mktemp("segmentation-workspace")
    rng = np.random.default_rng(0)
    for split in ("train", "val"):
        for name in ("a", "b", "c"):
            write_png(root / "terrain" / split / "images" / f"{name}.png",
                      rng.integers(0, 256, (32, 64, 3), dtype=np.uint8))
            write_png(root / "terrain" / split / "labels" / f"{name}.png",
                      rng.integers(0, 7, (32, 64)).astype(np.uint8))
    params = copy.deepcopy(smoke_params)
    (root / "params.yaml").write_text(yaml.safe_dump(params))
    torch.manual_seed(0)
    for network in ("segnet", "enet"):
        model = build_segmentation_network(network, as_params(params).models)
        save_weights(root / "models" / "seg" / network / "model.pt", model, network=network, num_classes=6)
    return root
