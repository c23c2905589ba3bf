"""The input convention of a network's weights: applied as its first layer, kept in its weights
file, checked against a pretrained file's, and part of the exported ONNX graph."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from src.core.config import as_settings
from src.core.config.models import PREPROCESSINGS, ModelsSettings
from src.core.errors import ConfigError, DataError
from src.models import build_model
from src.models.preprocessing import ILSVRC_MEAN_BGR, IMAGENET_MEAN, IMAGENET_STD, InputConvention
from src.models.segnet import SegNet
from src.models.trained import build_segmentation_network
from src.models.weights import save_weights

PIXEL = (200, 100, 50)                                     # R, G, B


def converted(name: str) -> list[float]:
    x = torch.tensor(PIXEL, dtype=torch.float32).view(1, 3, 1, 1) / 255.0
    return InputConvention(name)(x).flatten().tolist()


def test_each_convention_by_hand():
    r, g, b = PIXEL
    assert converted("unit") == pytest.approx([r / 255, g / 255, b / 255])
    assert converted("imagenet") == pytest.approx(
        [(v / 255 - m) / s for v, m, s in zip(PIXEL, IMAGENET_MEAN, IMAGENET_STD, strict=True)])
    assert converted("caffe_bgr") == pytest.approx([b, g, r], abs=1e-4)
    assert converted("caffe_bgr_mean") == pytest.approx(
        [v - m for v, m in zip((b, g, r), ILSVRC_MEAN_BGR, strict=True)], abs=1e-4)


@pytest.mark.parametrize("network", ["segnet", "enet", "fcn8s"])
def test_a_network_sees_its_convention_and_unit_changes_nothing(network):
    """The same weights under caffe_bgr give, on RGB/255, what they give under unit on BGR 0-255."""
    torch.manual_seed(0)
    unit = build_model(network, 6, preprocessing="unit").eval()
    caffe = build_model(network, 6, preprocessing="caffe_bgr").eval()
    caffe.load_state_dict(unit.state_dict())                    # the convention holds no weights
    image = torch.rand(2, 3, 37, 53)
    with torch.no_grad():
        expected = unit(image[:, [2, 1, 0]] * 255.0)
        np.testing.assert_allclose(caffe(image).numpy(), expected.numpy(), rtol=1e-4, atol=1e-3)
    assert set(unit.state_dict()) == set(caffe.state_dict())


def test_a_pretrained_file_of_another_convention_is_refused_naming_the_key(tmp_path):
    path = tmp_path / "caffe.pt"
    save_weights(path, SegNet(11, width=0.125, preprocessing="caffe_bgr"), network="segnet", preprocessing="caffe_bgr")
    models = {"segnet": {"width": 0.125}, "enet": {}, "fcn8s": {"width": 0.125}}
    with pytest.raises(DataError, match=r"caffe.pt: segmentation_training\.pretrained\.segnet: its weights expect "
                                        r"'caffe_bgr' input, the network is built for "
                                        r"'unit': set models.segnet.preprocessing=caffe_bgr"):
        build_segmentation_network("segnet", as_settings(ModelsSettings, models), str(path))
    models["segnet"]["preprocessing"] = "caffe_bgr"
    model = build_segmentation_network("segnet", as_settings(ModelsSettings, models), str(path))
    assert model.input_convention.name == "caffe_bgr"


def test_a_torchvision_vgg16_state_dict_needs_imagenet_input(tmp_path):
    model = SegNet(6, width=0.125)
    state = {}
    convs = [m for m in model.encoder.modules() if isinstance(m, torch.nn.Conv2d)]
    for number, conv in enumerate(convs):
        state[f"features.{2 * number}.weight"], state[f"features.{2 * number}.bias"] = conv.weight, conv.bias
    path = tmp_path / "vgg16.pt"
    torch.save(state, path)
    models = as_settings(ModelsSettings, {"segnet": {"width": 0.125}, "enet": {}, "fcn8s": {}})
    with pytest.raises(DataError, match="expect 'imagenet' input"):
        build_segmentation_network("segnet", models, str(path))


def test_an_unknown_convention_is_a_config_error():
    assert PREPROCESSINGS == ("unit", "imagenet", "caffe_bgr", "caffe_bgr_mean")
    with pytest.raises(ConfigError, match=r"models.enet.preprocessing: .*'rgb'"):
        as_settings(ModelsSettings, {"segnet": {}, "enet": {"preprocessing": "rgb"}, "fcn8s": {}}, "models")


def test_the_onnx_graph_holds_the_conversion(tmp_path):
    """The deployed graph takes RGB / 255 like every other path, whatever its weights expect."""
    from src.deploy.export import export_onnx, onnx_max_abs_diff

    torch.manual_seed(0)
    model = SegNet(6, width=0.125, preprocessing="caffe_bgr_mean").eval()
    path = export_onnx(model, tmp_path / "model.onnx", 32, 48)
    assert max(onnx_max_abs_diff(model, path, torch.rand(1, 3, 32, 48)).values()) < 1e-3
