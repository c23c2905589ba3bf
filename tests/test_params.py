"""params.yaml is what conf/ composes to, every profile composes, and the schema (src/core/config) refuses
a value it cannot use with one line naming the key."""

from __future__ import annotations

import copy
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from omegaconf import OmegaConf

from src.core.config import PARAMS_FILE, Params, as_params, load_params
from src.core.errors import ConfigError
from src.params import compose_params

REPOSITORY = Path(__file__).resolve().parents[1]


def test_committed_params_equal_the_composed_config():
    assert PARAMS_FILE.read_text(encoding="utf-8") == compose_params([]), (
        "params.yaml drifted from conf/: run `python -m src.params`")


def test_committed_params_pass_the_schema():
    params = load_params()
    assert isinstance(params, Params)
    roi = yaml.safe_load(PARAMS_FILE.read_text(encoding="utf-8"))["robot"]["roi"]
    assert params.robot.roi.box == (roi["top"], roi["left"], roi["height"], roi["width"])


@pytest.mark.parametrize("profile", ["smoke", "default", "thesis"])
def test_every_profile_composes(profile):
    params = yaml.safe_load(compose_params([f"profile={profile}"]))
    assert params["profile"] == profile
    assert params["roughness"]["scales"] == [400, 800]
    assert params["roughness"]["neighbours"] == 9
    typed = as_params(params)                  # and passes the schema
    assert typed.profile == profile and typed.roughness.neighbours == 9


def test_thesis_profile_keeps_the_study_sizes():
    params = yaml.safe_load(compose_params(["profile=thesis"]))
    assert (params["terrain"]["height"], params["terrain"]["width"]) == (256, 512)
    assert params["terrain"]["train_fraction"] == 0.65


def test_real_data_roots_must_be_set(tmp_path):
    unset = tmp_path / "unset" / "params.yaml"
    unset.parent.mkdir()
    unset.write_text(compose_params(["data=real"]), encoding="utf-8")
    assert yaml.safe_load(unset.read_text(encoding="utf-8"))["data"]["ade20k_root"] == "???"
    with pytest.raises(ConfigError, match=r"^config key data\.ade20k_root: is not set") as raised:
        load_params(unset)
    assert raised.value.key == "data.ade20k_root" and "\n" not in str(raised.value)
    assert "not set" in raised.value.problem
    given = tmp_path / "given" / "params.yaml"
    given.parent.mkdir()
    given.write_text(compose_params(["data=real", "data.ade20k_root=/datasets/ade",
                                     "data.opensurfaces_root=/datasets/os", "data.geomat_root=/datasets/geomat"]),
                     encoding="utf-8")
    assert load_params(given).data.ade20k_root == "/datasets/ade"


def test_the_unset_hint_names_the_key():
    with pytest.raises(ConfigError) as raised:
        as_params(yaml.safe_load(compose_params(["data=real"])))
    assert "python -m src.params data.ade20k_root=" in str(raised.value)


def test_src_params_refuses_unset_data_roots_with_one_line(tmp_path):
    """`python -m src.params data=real` (roots left as ???) is one line on stderr, exit 1, and params.yaml is left
    as it was. It runs in a copy of src/ and conf/, so that a regression cannot rewrite the repository's file."""
    for folder in ("src", "conf"):
        shutil.copytree(REPOSITORY / folder, tmp_path / folder, ignore=shutil.ignore_patterns("__pycache__"))
    before = PARAMS_FILE.read_bytes()
    (tmp_path / "params.yaml").write_bytes(before)
    result = subprocess.run([sys.executable, "-m", "src.params", "data=real"], cwd=tmp_path, capture_output=True,
                            text=True, check=False)
    assert result.returncode == 1, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("error: params: config key data.ade20k_root: is not set"), lines[0]
    assert "Traceback" not in result.stderr and "wrote" not in result.stdout
    assert (tmp_path / "params.yaml").read_bytes() == before
    assert PARAMS_FILE.read_bytes() == before


@pytest.fixture(scope="module")
def committed() -> dict:
    return yaml.safe_load(PARAMS_FILE.read_text(encoding="utf-8"))


