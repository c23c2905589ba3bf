"""Where the roughness branch attaches (roughness_branch.tap, Sec. III-B): pool2, the study's ("added to
the second pooling layer of the model"), or pool3, one pooling deeper. The taps' shapes on SegNet and
ENet, one pass of the network at either tap with the same logits, the branch's extra up-projection,
the pool2 branch's saved-weights layout unchanged, ONNX export and BN folding at pool3, the setting's
check, and the tap travelling with a deployed model's metadata."""

from __future__ import annotations

import copy
import json
import math
from collections import Counter

import pytest
import torch
from torch import nn

from src.core.config import as_params, as_settings
from src.core.config.models import BRANCH_TAPS, BranchSettings
from src.core.errors import ConfigError, DataError
from src.deploy.deployed import build_deployed, load_deployed
from src.deploy.export import export_onnx, onnx_max_abs_diff
from src.inference import timing
from src.models import build_model
from src.models.enet import ENet
from src.models.fold import fold_batchnorm
from src.models.layers import TAPS, BranchTap
from src.models.segnet import SegNet
from src.models.terrain_model import RoughnessPath, TerrainModel
from src.models.trained import load_terrain_model
from src.train.checkpoint import save_weights

NETWORKS = {"segnet": lambda: SegNet(6, width=0.125), "enet": lambda: ENet(6)}
SIZES = [(40, 72), (37, 53), (64, 96)]


def ceil_halved(size: tuple[int, int], times: int) -> tuple[int, int]:
    for _ in range(times):
        size = (math.ceil(size[0] / 2), math.ceil(size[1] / 2))
    return size


def test_the_taps_are_the_settings_choices_and_every_network_knows_them():
    assert TAPS == BRANCH_TAPS == ("pool2", "pool3")
    for make in NETWORKS.values():
        assert tuple(make().branch_channels) == TAPS


@pytest.mark.parametrize("size", SIZES)
def test_segnet_taps_pool2_and_pool3_with_the_indices_of_every_pooling_above(size):
    model = SegNet(6, width=0.125).eval()                    # stage widths 8, 16, 32, 64, 64
    with torch.inference_mode():
        pool2 = model.tap(torch.randn(2, 3, *size), "pool2")
        pool3 = model.tap(torch.randn(2, 3, *size), "pool3")
    assert pool2.features.shape == (2, 16, *ceil_halved(size, 2))
    assert pool3.features.shape == (2, 32, *ceil_halved(size, 3))
    assert [(indices.shape[1:], pooled_from) for indices, pooled_from in pool3.unpool_steps] == [
        ((32, *ceil_halved(size, 3)), ceil_halved(size, 2)),
        ((16, *ceil_halved(size, 2)), ceil_halved(size, 1)),
        ((8, *ceil_halved(size, 1)), size)]
    for at, tap in (("pool2", pool2), ("pool3", pool3)):
        assert model.branch_channels[at] == (tap.features.shape[1], [i.shape[1] for i, _ in tap.unpool_steps])


@pytest.mark.parametrize("size", SIZES)
def test_enet_pool3_is_stage_two_with_its_indices_then_stage_one_then_the_top_left_step(size):
    model = ENet(6).eval()
    with torch.inference_mode():
        pool2 = model.tap(torch.randn(2, 3, *size))
        pool3 = model.tap(torch.randn(2, 3, *size), "pool3")
    assert pool2.features.shape == (2, 64, *ceil_halved(size, 2)) and len(pool2.unpool_steps) == 2
    assert pool3.features.shape == (2, 128, *ceil_halved(size, 3))
    (indices2, size2), (indices1, size1), (last, last_size) = pool3.unpool_steps
    assert indices2.shape == (2, 64, *ceil_halved(size, 3)) and size2 == ceil_halved(size, 2)
    assert indices1.shape == (2, 16, *ceil_halved(size, 2)) and size1 == ceil_halved(size, 1)
    assert last is None and last_size == size
    assert model.branch_channels["pool3"] == (128, [64, 16, None])


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("network", list(NETWORKS))
def test_a_pool3_branch_gives_non_negative_roughness_at_the_input_size(network, size):
    torch.manual_seed(0)
    model = TerrainModel(NETWORKS[network](), tap="pool3").eval()
    model.roughness.start_from_constant(1.5)                 # no pixel on the ReLU's flat side
    x = torch.randn(2, 3, *size)
    with torch.inference_mode():
        logits, roughness = model(x)
        alone = RoughnessPath(model)(x)
    assert logits.shape == (2, 6, *size) and roughness.shape == (2, *size)
    assert (roughness >= 0).all() and torch.allclose(roughness, torch.full_like(roughness, 1.5))
    assert torch.equal(alone, roughness)


