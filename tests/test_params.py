"""params.yaml is what conf/ composes to, and every profile composes."""

from __future__ import annotations

import pytest
import yaml

from src.errors import ConfigError
from src.params import PARAMS_FILE, compose_params, require


def test_committed_params_equal_the_composed_config():
    assert PARAMS_FILE.read_text(encoding="utf-8") == compose_params([]), (
        "params.yaml drifted from conf/: run `python -m src.params`")


@pytest.mark.parametrize("profile", ["smoke", "default", "thesis"])
def test_every_profile_composes(profile):
    params = yaml.safe_load(compose_params([f"profile={profile}"]))
    assert params["profile"] == profile
    assert params["roughness"]["scales"] == [400, 800]
    assert params["roughness"]["neighbours"] == 9


def test_thesis_profile_keeps_the_study_sizes():
    params = yaml.safe_load(compose_params(["profile=thesis"]))
    assert (params["terrain"]["height"], params["terrain"]["width"]) == (256, 512)
    assert params["terrain"]["train_fraction"] == 0.65


def test_real_data_roots_must_be_set():
    params = yaml.safe_load(compose_params(["data=real"]))
    with pytest.raises(ConfigError, match="data.ade20k_root.*not set"):
        require(params, "data.ade20k_root")
    params = yaml.safe_load(compose_params(["data=real", "data.ade20k_root=/datasets/ade"]))
    assert require(params, "data.ade20k_root") == "/datasets/ade"


@pytest.mark.parametrize("profile", ["smoke", "default", "thesis"])
def test_every_configured_network_builds(profile):
    from src.models import build_model

    params = yaml.safe_load(compose_params([f"profile={profile}"]))
    for name, settings in params["models"].items():
        assert build_model(name, 6, **settings) is not None
    assert params["model"] in params["models"] and params["optimizer"] in params["optimizers"]
