"""Winograd F(2x2, 3x3) (src/inference/winograd.py): parity with the direct convolution (float64:
exact up to rounding; float32: within a small factor of the direct one's error), which layers are
replaced, and the records of `python -m benchmarks.winograd`. No assertion on times."""

from __future__ import annotations

import argparse
import json

import pytest
import torch
from torch import nn
from torch.nn import functional

from benchmarks import winograd
from src.inference.compiled import CompiledNetwork
from src.inference.timing import randomise_batchnorm
from src.inference.winograd import CHOICES, WinogradConv2d, pays_off, supports, with_winograd
from src.models import build_model
from src.models.fold import fold_batchnorm


@pytest.mark.parametrize(("channels", "out", "height", "width", "batch", "bias"),
                         [(8, 5, 13, 10, 2, True), (3, 4, 1, 1, 1, False), (4, 6, 2, 7, 1, True),
                          (16, 32, 9, 9, 3, False), (5, 3, 1, 8, 2, True)])
def test_it_equals_the_direct_convolution_in_float64(channels, out, height, width, batch, bias):
    torch.manual_seed(0)
    conv = nn.Conv2d(channels, out, 3, padding=1, bias=bias).double()
    image = torch.randn(batch, channels, height, width, dtype=torch.float64)
    with torch.no_grad():
        result = WinogradConv2d(conv)(image)
        assert result.shape == (batch, out, height, width)
        torch.testing.assert_close(result, conv(image), rtol=0, atol=1e-12)


@pytest.mark.parametrize("memory_format", [torch.contiguous_format, torch.channels_last])
def test_in_float32_its_error_is_of_the_direct_convolutions_order(memory_format):
    torch.manual_seed(1)
    conv = nn.Conv2d(256, 256, 3, padding=1)
    image = torch.randn(1, 256, 12, 18).contiguous(memory_format=memory_format)
    with torch.no_grad():
        exact = functional.conv2d(image.double(), conv.weight.double(), conv.bias.double(), padding=1)
        direct = (conv(image).double() - exact).abs().max().item()
        winograd = (WinogradConv2d(conv)(image).double() - exact).abs().max().item()
    assert winograd <= 4 * direct          # the transforms' additions round too: a small constant factor
    assert winograd < 1e-5


@pytest.mark.parametrize("conv", [nn.Conv2d(4, 4, 3, stride=2, padding=1), nn.Conv2d(4, 4, 3, padding=2, dilation=2),
                                  nn.Conv2d(4, 4, 3, padding=1, groups=2), nn.Conv2d(4, 4, 1),
                                  nn.Conv2d(4, 4, 3), nn.Conv2d(4, 4, 3, padding=1, padding_mode="reflect"),
                                  nn.ConvTranspose2d(4, 4, 3, padding=1)])
def test_other_convolutions_are_refused(conv):
    assert not supports(conv)
    with pytest.raises(ValueError, match="3x3, stride-1, padding-1"):
        WinogradConv2d(conv)


def test_the_wide_rule_replaces_the_deep_segnet_layers_only():
    model = build_model("segnet", 6).eval()
    replaced = with_winograd(model)
    chosen = {name for name, module in replaced.named_modules() if isinstance(module, WinogradConv2d)}
    expected = {name for name, module in model.named_modules() if supports(module)
                and min(module.in_channels, module.out_channels) >= 128
                and max(module.in_channels, module.out_channels) >= 256}
    assert chosen == expected and len(chosen) == 18           # VGG stages 3-5 (9 layers) and their mirrors
    assert pays_off(nn.Conv2d(128, 256, 3, padding=1)) and not pays_off(nn.Conv2d(128, 128, 3, padding=1))
    assert not pays_off(nn.Conv2d(64, 512, 3, padding=1))
    assert not any(isinstance(module, WinogradConv2d) for module in model.modules())      # the original is kept
    assert not any(isinstance(module, WinogradConv2d) for module in with_winograd(build_model("enet", 6)).modules())


