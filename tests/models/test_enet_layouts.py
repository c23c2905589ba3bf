"""ENet's layouts (src/models/enet.py ENET_LAYOUTS) and the weights they take (src/models/enet_weights.py):
the default layout is bit for bit the network before layouts existed (pinned); every layout at odd
and even sizes, with BN folding and ONNX parity; davidtvs/PyTorch-ENet's state dict (its key names,
written here from its models/enet.py, random values) against a forward pass of that network in plain
torch.nn.functional ops; its checkpoint format with a numpy float64; our own checkpoints; the
one-line errors."""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from torch import nn

from src.core.config import as_settings
from src.core.config.models import ENET_LAYOUT_NAMES, ModelsSettings
from src.core.errors import ConfigError, DataError
from src.inference.timing import randomise_batchnorm
from src.models import build_model, fold_batchnorm
from src.models.enet import ENET_LAYOUTS, ENet
from src.models.enet_weights import load_enet_pretrained
from src.models.layers import StandaloneBatchNorm2d
from src.models.terrain_model import TerrainModel
from src.models.trained import build_segmentation_network
from src.models.weights import read_checkpoint, save_weights

MODELS = {"segnet": {}, "fcn8s": {}}


def enet_models(enet: dict) -> ModelsSettings:
    """The `models` settings with `enet` as models.enet."""
    return as_settings(ModelsSettings, {**MODELS, "enet": enet}, "models")

# ------------------------------------------------------------------ (a) the default layout, pinned


def state_digest(model: nn.Module) -> str:
    """sha256 over the state dict in order: each key, shape and the tensor's bytes."""
    digest = hashlib.sha256()
    for key, value in model.state_dict().items():
        digest.update(key.encode())
        digest.update(str(tuple(value.shape)).encode())
        digest.update(value.contiguous().numpy().tobytes())
    return digest.hexdigest()


# computed from src/models/enet.py before the layouts were added (torch 2.13 CPU)
PINNED_ENET6 = "1c5b221fb7b0d16bed78d4d68991235aed1ceddfdd6eaa515f76ba947c5ebb2a"
PINNED_ENET3_4CH = "6d699985c1b09d1bafc18152df29e4091645a46400438b1a07b44be82cceda2d"
PINNED_EVAL = (574.2464526831172, 2388.5997498785146)        # sum, sum of |.| of the logits, eval
PINNED_TRAIN = (29.121756037697196, 8957.068410389125)       # the same in train mode after manual_seed(7)