@pytest.mark.parametrize("network", list(NETWORKS))
def test_both_taps_give_the_same_logits_from_one_pass(network):
    """forward_with_tap runs each layer once at either tap (the tap's layers are not run again for the
    logits), and the logits are those of the plain forward."""
    torch.manual_seed(0)
    model, x = NETWORKS[network]().eval(), torch.randn(2, 3, 40, 72)
    calls = Counter()
    for module in model.modules():
        if module is not model:                               # forward_with_tap is not the model's forward
            module.register_forward_hook(lambda module, inputs, output: calls.update([id(module)]))
    with torch.inference_mode():
        plain = model(x)
        once = dict(calls)
        for at in TAPS:
            calls.clear()
            logits, tap = model.forward_with_tap(x, at)
            assert dict(calls) == once, at                      # each module as often as in one forward
            assert torch.equal(logits, plain), at
            alone = model.tap(x, at)
            assert torch.equal(alone.features, tap.features)
            for (a, a_size), (b, b_size) in zip(alone.unpool_steps, tap.unpool_steps, strict=True):
                assert a_size == b_size and (a is None and b is None or torch.equal(a, b))
    torch.manual_seed(1)
    segmentation = NETWORKS[network]()
    pool2, pool3 = (TerrainModel(segmentation, tap=at).eval() for at in TAPS)
    with torch.inference_mode():
        assert torch.equal(pool2(x)[0], pool3(x)[0])


@pytest.mark.parametrize("network", list(NETWORKS))
def test_the_tap_layers_are_what_the_tap_runs_and_learn_from_scratch(network):
    model = NETWORKS[network]().eval()
    ran: set[nn.Module] = set()
    for module in model.modules():
        module.register_forward_hook(lambda module, inputs, output: ran.add(module))
    for at in TAPS:
        ran.clear()
        with torch.no_grad():
            model.tap(torch.randn(1, 3, 40, 72), at)
        under = {module for layer in model.tap_layers(at) for module in layer.modules()}
        assert {module for module in ran if module is not model} <= under, at
        assert {layer for layer in model.tap_layers(at)} <= ran, at
    terrain = TerrainModel(NETWORKS[network](), tap="pool3")
    terrain.train_tap_from_scratch()
    learning = {id(p) for layer in terrain.segmentation.tap_layers("pool3") for p in layer.parameters()}
    for parameter in terrain.segmentation.parameters():
        assert parameter.requires_grad == (id(parameter) in learning)
    deeper = terrain.segmentation.encoder[2] if network == "segnet" else terrain.segmentation.stage2
    assert all(p.requires_grad for p in deeper.parameters())


# The roughness branch's state dict at pool2 as it was before taps existed (recorded from that code):
# saved models/rough/*/model.pt files must keep loading. ENet's branch, the study's and the real-time one.
BN = ("weight", "bias", "running_mean", "running_var", "num_batches_tracked")


def up_projection(name: str, in_channels: int, out: int, kernel: int = 5) -> dict[str, tuple]:
    shapes = {f"{name}.main.0.weight": (out, in_channels, kernel, kernel)}
    shapes |= {f"{name}.main.1.{key}": () if key == "num_batches_tracked" else (out,) for key in BN}
    shapes[f"{name}.main.3.weight"] = (out, out, 3, 3)
    shapes |= {f"{name}.main.4.{key}": () if key == "num_batches_tracked" else (out,) for key in BN}
    return shapes | {f"{name}.shortcut.0.weight": (out, in_channels, 3, 3), f"{name}.shortcut.0.bias": (out,)}


