"""ENet (src/models/enet.py): shapes for any size, the roughness tap, parameter count, gradients,
dropout only in training, the BN-after-conv convention, and index-driven unpooling."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F
from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

from src.inference.timing import randomise_batchnorm
from src.models.enet import (
    DownsamplingBottleneck,
    ENet,
    InitialBlock,
    RegularBottleneck,
    UpsamplingBottleneck,
)


def half(size: int) -> int:
    return math.ceil(size / 2)


@pytest.fixture(scope="module")
def model() -> ENet:
    torch.manual_seed(0)
    return ENet(num_classes=6).eval()


@pytest.mark.parametrize("size", [(192, 384), (250, 500), (37, 53)])
def test_output_and_tap_shapes(model, size):
    height, width = size
    with torch.inference_mode():
        logits, tap = model.forward_with_tap(torch.randn(2, 3, height, width))
    assert logits.shape == (2, 6, height, width)
    assert torch.isfinite(logits).all()
    quarter = (half(half(height)), half(half(width)))
    assert tap.features.shape == (2, 64, *quarter)
    (indices, pooled_from), (last_indices, last_size) = tap.unpool_steps
    assert pooled_from == (half(height), half(width))
    assert indices.shape == (2, 16, *quarter)
    assert indices.dtype == torch.int64
    assert 0 <= int(indices.min()) and int(indices.max()) < pooled_from[0] * pooled_from[1]
    assert last_indices is None and last_size == (height, width)
    assert model.branch_channels["pool2"] == (tap.features.shape[1], [indices.shape[1], None])


def test_forward_equals_forward_with_tap(model):
    x = torch.randn(1, 3, 40, 72)
    with torch.inference_mode():
        assert torch.equal(model(x), model.forward_with_tap(x)[0])


def test_other_input_channels():
    net = ENet(num_classes=3, in_channels=1).eval()
    with torch.inference_mode():
        assert net(torch.randn(1, 1, 33, 48)).shape == (1, 3, 33, 48)


@pytest.mark.parametrize("num_classes", [6, 7, 11, 12])
def test_parameter_count(num_classes, capsys):
    count = sum(p.numel() for p in ENet(num_classes).parameters())
    assert 340_000 <= count <= 400_000   # the paper: 0.37 M
    assert capsys.readouterr().out == ""


def test_table1_layout(model):
    assert isinstance(model.initial, InitialBlock)
    kinds = [(block.kind, block.dilation) for block in model.stage2]
    assert kinds == [(block.kind, block.dilation) for block in model.stage3]
    assert kinds == [("regular", 1), ("dilated", 2), ("asymmetric", 1), ("dilated", 4),
                     ("regular", 1), ("dilated", 8), ("asymmetric", 1), ("dilated", 16)]
    assert len(model.stage1) == 4 and len(model.stage4) == 2
    assert isinstance(model.stage5, RegularBottleneck)
    dilations = [m.dilation[0] for m in model.stage2.modules() if isinstance(m, nn.Conv2d) and m.kernel_size == (3, 3)]
    assert dilations == [1, 2, 4, 1, 8, 16]
    asymmetric = [m.kernel_size for m in model.stage3.modules() if isinstance(m, nn.Conv2d) and 5 in m.kernel_size]
    assert asymmetric == [(5, 1), (1, 5)] * 2
    # PReLU in the encoder, ReLU in the decoder
    encoder = [model.initial, model.stage1_down, model.stage1, model.stage2_down, model.stage2, model.stage3]
    decoder = [model.stage4_up, model.stage4, model.stage5_up, model.stage5]
    assert not any(isinstance(m, nn.ReLU) for part in encoder for m in part.modules())
    assert not any(isinstance(m, nn.PReLU) for part in decoder for m in part.modules())


def test_dropout_rates(model):
    stage1 = [model.stage1_down, model.stage1]
    later = [model.stage2_down, model.stage2, model.stage3, model.stage4_up, model.stage4, model.stage5_up,
             model.stage5]
    assert {m.p for part in stage1 for m in part.modules() if isinstance(m, nn.Dropout2d)} == {0.01}
    assert {m.p for part in later for m in part.modules() if isinstance(m, nn.Dropout2d)} == {0.1}
    assert sum(isinstance(m, nn.Dropout2d) for m in model.modules()) == 1 + 4 + 1 + 16 + 1 + 2 + 1 + 1


def test_gradient_reaches_every_parameter():
    torch.manual_seed(1)
    net = ENet(num_classes=6).train()
    logits = net(torch.randn(2, 3, 32, 48))
    F.cross_entropy(logits, torch.randint(0, 6, (2, 32, 48))).backward()
    missing = [name for name, p in net.named_parameters() if p.grad is None]
    assert missing == []
    assert all(torch.isfinite(p.grad).all() for p in net.parameters())


def test_eval_is_deterministic_and_dropout_only_in_training():
    torch.manual_seed(2)
    net = ENet(num_classes=6)
    x = torch.randn(2, 3, 48, 64)
    net.eval()
    with torch.no_grad():
        first, second = net(x), net(x)
    assert torch.equal(first, second)
    net.train()
    with torch.no_grad():
        torch.manual_seed(3)
        a = net(x)
        torch.manual_seed(4)
        b = net(x)
        torch.manual_seed(3)
        a_again = net(x)
    assert not torch.allclose(a, b)          # different dropout masks
    assert torch.allclose(a, a_again)        # the same mask: the only randomness is dropout
    for module in net.modules():             # without dropout, train mode is deterministic too
        if isinstance(module, nn.Dropout2d):
            module.p = 0.0
    with torch.no_grad():
        torch.manual_seed(3)
        c = net(x)
        torch.manual_seed(4)
        d = net(x)
    assert torch.equal(c, d)


def test_every_batchnorm_directly_follows_a_convolution(model):
    following = 0
    for container in model.modules():
        if not isinstance(container, nn.Sequential):
            continue
        children = list(container.children())
        for previous, module in zip([None, *children], children, strict=False):
            if isinstance(module, nn.BatchNorm2d):
                assert isinstance(previous, (nn.Conv2d, nn.ConvTranspose2d)), container
                assert previous.out_channels == module.num_features
                following += 1
    assert following == sum(isinstance(m, nn.BatchNorm2d) for m in model.modules())


def _fold(net: nn.Module) -> nn.Module:
    """Merge each conv-BN pair with torch's own fusion helper (independent of src.models.fold)."""
    for container in net.modules():
        if isinstance(container, nn.Sequential):
            names = [name for name, _ in container.named_children()]
            for first, second in zip(names, names[1:], strict=False):
                conv, norm = getattr(container, first), getattr(container, second)
                if isinstance(norm, nn.BatchNorm2d):
                    transpose = isinstance(conv, nn.ConvTranspose2d)
                    setattr(container, first, fuse_conv_bn_eval(conv, norm, transpose=transpose))
                    setattr(container, second, nn.Identity())
    return net