def test_the_default_layout_is_the_network_before_layouts():
    torch.manual_seed(0)
    model = ENet(6)
    assert model.layout_name == "torch" and len(model.state_dict()) == 608
    assert state_digest(model) == PINNED_ENET6
    torch.manual_seed(0)
    assert state_digest(ENet(6, layout="torch")) == PINNED_ENET6
    torch.manual_seed(0)
    assert state_digest(ENet(3, in_channels=4, preprocessing="caffe_bgr")) == PINNED_ENET3_4CH
    x = torch.rand(2, 3, 37, 50, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        logits = model.eval()(x).double()
        assert (logits.sum().item(), logits.abs().sum().item()) == pytest.approx(PINNED_EVAL, rel=1e-5)
        torch.manual_seed(7)
        logits = model.train()(x).double()
    assert logits.sum().item() == pytest.approx(PINNED_TRAIN[0], abs=1e-3)
    assert logits.abs().sum().item() == pytest.approx(PINNED_TRAIN[1], rel=1e-5)


# ---------------------------------------------------------------------------- (b) every layout


def randomised(layout: str, seed: int = 0, preprocessing: str = "unit") -> ENet:
    """An eval-mode ENet whose BN layers hold non-trivial statistics (so folding changes numbers)."""
    torch.manual_seed(seed)
    model = ENet(6, layout=layout, preprocessing=preprocessing)
    with torch.no_grad():
        randomise_batchnorm(model, seed)
    return model.eval()


def images(*shape: int, seed: int = 1) -> torch.Tensor:
    return torch.rand(*shape, generator=torch.Generator().manual_seed(seed))


def test_the_layout_names_are_the_configs():
    assert tuple(ENET_LAYOUTS) == ENET_LAYOUT_NAMES == ("torch", "caffe", "pytorch_enet")
    settings = as_settings(ModelsSettings, {**MODELS, "enet": {"layout": "caffe"}}, "models")
    assert settings.of("enet") == {"preprocessing": "unit", "layout": "caffe"}
    assert build_model("enet", 6, **settings.of("enet")).layout_name == "caffe"
    with pytest.raises(ConfigError, match=r"^config key models\.enet\.layout: 'keras' must be one of torch, caffe"):
        as_settings(ModelsSettings, {**MODELS, "enet": {"layout": "keras"}}, "models")
    with pytest.raises(ValueError, match="unknown ENet layout 'keras'"):
        ENet(6, layout="keras")


@pytest.mark.parametrize("layout", ENET_LAYOUTS)
@pytest.mark.parametrize("size", [(17, 23), (48, 64), (37, 53)])
def test_shapes_and_tap_at_odd_and_even_sizes(layout, size):
    model = randomised(layout)
    height, width = size
    with torch.no_grad():
        logits, tap = model.forward_with_tap(images(2, 3, height, width))
    assert logits.shape == (2, 6, height, width) and torch.isfinite(logits).all()
    half = (math.ceil(height / 2), math.ceil(width / 2))               # the initial block: ceil in every layout
    pooled = math.ceil if ENET_LAYOUTS[layout].ceil_mode else math.floor
    quarter = (pooled(half[0] / 2), pooled(half[1] / 2))
    (indices, pooled_from), (last, last_size) = tap.unpool_steps
    assert tap.features.shape == (2, 64, *quarter) and indices.shape == (2, 16, *quarter)
    assert pooled_from == half and last is None and last_size == size
    assert model.branch_channels["pool2"] == (64, [16, None])


@pytest.mark.parametrize("layout", ENET_LAYOUTS)
def test_batchnorm_follows_a_convolution_and_folds(layout):
    model = randomised(layout, seed=2)
    standalone = [m for m in model.modules() if isinstance(m, StandaloneBatchNorm2d)]
    assert len(standalone) == int(ENET_LAYOUTS[layout].concat_norm)
    following = 0
    for container in model.modules():
        if isinstance(container, nn.Sequential):
            children = list(container.children())
            for previous, module in zip([None, *children], children, strict=False):
                if isinstance(module, nn.BatchNorm2d):
                    assert isinstance(previous, (nn.Conv2d, nn.ConvTranspose2d)), container
                    following += 1
    assert following + len(standalone) == sum(isinstance(m, nn.BatchNorm2d) for m in model.modules())
    x = images(2, 3, 37, 53, seed=3)
    folded = fold_batchnorm(model)
    assert not any(isinstance(m, nn.BatchNorm2d) for m in folded.modules())
    with torch.no_grad():
        torch.testing.assert_close(folded(x), model(x), rtol=1e-4, atol=1e-4)
    combined = TerrainModel(model).eval()                    # the roughness branch on every layout's tap
    with torch.no_grad():
        logits, roughness = combined(x)
    assert logits.shape == (2, 6, 37, 53) and roughness.shape == (2, 37, 53)


@pytest.mark.parametrize("layout", ["caffe", "pytorch_enet"])
def test_onnx_export_of_the_folded_network_matches(layout, tmp_path):
    pytest.importorskip("onnxruntime")
    from src.deploy.export import export_onnx, onnx_max_abs_diff

    model = fold_batchnorm(randomised(layout, seed=4))
    path = export_onnx(model, tmp_path / f"enet_{layout}.onnx", 37, 53, batch=2)
    assert max(onnx_max_abs_diff(model, path, images(2, 3, 37, 53, seed=5)).values()) < 1e-4


# -------------------------------------------------------------------- (d) davidtvs/PyTorch-ENet

# davidtvs/PyTorch-ENet models/enet.py ENet.__init__: block names, (dilation, asymmetric)
PYTORCH_ENET_STAGE_2 = [("regular2_1", 1, False), ("dilated2_2", 2, False), ("asymmetric2_3", 1, True),
                        ("dilated2_4", 4, False), ("regular2_5", 1, False), ("dilated2_6", 8, False),
                        ("asymmetric2_7", 1, True), ("dilated2_8", 16, False)]
PYTORCH_ENET_STAGE_3 = [("regular3_0", 1, False), ("dilated3_1", 2, False), ("asymmetric3_2", 1, True),
                        ("dilated3_3", 4, False), ("regular3_4", 1, False), ("dilated3_5", 8, False),
                        ("asymmetric3_6", 1, True), ("dilated3_7", 16, False)]


def pytorch_enet_state(num_classes: int = 12, seed: int = 0) -> dict[str, torch.Tensor]:
    """A state dict of PyTorch-ENet's ENet(num_classes) (encoder_relu False: nn.PReLU() with one
    slope; decoder_relu True: nn.ReLU, no tensors), with random values."""
    generator = torch.Generator().manual_seed(seed)
    state: dict[str, torch.Tensor] = {}

    def conv(key: str, outputs: int, inputs: int, kernel: tuple[int, int], transposed: bool = False,
             gain: float = 1.0) -> None:
        shape = (inputs, outputs, *kernel) if transposed else (outputs, inputs, *kernel)
        std = gain * math.sqrt(2.0 / (inputs * kernel[0] * kernel[1]))
        state[key] = torch.randn(shape, generator=generator) * std

    def batch_norm(prefix: str, channels: int) -> None:
        state[f"{prefix}.weight"] = 0.5 + torch.rand(channels, generator=generator)
        state[f"{prefix}.bias"] = 0.1 * torch.randn(channels, generator=generator)
        state[f"{prefix}.running_mean"] = 0.1 * torch.randn(channels, generator=generator)
        state[f"{prefix}.running_var"] = 0.5 + torch.rand(channels, generator=generator)
        state[f"{prefix}.num_batches_tracked"] = torch.tensor(1000)

    def prelu(key: str) -> None:
        state[key] = 0.05 + 0.3 * torch.rand(1, generator=generator)

    def unit(prefix: str, inputs: int, outputs: int, kernel: tuple[int, int], encoder: bool, gain: float = 1.0,
             at: int = 0) -> None:
        """nn.Sequential(Conv2d(bias=False), BatchNorm2d, activation) from index `at`."""
        conv(f"{prefix}.{at}.weight", outputs, inputs, kernel, gain=gain)
        batch_norm(f"{prefix}.{at + 1}", outputs)
        if encoder:
            prelu(f"{prefix}.{at + 2}.weight")

    def regular(name: str, channels: int, encoder: bool, asymmetric: bool = False) -> None:
        internal = channels // 4
        unit(f"{name}.ext_conv1", channels, internal, (1, 1), encoder)
        if asymmetric:
            unit(f"{name}.ext_conv2", internal, internal, (5, 1), encoder)
            unit(f"{name}.ext_conv2", internal, internal, (1, 5), encoder, at=3)
        else:
            unit(f"{name}.ext_conv2", internal, internal, (3, 3), encoder)
        unit(f"{name}.ext_conv3", internal, channels, (1, 1), encoder, gain=0.3)
        if encoder:
            prelu(f"{name}.out_activation.weight")

    def downsampling(name: str, inputs: int, outputs: int) -> None:
        internal = inputs // 4
        unit(f"{name}.ext_conv1", inputs, internal, (2, 2), True)
        unit(f"{name}.ext_conv2", internal, internal, (3, 3), True)
        unit(f"{name}.ext_conv3", internal, outputs, (1, 1), True, gain=0.3)
        prelu(f"{name}.out_activation.weight")

    def upsampling(name: str, inputs: int, outputs: int) -> None:
        internal = inputs // 4
        conv(f"{name}.main_conv1.0.weight", outputs, inputs, (1, 1))
        batch_norm(f"{name}.main_conv1.1", outputs)
        unit(f"{name}.ext_conv1", inputs, internal, (1, 1), False)
        conv(f"{name}.ext_tconv1.weight", internal, internal, (2, 2), transposed=True)
        batch_norm(f"{name}.ext_tconv1_bnorm", internal)
        conv(f"{name}.ext_conv2.0.weight", outputs, internal, (1, 1), gain=0.3)
        batch_norm(f"{name}.ext_conv2.1", outputs)

    conv("initial_block.main_branch.weight", 13, 3, (3, 3))
    batch_norm("initial_block.batch_norm", 16)
    prelu("initial_block.out_activation.weight")
    downsampling("downsample1_0", 16, 64)
    for number in range(1, 5):
        regular(f"regular1_{number}", 64, True)
    downsampling("downsample2_0", 64, 128)
    for name, _, asymmetric in PYTORCH_ENET_STAGE_2 + PYTORCH_ENET_STAGE_3:
        regular(name, 128, True, asymmetric)
    upsampling("upsample4_0", 128, 64)
    regular("regular4_1", 64, False)
    regular("regular4_2", 64, False)
    upsampling("upsample5_0", 64, 16)
    regular("regular5_1", 16, False)
    conv("transposed_conv.weight", num_classes, 16, (3, 3), transposed=True)
    return state


def pytorch_enet_forward(s: dict[str, torch.Tensor], x: torch.Tensor) -> torch.Tensor:
    """PyTorch-ENet's ENet.forward (eval) in plain F ops: floor-mode pooling, max_unpool2d and
    transposed convolutions to the stored sizes (its `output_size`), PReLU with one slope."""
    def norm(prefix: str, y: torch.Tensor) -> torch.Tensor:
        return F.batch_norm(y, s[f"{prefix}.running_mean"], s[f"{prefix}.running_var"], s[f"{prefix}.weight"],
                            s[f"{prefix}.bias"], training=False, eps=1e-5)

    def act(key: str, y: torch.Tensor) -> torch.Tensor:
        return F.prelu(y, s[key]) if key in s else F.relu(y)          # the decoder's ReLU has no tensor

    def unit(prefix: str, y: torch.Tensor, at: int = 0, **conv) -> torch.Tensor:
        return act(f"{prefix}.{at + 2}.weight", norm(f"{prefix}.{at + 1}", F.conv2d(y, s[f"{prefix}.{at}.weight"],
                                                                                     **conv)))

    def regular(name: str, y: torch.Tensor, dilation: int = 1, asymmetric: bool = False) -> torch.Tensor:
        e = unit(f"{name}.ext_conv1", y)
        if asymmetric:
            e = unit(f"{name}.ext_conv2", unit(f"{name}.ext_conv2", e, padding=(2, 0)), at=3, padding=(0, 2))
        else:
            e = unit(f"{name}.ext_conv2", e, padding=dilation, dilation=dilation)
        return act(f"{name}.out_activation.weight", y + unit(f"{name}.ext_conv3", e))

    def downsampling(name: str, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, tuple[int, int]]:
        size = (y.shape[-2], y.shape[-1])
        main, indices = F.max_pool2d(y, 2, 2, return_indices=True)
        e = unit(f"{name}.ext_conv3", unit(f"{name}.ext_conv2", unit(f"{name}.ext_conv1", y, stride=2), padding=1))
        main = torch.cat([main, main.new_zeros(main.shape[0], e.shape[1] - main.shape[1], *main.shape[2:])], 1)
        return act(f"{name}.out_activation.weight", main + e), indices, size

    def upsampling(name: str, y: torch.Tensor, indices: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
        main = F.max_unpool2d(norm(f"{name}.main_conv1.1", F.conv2d(y, s[f"{name}.main_conv1.0.weight"])),
                              indices, 2, output_size=size)
        e = unit(f"{name}.ext_conv1", y)
        extra = (size[0] - 2 * e.shape[-2], size[1] - 2 * e.shape[-1])   # ConvTranspose2d(output_size=size)
        e = F.conv_transpose2d(e, s[f"{name}.ext_tconv1.weight"], stride=2, output_padding=extra)
        e = F.relu(norm(f"{name}.ext_tconv1_bnorm", e))
        e = norm(f"{name}.ext_conv2.1", F.conv2d(e, s[f"{name}.ext_conv2.0.weight"]))
        return F.relu(main + e)

    height, width = x.shape[-2:]
    y = torch.cat([F.conv2d(x, s["initial_block.main_branch.weight"], stride=2, padding=1),
                   F.max_pool2d(x, 3, stride=2, padding=1)], 1)
    y = act("initial_block.out_activation.weight", norm("initial_block.batch_norm", y))
    y, indices1, size1 = downsampling("downsample1_0", y)
    for number in range(1, 5):
        y = regular(f"regular1_{number}", y)
    y, indices2, size2 = downsampling("downsample2_0", y)
    for name, dilation, asymmetric in PYTORCH_ENET_STAGE_2 + PYTORCH_ENET_STAGE_3:
        y = regular(name, y, dilation, asymmetric)
    y = regular("regular4_2", regular("regular4_1", upsampling("upsample4_0", y, indices2, size2)))
    y = regular("regular5_1", upsampling("upsample5_0", y, indices1, size1))
    extra = (height - (2 * y.shape[-2] - 1), width - (2 * y.shape[-1] - 1))
    return F.conv_transpose2d(y, s["transposed_conv.weight"], stride=2, padding=1, output_padding=extra)


def pytorch_enet_checkpoint(path, state: dict[str, torch.Tensor]) -> None:
    """As PyTorch-ENet's utils.save_checkpoint writes it: the mean IoU is a numpy float64."""
    optimizer = {"state": {}, "param_groups": [{"lr": 5e-4, "betas": (0.9, 0.999), "eps": 1e-8,
                                                "weight_decay": 2e-4, "amsgrad": False, "params": [0, 1, 2]}]}
    torch.save({"epoch": 280, "miou": np.float64(0.6518655444842216), "state_dict": state, "optimizer": optimizer},
               path)


@pytest.fixture(scope="module")
def camvid(tmp_path_factory):
    """A PyTorch-ENet checkpoint for CamVid's 12 classes (11 and the unlabelled one)."""
    state = pytorch_enet_state(12)
    path = tmp_path_factory.mktemp("pytorch_enet") / "ENet"
    pytorch_enet_checkpoint(path, state)
    return state, path


def test_the_numpy_float64_is_read_and_nothing_more(camvid, tmp_path):
    checkpoint = read_checkpoint(camvid[1])
    assert type(checkpoint["miou"]) is np.float64 and checkpoint["miou"] == 0.6518655444842216
    assert checkpoint["epoch"] == 280 and checkpoint["optimizer"]["param_groups"][0]["betas"] == (0.9, 0.999)
    torch.save({"miou": np.arange(3)}, tmp_path / "array.pt")                # an ndarray: not allowed
    with pytest.raises(DataError, match=r"array\.pt: not a PyTorch checkpoint: the safe loader refused it"):
        read_checkpoint(tmp_path / "array.pt")


@pytest.mark.parametrize("size", [(37, 53), (48, 64)])
def test_pytorch_enet_weights_equal_its_forward_pass(camvid, size):
    state, path = camvid
    model = ENet(12, layout="pytorch_enet")
    report = load_enet_pretrained(model, path)
    assert report["format"] == "pytorch_enet" and not report["classifier_reinitialised"]
    assert report["tensors"] == len(model.state_dict())
    x = images(2, 3, *size, seed=7)
    with torch.no_grad():
        expected = pytorch_enet_forward(state, x)
        got = model.eval()(x)
    assert got.shape == expected.shape == (2, 12, *size)
    torch.testing.assert_close(got, expected, rtol=1e-4, atol=1e-5 * float(expected.abs().max()))


def test_pytorch_enet_as_pretrained_for_the_six_terrain_classes(camvid):
    state, path = camvid
    torch.manual_seed(3)
    reference = ENet(6, layout="pytorch_enet").state_dict()
    report = load_enet_pretrained(model := ENet(6, layout="pytorch_enet"), path)
    assert report["classifier_reinitialised"] and report["file_classes"] == 12
    network = build_segmentation_network("enet", enet_models({"layout": "pytorch_enet"}), pretrained=str(path))
    loaded = network.state_dict()
    assert torch.equal(loaded["initial.activation.weight"], state["initial_block.out_activation.weight"].expand(16))
    assert torch.equal(loaded["initial.pool_norm.running_var"], state["initial_block.batch_norm.running_var"][13:])
    assert torch.equal(loaded["stage3.2.main.3.weight"], state["asymmetric3_2.ext_conv2.3.weight"])
    assert torch.equal(loaded["stage4_up.upsample.0.weight"], state["upsample4_0.ext_tconv1.weight"])
    assert loaded["classifier.weight"].shape == (16, 6, 3, 3)
    direct = model.state_dict()
    assert all(torch.equal(direct[key], value) for key, value in loaded.items() if not key.startswith("classifier."))
    assert reference.keys() == loaded.keys()


def _error(path, models: dict | None = None) -> str:
    enet = {"layout": "pytorch_enet"} if models is None else models
    with pytest.raises(DataError) as raised:
        build_segmentation_network("enet", enet_models(enet), pretrained=str(path))
    message = str(raised.value)
    key = "segmentation_training.pretrained.enet: "                # the key that named the file
    assert message.startswith(f"{path}: {key}") and "\n" not in message
    return message.removeprefix(f"{path}: {key}")


def test_pytorch_enet_files_that_do_not_map_are_one_line_errors(camvid, tmp_path):
    state, path = camvid
    assert _error(path, {}) == ("PyTorch-ENet's (davidtvs/PyTorch-ENet) weights have layout 'pytorch_enet', the "
                                "network is built with 'torch': set models.enet.layout=pytorch_enet")
    assert _error(path, {"layout": "pytorch_enet", "preprocessing": "imagenet"}).endswith(
        "set models.enet.preprocessing=unit")
    cases = {
        "shape": ({**state, "regular1_1.ext_conv1.0.weight": torch.zeros(8, 64, 1, 1)},
                  "regular1_1.ext_conv1.0.weight is (8, 64, 1, 1), ENet(layout=pytorch_enet) has "
                  "stage1.0.projection.0.weight (16, 64, 1, 1)"),
        "unknown": ({**state, "regular1_9.ext_conv1.0.weight": torch.zeros(1)},
                    "regular1_9.ext_conv1.0.weight: not a tensor of PyTorch-ENet's ENet"),
        "missing": ({k: v for k, v in state.items() if k != "dilated2_2.ext_conv2.0.weight"},
                    "no tensor for stage2.1.main.0.weight of this ENet (layout pytorch_enet)"),
        "initial": ({**state, "initial_block.batch_norm.weight": torch.ones(15)},
                    "initial_block.batch_norm.weight is (15,), ENet(layout=pytorch_enet) normalises 16 channels"),
    }
    for case, (broken, expected) in cases.items():
        file = tmp_path / f"{case}.pth"
        pytorch_enet_checkpoint(file, broken)
        assert _error(file).startswith(expected), case


# ------------------------------------------------------------------------------ our checkpoints


def test_our_enet_checkpoints_load_with_their_layout_and_convention(tmp_path):
    source = randomised("caffe", seed=8, preprocessing="caffe_bgr")
    path = tmp_path / "model.pt"
    save_weights(path, source, network="enet", num_classes=6,
                 model_settings={"preprocessing": "caffe_bgr", "layout": "caffe"})
    network = build_segmentation_network("enet", enet_models({"layout": "caffe", "preprocessing": "caffe_bgr"}),
                                         pretrained=str(path))
    expected = source.state_dict()
    assert all(torch.equal(value, expected[key]) for key, value in network.state_dict().items())
    assert _error(path, {"layout": "caffe"}) == ("its weights have preprocessing 'caffe_bgr', the network is built "
                                                 "with 'unit': set models.enet.preprocessing=caffe_bgr")
    assert _error(path, {"preprocessing": "caffe_bgr"}).endswith("set models.enet.layout=caffe")
    older = tmp_path / "before_layouts.pt"                                  # no layout recorded: torch
    save_weights(older, ENet(7), network="enet", num_classes=7, model_settings={"preprocessing": "unit"})
    report = load_enet_pretrained(ENet(6), older)
    assert report["format"] == "project" and report["classifier_reinitialised"] and report["file_classes"] == 7
    segnet = tmp_path / "segnet.pt"
    save_weights(segnet, ENet(6), network="segnet")
    assert _error(segnet, {}) == "holds segnet weights, not enet"


def test_fcn8s_still_takes_no_weights(tmp_path):
    with pytest.raises(ConfigError, match=r"segmentation_training\.pretrained\.fcn8s: weights load into segnet "
                                          r"and enet only, not fcn8s"):
        models = as_settings(ModelsSettings, {**MODELS, "enet": {}, "fcn8s": {"width": 0.125}}, "models")
        build_segmentation_network("fcn8s", models, pretrained=str(tmp_path / "any.pt"))
