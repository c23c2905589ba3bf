"""Shared fixtures: the smoke profile's parameters and raw data synthesized once per session."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from src.data.synthetic.ade20k_writer import write_ade20k
from src.data.synthetic.geomat_writer import write_geomat
from src.data.synthetic.opensurfaces_writer import write_opensurfaces
from src.params import compose_params


@pytest.fixture(scope="session")
def smoke_params() -> dict:
    return yaml.safe_load(compose_params(["profile=smoke"]))


@pytest.fixture(scope="session")
def raw_root(tmp_path_factory, smoke_params) -> Path:
    """data/raw of the smoke profile, synthesized once; tests must not modify it (copy first)."""
    root = tmp_path_factory.mktemp("raw")
    config, seed = smoke_params["synthesize"], smoke_params["seed"]
    write_ade20k(root / "ade20k" / "ADEChallengeData2016", config["ade20k"], seed)
    write_opensurfaces(root / "opensurfaces", config["opensurfaces"], seed)
    write_geomat(root / "geomat", config["geomat"], seed)
    return root


@pytest.fixture
def raw_copy(tmp_path, raw_root) -> Path:
    """A private, modifiable copy of the synthesized raw data."""
    import shutil

    target = tmp_path / "raw"
    shutil.copytree(raw_root, target)
    return target