ENET_POOL2_BRANCH = {
    "reduce.0.weight": (16, 64, 3, 3), "reduce.0.bias": (16,),
    **up_projection("up_first", 16, 16),
    "pool_features.0.weight": (16, 16, 1, 1), "pool_features.0.bias": (16,),
    **up_projection("up_second", 16, 8),
    "head.0.weight": (1, 8, 3, 3), "head.0.bias": (1,),
}
ENET_POOL2_REALTIME_BRANCH = {
    "reduce.0.weight": (16, 64, 3, 3), "reduce.0.bias": (16,),
    **up_projection("up_first", 16, 16, kernel=3),
    "pool_features.0.weight": (16, 16, 1, 1), "pool_features.0.bias": (16,),
    "head.0.weight": (1, 16, 3, 3), "head.0.bias": (1,),
}
RECORDED_POOL2_KEYS = [
    "reduce.0.weight", "reduce.0.bias", "up_first.main.0.weight", "up_first.main.1.weight", "up_first.main.1.bias",
    "up_first.main.1.running_mean", "up_first.main.1.running_var", "up_first.main.1.num_batches_tracked",
    "up_first.main.3.weight", "up_first.main.4.weight", "up_first.main.4.bias", "up_first.main.4.running_mean",
    "up_first.main.4.running_var", "up_first.main.4.num_batches_tracked", "up_first.shortcut.0.weight",
    "up_first.shortcut.0.bias", "pool_features.0.weight", "pool_features.0.bias", "up_second.main.0.weight",
    "up_second.main.1.weight", "up_second.main.1.bias", "up_second.main.1.running_mean",
    "up_second.main.1.running_var", "up_second.main.1.num_batches_tracked", "up_second.main.3.weight",
    "up_second.main.4.weight", "up_second.main.4.bias", "up_second.main.4.running_mean",
    "up_second.main.4.running_var", "up_second.main.4.num_batches_tracked", "up_second.shortcut.0.weight",
    "up_second.shortcut.0.bias", "head.0.weight", "head.0.bias",
]


def branch_shapes(model: TerrainModel) -> dict[str, tuple]:
    return {key: tuple(value.shape) for key, value in model.roughness.state_dict().items()}


def test_the_pool2_branch_keeps_the_state_dict_saved_models_hold():
    assert list(TerrainModel(ENet(6)).roughness.state_dict()) == RECORDED_POOL2_KEYS      # names and order
    assert list(TerrainModel(SegNet(6, width=0.125)).roughness.state_dict()) == RECORDED_POOL2_KEYS
    assert branch_shapes(TerrainModel(ENet(6))) == ENET_POOL2_BRANCH
    assert branch_shapes(TerrainModel(ENet(6), tap="pool2")) == ENET_POOL2_BRANCH
    assert branch_shapes(build_model("enet_roughness_realtime", 6)) == ENET_POOL2_REALTIME_BRANCH
    segnet = branch_shapes(TerrainModel(SegNet(6, width=0.125)))                  # widths 8, 16: pool2, pool1
    assert segnet["reduce.0.weight"] == (16, 16, 3, 3) and segnet["up_first.main.0.weight"] == (8, 16, 5, 5)
    assert segnet["up_second.main.0.weight"] == (8, 8, 5, 5) and segnet["head.0.weight"] == (1, 8, 3, 3)