def test_folding_batchnorm_keeps_the_output():
    torch.manual_seed(5)
    net = ENet(num_classes=6)
    with torch.no_grad():
        randomise_batchnorm(net, seed=5)     # non-trivial statistics, so folding changes the weights
    net.eval()
    x = torch.randn(1, 3, 37, 53)
    with torch.no_grad():
        expected = net(x)
        folded = _fold(net)
        assert not any(isinstance(m, nn.BatchNorm2d) for m in folded.modules())
        assert torch.allclose(folded(x), expected, atol=1e-4, rtol=1e-4)


def _identity_batchnorm(norm: nn.BatchNorm2d) -> None:
    norm.running_mean.zero_()
    norm.running_var.fill_(1.0 - norm.eps)   # (x - 0) / sqrt(1 - eps + eps) = x exactly
    norm.weight.fill_(1.0)
    norm.bias.zero_()


def test_downsampling_keeps_indices_and_size():
    block = DownsamplingBottleneck(4, 16).eval()
    x = torch.randn(2, 4, 7, 9)
    with torch.no_grad():
        out, indices, size = block(x)
    _, expected = F.max_pool2d(x, 2, 2, ceil_mode=True, return_indices=True)
    assert out.shape == (2, 16, 4, 5)
    assert size == (7, 9)
    assert torch.equal(indices, expected)