@pytest.mark.parametrize(("change", "key", "problem"), [
    (lambda params: params["robot"]["roi"].update(extra=1), "robot.roi.extra", "unknown key"),
    (lambda params: params["robot"].update(confirm_frames="many"), "robot.confirm_frames", "many"),
    (lambda params: params["segmentation_training"].update(lerning_rate=0.1), "segmentation_training.lerning_rate",
     "unknown key"),
    (lambda params: params.update(extra_section={}), "extra_section", "unknown key"),
    (lambda params: params["optimizers"]["sgd"].update(learning_rate=-1.0), "optimizers.sgd.learning_rate",
     "-1.0 must be > 0.0"),
    (lambda params: params["inference"].update(confidence_threshold=3.0), "inference.confidence_threshold",
     "3.0 must be within [0.0, 1.0]"),
    (lambda params: params["roughness"].update(neighbours=2), "roughness.neighbours", "within 3..1000"),
    (lambda params: params["traverse"]["courses"][1]["segments"][0].update(material="lava"),
     "traverse.courses[1].segments[0].material", "'lava' must be one of"),
    (lambda params: params["traverse"]["courses"][0]["segments"][2].update(length_m="long"),
     "traverse.courses[0].segments[2].length_m", "'long'"),
    (lambda params: params["traverse"]["courses"][0]["segments"][1].update(colour="red"),
     "traverse.courses[0].segments[1].colour", "unknown key"),
    (lambda params: params["traverse"]["courses"][2]["segments"][3].pop("height_std_cm"),
     "traverse.courses[2].segments[3].height_std_cm", "is not set"),
    (lambda params: params["traverse"]["courses"][3].pop("light"), "traverse.courses[3].light", "is not set"),
    (lambda params: params["traverse"]["courses"][1]["segments"][2].update(length_m=0.25),
     "traverse.courses[1].segments[2].length_m", "not more than half the ground under the ROI"),
    (lambda params: params["traverse"]["courses"][2].update(name="default"), "traverse.courses[2].name",
     "names two courses"),
    (lambda params: params["traverse"]["courses"][1].update(segments=[
        {**params["traverse"]["courses"][1]["segments"][0], "length_m": 0.5}]), "traverse.courses[1].segments",
     "0.5 m in all is shorter than one frame (128 rows at 6 mm)"),
    (lambda params: params["traverse"]["courses"][1].update(name="../up"), "traverse.courses[1].name",
     "it names a file"),
    (lambda params: params["robot"]["states"]["bent"].update(height=1), "robot.states.bent.height", "unknown key"),
    (lambda params: params["benchmark"].update(sizes=[32, 64]), "benchmark.sizes", "not a ListConfig"),
    (lambda params: params["robot"].update(hold_distance_m=float("inf")), "robot.hold_distance_m", "inf"),
    (lambda params: params["camera_split"].update(near_width=[0.0, 0.5]), "camera_split.near_width[0]",
     "0.0 must be within (0.0, 1.0]"),
    (lambda params: params["camera_split"].update(jpeg_quality=[80, 20]), "camera_split.jpeg_quality",
     "within 1..100"),
], ids=["unknown-nested-key", "wrong-type", "misspelt-key", "unknown-section", "learning-rate", "threshold",
        "neighbours", "list-item", "list-item-type", "list-item-unknown-key", "course-missing-field",
        "course-missing-light", "segment-too-short", "course-twice", "course-too-short", "course-name",
        "dict-item-unknown-key",
        "list-of-lists", "infinite", "camera-view", "camera-jpeg"])
@pytest.mark.parametrize("form", ["dict", "DictConfig", "file"])
def test_a_bad_value_anywhere_is_one_config_error_naming_its_full_path(committed, tmp_path, change, key, problem,
                                                                      form):
    params = copy.deepcopy(committed)
    change(params)
    with pytest.raises(ConfigError) as raised:
        if form == "file":
            path = tmp_path / "params.yaml"
            path.write_text(yaml.safe_dump(params), encoding="utf-8")
            load_params(path)
        else:
            as_params(params if form == "dict" else OmegaConf.create(params))
    assert raised.value.key == key
    assert str(raised.value).startswith(f"config key {key}: ") and problem in raised.value.problem
    assert "\n" not in str(raised.value)
    assert not isinstance(raised.value, ValueError)


@pytest.mark.parametrize("profile", ["smoke", "default", "thesis"])
def test_every_configured_network_builds(profile):
    from src.models import build_model

    params = yaml.safe_load(compose_params([f"profile={profile}"]))
    for name, settings in params["models"].items():
        assert build_model(name, 6, **settings) is not None
    models = as_params(params).models
    for name in params["models"]:
        assert models.of(name) == params["models"][name]
    assert params["model"] in params["models"] and params["optimizer"] in params["optimizers"]


def test_the_thesis_profile_starts_each_network_from_its_own_weights(tmp_path):
    """train_segmentation@enet reads segmentation_training.pretrained.enet, an ENet file in the layout of
    models.enet.layout; SegNet reads the Cityscapes file that compare_init also reads."""
    import torch

    from src.models.trained import build_segmentation_network
    from src.models.weights import save_weights

    enet_file = tmp_path / "enet_cityscapes.pt"
    params = as_params(yaml.safe_load(compose_params(["profile=thesis",
                                                      f"segmentation_training.pretrained.enet={enet_file}"])))
    training = params.segmentation_training
    assert training.pretrained_for("segnet") == params.init_comparison.weights["cityscapes"]
    assert training.pretrained_for("enet") == str(enet_file) and params.models.enet.layout == "caffe"
    published = build_segmentation_network("enet", params.models)
    save_weights(enet_file, published, network="enet", layout="caffe", preprocessing="caffe_bgr")
    started = build_segmentation_network("enet", params.models, training.pretrained_for("enet"))
    for (name, tensor), expected in zip(started.state_dict().items(), published.state_dict().values(), strict=True):
        assert torch.equal(tensor, expected), name