def test_everywhere_replaces_every_supported_convolution_and_the_network_gives_its_outputs():
    torch.manual_seed(0)
    model = fold_batchnorm(randomise_batchnorm(build_model("segnet", 6, width=0.25).eval(), seed=0)).double()
    replaced = with_winograd(model, "everywhere")
    assert sum(isinstance(module, WinogradConv2d) for module in replaced.modules()) == 26
    assert not any(isinstance(module, WinogradConv2d) for module in with_winograd(model, "none").modules())
    image = torch.rand(2, 3, 48, 80, dtype=torch.float64)
    with torch.no_grad():
        torch.testing.assert_close(replaced(image), model(image), rtol=0, atol=1e-9)
    with pytest.raises(ValueError, match="unknown Winograd choice 'all': choose " + ", ".join(CHOICES)):
        with_winograd(model, "all")


@pytest.mark.slow
def test_the_compiled_network_with_winograd_gives_eager_outputs():
    torch.manual_seed(0)
    model = nn.Sequential(nn.Conv2d(3, 32, 3, padding=1), nn.BatchNorm2d(32), nn.ReLU(),
                          nn.Conv2d(32, 32, 3, padding=1), nn.ReLU()).eval()
    randomise_batchnorm(model, seed=0)
    compiled = CompiledNetwork(model, winograd="everywhere")
    assert sum(isinstance(module, WinogradConv2d) for module in compiled.modules()) == 2
    image = torch.rand(1, 3, 21, 30)
    with torch.inference_mode():
        torch.testing.assert_close(compiled(image), model(image), rtol=0, atol=1e-4)


def test_the_script_lists_every_layer_shape_with_its_count():
    """The shapes the script times (all of them by default; the test below times three of them)."""
    segnet = build_model("segnet", 6).eval()
    shapes = winograd.layer_shapes(segnet, 16, 32)
    assert sum(shapes.values()) == sum(map(supports, segnet.modules())) == 26
    assert len(shapes) == 13 and shapes[(512, 512, 2, 4)] == 4 and shapes[(512, 512, 1, 2)] == 6
    assert shapes[(3, 64, 16, 32)] == 1 and shapes[(64, 6, 16, 32)] == 1       # the first and last layers
    assert winograd.channel_pairs("3:64,512:512") == {(3, 64), (512, 512)}
    for bad in ("3x64", "3:64:1", "", "a:b"):
        with pytest.raises(argparse.ArgumentTypeError, match="--channels takes IN:OUT pairs"):
            winograd.channel_pairs(bad)


@pytest.mark.slow
def test_the_script_times_the_layer_shapes_and_compares_the_trained_network(tiny_segmentation_workspace, tmp_path):
    """Every step of the script, with the layer timings of two of the 13 shapes (--channels; each shape is
    compiled twice, seconds each): the first layer (3 input channels, not replaced) and a deep one
    (512:256 at 2x4, replaced)."""
    workspace = tiny_segmentation_workspace
    output = tmp_path / "winograd.json"
    result = winograd.main(["--size", "16x32", "--runs", "1", "--warmup", "0", "--threads", "1",
                             "--channels", "3:64,512:256",
                             "--params", str(workspace / "params.yaml"), "--terrain", str(workspace / "terrain"),
                             "--models-dir", str(workspace / "models"), "--out", str(output)])
    assert json.loads(output.read_text()) == json.loads(json.dumps(result))
    shapes = winograd.layer_shapes(build_model("segnet", 6).eval(), 16, 32)
    timed = [(layer["in_channels"], layer["out_channels"], layer["size"], layer["layers"])
             for layer in result["layers"]]
    assert timed == [(3, 64, "16x32", shapes[(3, 64, 16, 32)]), (512, 256, "2x4", shapes[(512, 256, 2, 4)])]
    assert [layer["replaced"] for layer in result["layers"]] == [False, True]
    for layer in result["layers"]:
        assert layer["replaced"] == pays_off(nn.Conv2d(layer["in_channels"], layer["out_channels"], 3, padding=1))
        assert layer["direct_ms"] > 0 and layer["winograd_ms"] > 0
        assert 0 <= layer["winograd_max_error"] < 1e-4 and 0 <= layer["direct_max_error"] < 1e-4
    trained = result["trained"]
    assert trained["val_images"] == 3 and trained["size"] == "32x64" and trained["winograd_layers"] > 0
    assert set(trained["paths"]) == {"folded", "compiled", "compiled_winograd_everywhere"}
    for path in trained["paths"].values():
        assert 0.99 <= path["logits_within_tolerance"] <= 1 and 0.99 <= path["label_agreement_vs_eager"] <= 1
        assert path["val_mean_iou"]["without_threshold"] == pytest.approx(
            trained["eager_val_mean_iou"]["without_threshold"], abs=0.01)
