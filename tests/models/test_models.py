"""The networks (App. B.1.2, Sec. III-B): shapes, parameter counts, unpooling, BN folding, freezing, the
roughness branch's ablation switches, the confidence rule, and weight loading."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F
from torch import nn

from src.core.config.models import MODEL_NAMES
from src.core.terrain_classes import UNLABELLED
from src.evaluation.confidence import WithConfidenceRule, labels_from_logits, predict
from src.inference import timing
from src.models import build_model
from src.models.enet import ENet
from src.models.fcn8s import FCN8s
from src.models.fold import fold_batchnorm
from src.models.freeze import freeze_first_n_convs
from src.models.layers import convolve_top_left_unpooled, max_pool_with_indices, unpool, unpool_top_left
from src.models.roughness_branch import UpProjection
from src.models.segnet import SegNet, load_pretrained, load_vgg16_encoder
from src.models.terrain_model import TerrainModel

SIZES = [(192, 384), (250, 500), (37, 53)]


def parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def randomise_batchnorm(model: nn.Module, seed: int = 0) -> nn.Module:
    """Non-trivial BN statistics and affine parameters (src.inference.timing's), in eval mode."""
    return timing.randomise_batchnorm(model, seed).eval()


@pytest.mark.parametrize("size", SIZES)
def test_segnet_and_fcn8s_keep_the_input_size(size):
    x = torch.randn(1, 3, *size)
    with torch.inference_mode():
        assert SegNet(6, width=0.125).eval()(x).shape == (1, 6, *size)
        assert FCN8s(6, width=0.0625).eval()(x).shape == (1, 6, *size)


@pytest.mark.parametrize("size", SIZES)
def test_combined_model_returns_both_heads_at_the_input_size(size):
    model = TerrainModel(SegNet(6, width=0.125)).eval()
    with torch.inference_mode():
        logits, roughness = model(torch.randn(2, 3, *size))
    assert logits.shape == (2, 6, *size) and roughness.shape == (2, *size)
    assert (roughness >= 0).all()


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_build_model_builds_every_network(name):
    model = build_model(name, 6, **({"width": 0.125} if "enet" not in name else {})).eval()
    with torch.inference_mode():
        output = model(torch.randn(1, 3, 48, 80))
    logits = output[0] if isinstance(output, tuple) else output
    assert logits.shape == (1, 6, 48, 80)
    if isinstance(output, tuple):
        assert output[1].shape == (1, 48, 80)


def test_the_configurable_names_are_what_the_code_builds():
    """The schema's name tuples (what a config may choose) and the code's tables (what it can build)
    are the same names."""
    from src import models
    from src.core.config import as_settings
    from src.core.config.models import (
        NAMED_BRANCHES,
        SEGMENTATION_NETWORKS,
        TRAINED_NETWORKS,
        WITH_ROUGHNESS,
        ModelsSettings,
    )
    from src.core.config.training import LOSSES
    from src.train.losses import LOSS_FUNCTIONS

    assert tuple(LOSS_FUNCTIONS) == LOSSES
    assert models.MODEL_NAMES == MODEL_NAMES == SEGMENTATION_NETWORKS + WITH_ROUGHNESS
    assert set(TRAINED_NETWORKS) <= set(SEGMENTATION_NETWORKS)
    assert WITH_ROUGHNESS == (*(f"{network}_roughness" for network in TRAINED_NETWORKS), *NAMED_BRANCHES)
    realtime = build_model("enet_roughness_realtime", 6)        # a named branch: its settings, then the caller's
    assert realtime.roughness.up_second is None and realtime.roughness.up_first.main[0].kernel_size == (3, 3)
    assert build_model("enet_roughness_realtime", 6, resolution="full").roughness.up_second is not None
    settings = as_settings(ModelsSettings, {"segnet": {"width": 0.125}, "enet": {}, "fcn8s": {"width": 0.0625}},
                           "models")
    for name in MODEL_NAMES:                      # each name, with the keywords its section gives
        assert isinstance(build_model(name, 6, **settings.of(name)), nn.Module), name


def test_build_model_rejects_unknown_names_and_misplaced_options():
    with pytest.raises(ValueError, match="unknown model 'unet'"):
        build_model("unet", 6)
    with pytest.raises(ValueError, match="roughness branch"):
        build_model("segnet", 6, skip=False)


@pytest.mark.parametrize("network", [lambda: SegNet(6, width=0.125), lambda: ENet(6)], ids=["segnet", "enet"])
def test_tap_alone_equals_the_tap_of_the_full_pass(network):
    torch.manual_seed(0)
    model, x = network().eval(), torch.randn(2, 3, 50, 70)
    with torch.inference_mode():
        alone, (_, full) = model.tap(x), model.forward_with_tap(x)
    assert torch.equal(alone.features, full.features)
    for (a_indices, a_size), (b_indices, b_size) in zip(alone.unpool_steps, full.unpool_steps, strict=True):
        assert a_size == b_size and (a_indices is None) == (b_indices is None)
        assert a_indices is None or torch.equal(a_indices, b_indices)


def test_enet_roughness_variant_attaches_to_stage_one():
    model = TerrainModel(ENet(6)).eval()
    _, tap = model.segmentation.forward_with_tap(torch.randn(1, 3, 50, 70))
    assert tap.features.shape[1] == 64 and tap.unpool_steps[1][0] is None     # top-left for the last step
    with torch.inference_mode():
        assert model(torch.randn(2, 3, 50, 70))[1].shape == (2, 50, 70)


def test_parameter_counts_match_the_published_networks():
    assert parameters(SegNet(11)) == pytest.approx(29.45e6, rel=0.005)   # SegNet paper, 11 classes
    assert parameters(FCN8s(21)) == pytest.approx(134.5e6, rel=0.005)    # FCN-8s, 21 classes (~134 M)
    assert parameters(ENet(6)) == pytest.approx(0.37e6, rel=0.03)        # ENet paper: 0.37 M


def test_segnet_tap_is_pool2_with_the_pool2_and_pool1_indices():
    model = SegNet(6, width=0.25).eval()
    _, tap = model.forward_with_tap(torch.randn(1, 3, 50, 70))
    assert tap.features.shape == (1, 32, 13, 18)             # ceil(50/4), ceil(70/4); 128 * 0.25 channels
    (pool2, size2), (pool1, size1) = tap.unpool_steps
    assert pool2.shape == (1, 32, 13, 18) and size2 == (25, 35)
    assert pool1.shape == (1, 16, 25, 35) and size1 == (50, 70)


def test_unpool_restores_values_to_their_argmax_positions():
    x = torch.tensor([[[[1.0, 9.0, 2.0, 0.0],
                        [3.0, 4.0, 0.0, 8.0],
                        [7.0, 0.0, 5.0, 6.0],
                        [0.0, 2.0, 1.0, 0.5]]]])
    pooled, indices = max_pool_with_indices(x)
    assert pooled.flatten().tolist() == [9.0, 8.0, 7.0, 6.0]
    expected = torch.zeros_like(x)
    for row, column, value in [(0, 1, 9.0), (1, 3, 8.0), (2, 0, 7.0), (2, 3, 6.0)]:
        expected[0, 0, row, column] = value
    assert torch.equal(unpool(pooled, indices, (4, 4)), expected)
    assert torch.equal(unpool(pooled, indices, (4, 4)), F.max_unpool2d(pooled, indices, 2, 2))


def test_unpool_equals_max_unpool2d_on_odd_sizes_and_batches():
    x = torch.randn(3, 5, 9, 11)
    pooled, indices = max_pool_with_indices(x)
    assert torch.equal(unpool(pooled, indices, (9, 11)),
                       F.max_unpool2d(pooled, indices, 2, 2, output_size=(9, 11)))


def test_top_left_unpooling_places_each_value_at_its_cell_corner():
    values = torch.arange(1.0, 7.0).view(1, 1, 2, 3)
    out = unpool_top_left(values, (4, 5))
    assert out.shape == (1, 1, 4, 5)
    assert torch.equal(out[0, 0, ::2, ::2], values[0, 0])
    assert out.sum() == values.sum()


@pytest.mark.parametrize("kernel", [3, 5])
@pytest.mark.parametrize("size", [(10, 12), (9, 12), (10, 11), (9, 11)])
def test_a_convolution_after_top_left_unpooling_skips_the_zeros_exactly(kernel, size):
    """The transposed-convolution form gives the convolution of the unpooled map (the brute-force
    reference) at even and odd sizes, with the same gradients for the weights it trains."""
    torch.manual_seed(kernel)
    conv = nn.Conv2d(4, 3, kernel, padding=kernel // 2)
    values = torch.randn(2, 4, 5, 6, requires_grad=True)
    reference = conv(unpool_top_left(values, size))
    skipped = convolve_top_left_unpooled(values, conv, size)
    assert skipped.shape == reference.shape == (2, 3, *size)
    assert (skipped - reference).abs().max() < 1e-5
    target = torch.randn_like(reference)
    grads = [torch.autograd.grad(((out - target) ** 2).sum(), (values, conv.weight, conv.bias))
             for out in (reference, skipped)]
    for expected, got in zip(*grads, strict=True):
        assert (got - expected).abs().max() < 1e-4
    strided = nn.Conv2d(4, 3, 3, padding=1, stride=2)         # not of that form: run on the unpooled map
    assert torch.equal(convolve_top_left_unpooled(values, strided, size), strided(unpool_top_left(values, size)))


@pytest.mark.parametrize("build", [lambda: SegNet(6, width=0.125), lambda: FCN8s(6, width=0.0625),
                                   lambda: ENet(6), lambda: TerrainModel(SegNet(6, width=0.125)),
                                   lambda: TerrainModel(ENet(6)), lambda: TerrainModel(ENet(6), block="fcrn"),
                                   lambda: TerrainModel(ENet(6), resolution="half")],
                         ids=["segnet", "fcn8s", "enet", "segnet_roughness", "enet_roughness", "enet_roughness_fcrn",
                              "enet_roughness_half"])
def test_folding_keeps_the_outputs(build):
    # Seeded: folding changes float32 rounding, so a max-pool window whose two largest values agree
    # to ~1e-7 may pick another argmax; with a fixed seed the test is the same on every run.
    torch.manual_seed(0)
    model = randomise_batchnorm(build())
    x = torch.randn(2, 3, 50, 70)
    folded = fold_batchnorm(model)
    assert not any(isinstance(m, nn.BatchNorm2d) for m in folded.modules())
    with torch.inference_mode():
        before, after = model(x), folded(x)
    for a, b in zip(before if isinstance(before, tuple) else (before,),
                    after if isinstance(after, tuple) else (after,), strict=True):
        assert (a - b).abs().max() < 1e-4


def test_folding_a_transposed_convolution():
    model = randomise_batchnorm(nn.Sequential(nn.ConvTranspose2d(4, 6, 3, stride=2), nn.BatchNorm2d(6)))
    x = torch.randn(2, 4, 5, 7)
    assert (model(x) - fold_batchnorm(model)(x)).abs().max() < 1e-5


def test_folding_refuses_a_batch_norm_it_cannot_merge():
    model = nn.Sequential(nn.Conv2d(3, 4, 3), nn.ReLU(), nn.BatchNorm2d(4))
    with pytest.raises(ValueError, match="cannot fold"):
        fold_batchnorm(model)


def test_folding_leaves_the_original_untouched():
    model = randomise_batchnorm(SegNet(6, width=0.125))
    state = {k: v.clone() for k, v in model.state_dict().items()}
    fold_batchnorm(model)
    assert all(torch.equal(state[k], v) for k, v in model.state_dict().items())


@pytest.mark.parametrize("n", [0, 1, 2])
def test_frozen_layers_get_no_gradient(n):
    model = SegNet(6, width=0.125)
    frozen = freeze_first_n_convs(model, n)
    assert len(frozen) == n
    model(torch.randn(2, 3, 32, 48)).sum().backward()
    convs = model.encoder_convolutions()
    for number, conv in enumerate(convs[:3]):
        assert (conv.weight.grad is None) == (number < n)


def test_freezing_more_layers_than_exist_is_an_error():
    with pytest.raises(ValueError, match="only"):
        freeze_first_n_convs(nn.Sequential(nn.Conv2d(3, 3, 1)), 2)


def test_frozen_segmentation_trains_only_the_branch_and_keeps_bn_statistics():
    model = TerrainModel(SegNet(6, width=0.125))
    model.freeze_segmentation()
    model.train()
    statistics = model.segmentation.encoder[0][0][1].running_mean.clone()
    logits, roughness = model(torch.randn(2, 3, 32, 48))
    roughness.sum().backward()
    assert all(p.grad is None for p in model.segmentation.parameters())
    assert all(p.grad is not None for p in model.roughness.parameters())
    assert torch.equal(model.segmentation.encoder[0][0][1].running_mean, statistics)
    assert not model.segmentation.training and model.roughness.training


def test_up_projection_ablation_switches():
    five, three = UpProjection(16, 8, main_kernel=5), UpProjection(16, 8, main_kernel=3)
    assert parameters(five) - parameters(three) == 16 * 8 * (25 - 9)
    assert UpProjection(16, 8, skip=False).shortcut is None
    with pytest.raises(ValueError):
        UpProjection(16, 8, main_kernel=7)
    model = TerrainModel(SegNet(6, width=0.125), main_kernel=3, skip=False).eval()
    assert model(torch.randn(1, 3, 32, 48))[1].shape == (1, 32, 48)


def test_the_up_projection_as_the_thesis_and_as_fcrn_have_it():
    thesis, fcrn = UpProjection(16, 8, block="thesis"), UpProjection(16, 8, block="fcrn")
    # App. B.2.2: ReLU after both main convolutions, the shortcut a convolution of its own (no BN)
    assert isinstance(thesis.main[-1], nn.ReLU) and isinstance(fcrn.main[-1], nn.BatchNorm2d)
    assert [type(m) for m in thesis.shortcut] == [nn.Conv2d] and thesis.shortcut[0].bias is not None
    assert [type(m) for m in fcrn.shortcut] == [nn.Conv2d, nn.BatchNorm2d] and fcrn.shortcut[0].bias is None
    assert parameters(thesis) - parameters(fcrn) == 8 - 2 * 8            # a bias instead of BN's weight and bias
    with torch.no_grad():
        thesis.eval()
        main = thesis.main(torch.randn(2, 16, 10, 12))
    assert (main >= 0).all()
    with pytest.raises(ValueError, match="block"):
        UpProjection(16, 8, block="resnet")
    for block in ("thesis", "fcrn"):
        model = build_model("enet_roughness", 6, block=block).eval()
        assert model(torch.randn(1, 3, 33, 47))[1].shape == (1, 33, 47)


@pytest.mark.parametrize("network", ["segnet_roughness", "enet_roughness"])
def test_the_half_resolution_branch_is_the_first_up_projection_upsampled(network):
    """resolution "half": no second up-projection; the head's map at half the input size, upsampled
    bilinearly to the input size (odd sizes included), non-negative, at fewer FLOPs."""
    torch.manual_seed(0)
    settings = {"width": 0.125} if network.startswith("segnet") else {}
    full = build_model(network, 6, **settings).eval()
    half = build_model(network, 6, resolution="half", **settings).eval()
    assert half.roughness.up_second is None
    x = torch.randn(2, 3, 33, 47)
    with torch.inference_mode():
        tap = half.segmentation.forward_with_tap(x)[1]
        branch = half.roughness
        at_half = branch.head(branch.pool_features(branch.up_first(branch.reduce(tap.features),
                                                                   *tap.unpool_steps[0])))
        logits, roughness = half(x)
    assert at_half.shape[-2:] == tap.unpool_steps[0][1]
    assert logits.shape == (2, 6, 33, 47) and roughness.shape == (2, 33, 47) and (roughness >= 0).all()
    expected = F.interpolate(at_half, size=(33, 47), mode="bilinear", align_corners=False)[:, 0]
    assert torch.allclose(roughness, expected)
    assert timing.count_gflops(half, x) < timing.count_gflops(full, x)
    with pytest.raises(ValueError, match="resolution"):
        build_model(network, 6, resolution="quarter", **settings)


def test_confidence_threshold_maps_low_confidence_pixels_to_unlabelled():
    logits = torch.zeros(1, 6, 1, 3)
    logits[0, 2, 0, 0] = 10.0          # confident stone
    logits[0, 4, 0, 1] = 0.5           # argmax road, but p = e^.5 / (e^.5 + 5) ~ 0.25 < 0.4
    labels = labels_from_logits(logits, threshold=0.4)
    assert labels.tolist() == [[[2, UNLABELLED, UNLABELLED]]]
    assert labels_from_logits(logits, threshold=0.0)[0, 0, 1] == 4
    with pytest.raises(ValueError):
        labels_from_logits(logits, threshold=1.5)


def test_predict_gives_labels_in_table_d1_and_non_negative_roughness():
    torch.manual_seed(0)
    model = TerrainModel(SegNet(6, width=0.125))
    labels, roughness = predict(model, torch.randn(2, 3, 40, 64), threshold=0.4)
    assert labels.shape == (2, 40, 64) and labels.dtype == torch.int64
    assert set(labels.unique().tolist()) <= set(range(7)) and (roughness >= 0).all()
    assert not model.training


def test_the_confidence_rule_as_a_module_is_the_rule_on_the_networks_outputs():
    """WithConfidenceRule: the rule inside forward (what the compiled backends fuse) is labels_from_logits
    on the network's logits, with its roughness untouched."""
    torch.manual_seed(0)
    model = TerrainModel(SegNet(6, width=0.125)).eval()
    images = torch.randn(1, 3, 32, 48)
    with torch.inference_mode():
        logits, roughness = model(images)
        for threshold in (0.0, 0.4, 0.9):
            labels, same_roughness = WithConfidenceRule(model, threshold)(images)
            assert torch.equal(labels, labels_from_logits(logits, threshold))
            assert torch.equal(same_roughness, roughness)
    assert (labels == UNLABELLED).any()            # at 0.9 an untrained network is unsure somewhere
    with pytest.raises(ValueError, match="threshold"):
        WithConfidenceRule(model, -0.1)


def _torchvision_like_vgg16_bn(seed: int = 0) -> dict[str, torch.Tensor]:
    """A state dict with torchvision's vgg16_bn `features.*` layout (conv, BN, ReLU, pools)."""
    torch.manual_seed(seed)
    layers, previous = [], 3
    for channels, count in ((64, 2), (128, 2), (256, 3), (512, 3), (512, 3)):
        for _ in range(count):
            layers += [nn.Conv2d(previous, channels, 3, padding=1), nn.BatchNorm2d(channels), nn.ReLU()]
            previous = channels
        layers.append(nn.MaxPool2d(2))
    features = randomise_batchnorm(nn.Sequential(*layers))
    return {f"features.{k}": v for k, v in features.state_dict().items()}


def test_vgg16_bn_weights_load_into_the_encoder_in_order():
    state = _torchvision_like_vgg16_bn()
    model = SegNet(6)
    assert load_vgg16_encoder(model, state) == 13 * 2 + 13 * 5   # conv w, b; BN w, b, mean, var, count
    assert torch.equal(model.encoder[0][0][0].weight, state["features.0.weight"])
    assert torch.equal(model.encoder[4][2][1].running_var, state["features.41.running_var"])


def test_pretrained_checkpoint_loads_by_path_with_weights_only(tmp_path):
    source = SegNet(11, width=0.125)
    path = tmp_path / "cityscapes.pt"
    torch.save({"model": source.state_dict()}, path)
    target = SegNet(6, width=0.125)
    report = load_pretrained(target, path)
    assert torch.equal(target.encoder[0][0][0].weight, source.encoder[0][0][0].weight)
    assert "classifier.weight" in report["left_out"]          # 11 classes there, 6 here
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="junk.pt: not a PyTorch checkpoint"):
        load_pretrained(target, tmp_path / "junk.pt")