def test_the_pool3_branch_adds_a_third_up_projection_sized_by_the_indices():
    enet = branch_shapes(TerrainModel(ENet(6), tap="pool3"))
    assert enet == {
        "reduce.0.weight": (64, 128, 3, 3), "reduce.0.bias": (64,),
        **up_projection("up_first", 64, 16),                 # stage-2 indices: 64 channels, then stage 1's: 16
        "pool_features.0.weight": (16, 16, 1, 1), "pool_features.0.bias": (16,),
        **up_projection("up_second", 16, 16),                # the top-left step keeps the width
        **up_projection("up_third", 16, 8),
        "head.0.weight": (1, 8, 3, 3), "head.0.bias": (1,),
    }
    segnet = TerrainModel(SegNet(6, width=0.125), tap="pool3")
    shapes = branch_shapes(segnet)
    assert shapes["reduce.0.weight"] == (32, 32, 3, 3) and shapes["up_first.main.0.weight"] == (16, 32, 5, 5)
    assert shapes["up_second.main.0.weight"] == (8, 16, 5, 5) and shapes["up_third.main.0.weight"] == (8, 8, 5, 5)
    half = TerrainModel(SegNet(6, width=0.125), tap="pool3", resolution="half")
    assert half.roughness.up_third is None and half.roughness.up_second is not None
    assert [key for key in branch_shapes(half) if key.startswith("up_third")] == []
    with torch.inference_mode():
        roughness = half.eval()(torch.randn(1, 3, 37, 53))[1]
    assert roughness.shape == (1, 37, 53) and (roughness >= 0).all()


def test_a_branch_refuses_a_tap_it_was_not_built_for():
    model = TerrainModel(ENet(6), tap="pool3").eval()
    with pytest.raises(ValueError, match="3 up-projections, the tap 2 unpooling steps"):
        model.roughness(model.segmentation.tap(torch.randn(1, 3, 40, 72), "pool2"))
    with pytest.raises(ValueError, match="tap must be one of pool2, pool3, got 'pool4'"):
        TerrainModel(SegNet(6, width=0.125), tap="pool4")
    with pytest.raises(ValueError, match="tap must be one of"):
        SegNet(6, width=0.125).tap(torch.randn(1, 3, 40, 72), "pool4")
    with pytest.raises(ValueError, match="roughness branch"):
        build_model("segnet", 6, tap="pool3")
    assert build_model("segnet_roughness", 6, width=0.125, tap="pool3").roughness.up_third is not None


def test_the_setting_is_pool2_unless_given_and_refuses_other_taps():
    assert BranchSettings().tap == "pool2"
    assert as_settings(BranchSettings, {"main_kernel": 5, "skip": True, "block": "thesis"}, "roughness_branch").tap \
        == "pool2"                                           # an old summary's branch, without the key
    assert BranchSettings(tap="pool3").tap == "pool3"
    with pytest.raises(ConfigError, match="tap"):
        BranchSettings(tap="pool4")
    with pytest.raises(ConfigError, match="roughness_branch.tap"):
        as_settings(BranchSettings, {"tap": "pool4"}, "roughness_branch")


def randomised(model: TerrainModel, seed: int = 0) -> TerrainModel:
    """Non-trivial BN statistics, and the head centred on a sample so that about half the roughness
    passes the final ReLU (as tests/models/test_export.py's make_model)."""
    timing.randomise_batchnorm(model, seed).eval()
    head, seen = model.roughness.head[0], []
    hook = head.register_forward_hook(lambda module, inputs, output: seen.append(output.clone()))
    with torch.no_grad():
        model(torch.randn(1, 3, 64, 96, generator=torch.Generator().manual_seed(seed + 100)))
        head.bias -= seen[0].median()
    hook.remove()
    return model


@pytest.mark.parametrize("network", list(NETWORKS))
def test_a_pool3_model_folds_and_exports_to_onnx_matching_pytorch(network, tmp_path):
    torch.manual_seed(0)
    original = randomised(TerrainModel(NETWORKS[network](), tap="pool3"))
    folded = fold_batchnorm(original)
    assert folded.tap == "pool3" and not any(isinstance(m, nn.BatchNorm2d) for m in folded.modules())
    path = export_onnx(folded, tmp_path / f"{network}.onnx", 40, 72, dynamic=True)
    x = torch.randn(2, 3, 40, 72, generator=torch.Generator().manual_seed(2))
    assert max(onnx_max_abs_diff(folded, path, x).values()) < 1e-4
    assert max(onnx_max_abs_diff(original, path, x).values()) < 1e-4
    with torch.no_grad():
        roughness = original(x)[1]
    assert 0.2 < (roughness > 0).float().mean() < 0.8, "roughness output (almost) constant"