def test_upsampling_bottleneck_restores_values_to_the_argmax_positions():
    """4x4 plane, one positive maximum per 2x2 cell: with an identity main branch and a silenced
    extension, the block must put each pooled value back where it came from, zeros elsewhere."""
    x = torch.tensor([[1.0, 0.0, 0.0, 0.0],
                      [0.0, 0.0, 0.0, 2.0],
                      [0.0, 3.0, 0.0, 0.0],
                      [0.0, 0.0, 4.0, 0.0]]).expand(1, 4, 4, 4).clone()
    x = x * torch.arange(1.0, 5.0).view(1, 4, 1, 1)      # a different scale per channel
    pooled, indices = F.max_pool2d(x, 2, 2, ceil_mode=True, return_indices=True)
    assert pooled[0, 0].tolist() == [[1.0, 2.0], [3.0, 4.0]]
    block = UpsamplingBottleneck(4, 4).eval()
    with torch.no_grad():
        block.shortcut[0].weight.copy_(torch.eye(4).view(4, 4, 1, 1))
        _identity_batchnorm(block.shortcut[1])
        block.expansion[1].weight.zero_()                 # extension output: exactly zero
        block.expansion[1].bias.zero_()
        out = block(pooled, indices, (4, 4))
        assert torch.equal(out, x)
        # an odd target size: the extension (transposed conv) is cropped to it as well
        odd = torch.randn(1, 4, 5, 3).abs()
        pooled_odd, indices_odd = F.max_pool2d(odd, 2, 2, ceil_mode=True, return_indices=True)
        restored = block(pooled_odd, indices_odd, (5, 3))
    assert restored.shape == (1, 4, 5, 3)
    mask = torch.zeros(15, dtype=torch.bool).repeat(4, 1)
    mask.scatter_(1, indices_odd[0].flatten(1), True)
    mask = mask.view(1, 4, 5, 3)
    assert torch.equal(restored[mask], odd[mask])
    assert (restored[~mask] == 0).all()


def test_upsampling_bottleneck_output_size_for_any_size():
    block = UpsamplingBottleneck(8, 4).eval()
    for size in [(2, 2), (3, 5), (10, 7), (63, 125)]:
        x = torch.randn(1, 4, *size)
        pooled, indices = F.max_pool2d(x, 2, 2, ceil_mode=True, return_indices=True)
        with torch.no_grad():
            out = block(torch.randn(1, 8, *pooled.shape[-2:]), indices, size)
        assert out.shape == (1, 4, *size)


def test_no_max_unpool(model, monkeypatch):
    assert not any(isinstance(m, nn.MaxUnpool2d) for m in model.modules())

    def forbidden(*args, **kwargs):
        raise AssertionError("F.max_unpool2d does not export to ONNX: use layers.unpool")

    monkeypatch.setattr(F, "max_unpool2d", forbidden)
    monkeypatch.setattr(torch, "max_unpool2d", forbidden, raising=False)
    with torch.inference_mode():
        assert model(torch.randn(1, 3, 24, 40)).shape == (1, 6, 24, 40)


def test_rejects_bad_arguments():
    with pytest.raises(ValueError):
        ENet(num_classes=0)
    with pytest.raises(ValueError):
        RegularBottleneck(64, kind="deformable")
    with pytest.raises(ValueError):
        DownsamplingBottleneck(64, 32)
    with pytest.raises(ValueError):
        InitialBlock(in_channels=16, out_channels=16)