def test_the_tap_travels_with_the_deployed_model_and_its_absence_means_pool2(smoke_params, smoke_data, tmp_path,
                                                                              monkeypatch):
    from stages.export_model import export_model

    monkeypatch.chdir(tmp_path)
    (tmp_path / "data").mkdir()
    (tmp_path / "data/roughness").symlink_to(smoke_data / "roughness", target_is_directory=True)
    params = copy.deepcopy(smoke_params)
    params.update(optimizer="adam", loss="euclidean")
    params["export"]["check_size"] = [24, 40]
    params["roughness_branch"]["tap"] = "pool3"
    network = params["model"]
    torch.manual_seed(1)
    trained = build_model(f"{network}_roughness", 6, **params["models"][network], **params["roughness_branch"]).eval()
    weights = tmp_path / "models/rough/adam-euclidean/model.pt"
    save_weights(weights, trained, network=network)
    export_model(as_params(params))
    summary = json.loads((tmp_path / "models/deployed/summary.json").read_text())
    assert summary["branch"]["tap"] == "pool3" and max(summary["max_abs_diff_onnx_vs_pytorch"].values()) < 1e-4
    model, metadata = load_deployed(tmp_path / "models/deployed/model.pt")
    assert model.tap == "pool3" and metadata["branch"]["tap"] == "pool3"
    image = torch.rand(1, 3, 33, 47)
    with torch.inference_mode():
        for ours, theirs in zip(model(image), trained(image), strict=True):
            assert torch.equal(ours, theirs)
    typed = as_params(params)
    rebuilt = load_terrain_model(network, "adam", "euclidean", typed.models, typed.roughness_branch, weights)
    assert rebuilt.tap == "pool3"
    old = {key: value for key, value in params["roughness_branch"].items() if key != "tap"}
    with pytest.raises(DataError, match="not weights of this"):     # a pool2 model cannot take pool3 weights
        load_terrain_model(network, "adam", "euclidean", typed.models,
                           as_settings(BranchSettings, old, "roughness_branch"), weights)
    assert build_deployed({**metadata, "branch": old}).tap == "pool2"


def test_a_branch_tap_is_what_the_model_reads():
    model = TerrainModel(SegNet(6, width=0.125), tap="pool3").eval()
    with torch.inference_mode():
        tap = model.branch_tap(torch.randn(1, 3, 40, 72))
    assert isinstance(tap, BranchTap) and len(tap.unpool_steps) == 3


@pytest.mark.parametrize("features", ["segmentation", "scratch"])
def test_a_pool3_branch_trains_frozen_and_from_scratch_with_the_layers_under_its_tap(smoke_data, smoke_params,
                                                                                     tmp_path, features):
    from tests.helpers import train_roughness

    params = copy.deepcopy(smoke_params)
    params["roughness_training"].update(epochs=1, features=features)
    params["roughness_branch"]["tap"] = "pool3"
    torch.manual_seed(params["seed"])                 # the random start a from-scratch training draws
    segmentation = build_model("segnet", 6, **params["models"]["segnet"])
    save_weights(tmp_path / "segnet.pt", segmentation)
    model, history, _ = train_roughness("sgd", "berhu", params, smoke_data / "roughness", tmp_path / "segnet.pt",
                                        tmp_path / "last.pt")
    assert model.tap == "pool3" and model.roughness.up_third is not None
    assert history[0]["val_rmse"] > 0
    after, before = model.segmentation.state_dict(), segmentation.state_dict()
    under = {name for name in after if name.startswith(("encoder.0.", "encoder.1.", "encoder.2."))}
    learnt = {name for name in under if name.endswith("weight") and not torch.equal(after[name], before[name])}
    assert learnt == ({name for name in under if name.endswith("weight")} if features == "scratch" else set())
    assert all(torch.equal(after[name], before[name]) for name in after if name not in under)
