"""Initialising our ENet from a weights file (`segmentation_training.pretrained`, thesis App. B.1.2):
a checkpoint of davidtvs/PyTorch-ENet, or one of ours (trained here, or written by
`python -m src.models.caffe --network enet` from TimoSaemann/ENet's Caffe files).

- PyTorch-ENet (its `save/ENet_CamVid/ENet`, `save/ENet_Cityscapes/ENet`): utils.py save_checkpoint
  torch.saves {'epoch', 'miou' (a numpy float64), 'state_dict', 'optimizer'}; a bare state dict of its
  models/enet.py ENet loads too. Its structure is our layout `pytorch_enet` (src/models/enet.py) and
  its input RGB in [0, 1] (main.py: PIL images through transforms.ToTensor(), no Normalize): `unit`.
  Its names map block by block (initial_block -> initial, downsample1_0 -> stage1_down,
  regular1_1 ... regular1_4 -> stage1.0-3, regular2_1 ... dilated2_8 -> stage2.0-7, regular3_0 ...
  dilated3_7 -> stage3.0-7, upsample4_0 -> stage4_up, regular4_1/2 -> stage4.0/1, upsample5_0 ->
  stage5_up, regular5_1 -> stage5, transposed_conv -> classifier) and inside a block (ext_conv1 ->
  projection, ext_conv2 -> main, ext_conv3 -> expansion, out_activation -> activation; upsampling:
  main_conv1 -> shortcut, ext_tconv1 / ext_tconv1_bnorm -> upsample.0 / .1, ext_conv2 -> expansion).
  Its initial BatchNorm2d(16) splits into the BN after our convolution (13) and the pooled channels'
  (3); its nn.PReLU() holds one slope, broadcast to our per-channel PReLU (exact). Its class count
  includes the unlabelled class (CamVid 12, Cityscapes 20).
- Ours: {"model": state dict, ...metadata}; the file's `layout` and `preprocessing` (top level, or in
  `model_settings`; absent: torch and unit, the only ones before they were recorded) must be the
  network's.

Every tensor is checked by name and shape; the first that does not map is a one-line DataError
naming the file. A classifier for another class count keeps the network's initialisation, and the
report says so."""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from src.core.errors import DataError
from src.models.enet import STAGE_2_3_LAYOUT, ENet
from src.models.weights import read_checkpoint

PYTORCH_ENET_PREPROCESSING = "unit"

# PyTorch-ENet's block names -> ours
PYTORCH_ENET_BLOCKS = {
    "initial_block": "initial", "downsample1_0": "stage1_down", "downsample2_0": "stage2_down",
    **{f"regular1_{i}": f"stage1.{i - 1}" for i in range(1, 5)},
    **{f"{kind}2_{i + 1}": f"stage2.{i}" for i, (kind, _) in enumerate(STAGE_2_3_LAYOUT)},
    **{f"{kind}3_{i}": f"stage3.{i}" for i, (kind, _) in enumerate(STAGE_2_3_LAYOUT)},
    "upsample4_0": "stage4_up", "regular4_1": "stage4.0", "regular4_2": "stage4.1",
    "upsample5_0": "stage5_up", "regular5_1": "stage5", "transposed_conv": "classifier",
}
# inside a block: the part names of its RegularBottleneck / DownsamplingBottleneck, UpsamplingBottleneck and
# InitialBlock (the initial batch_norm is split, see _pytorch_enet_state)
BOTTLENECK_PARTS = {"ext_conv1": "projection", "ext_conv2": "main", "ext_conv3": "expansion",
                    "out_activation": "activation"}
UPSAMPLING_PARTS = {"main_conv1": "shortcut", "ext_conv1": "projection", "ext_tconv1": "upsample.0",
                    "ext_tconv1_bnorm": "upsample.1", "ext_conv2": "expansion"}
INITIAL_PARTS = {"main_branch": "conv.0", "batch_norm": "batch_norm", "out_activation": "activation"}


def _our_key(key: str) -> str | None:
    """Our name for a tensor of PyTorch-ENet's ENet (None: no such tensor there)."""
    block, _, rest = key.partition(".")
    ours = PYTORCH_ENET_BLOCKS.get(block)
    if ours is None or not rest:
        return None
    if ours == "classifier":
        return f"classifier.{rest}"
    part, _, tail = rest.partition(".")
    if ours == "initial":
        parts = INITIAL_PARTS
    elif block.startswith("upsample"):
        parts = UPSAMPLING_PARTS
    else:
        parts = BOTTLENECK_PARTS
    mapped = parts.get(part)
    return f"{ours}.{mapped}.{tail}" if mapped is not None and tail else None


def is_pytorch_enet(checkpoint: dict) -> bool:
    """A PyTorch-ENet checkpoint ({'state_dict': ...}) or a bare state dict of its ENet."""
    state = checkpoint.get("state_dict", checkpoint)
    return isinstance(state, dict) and any(str(key).startswith("initial_block.") for key in state)


def _shape(value) -> tuple:
    return tuple(value.shape) if isinstance(value, torch.Tensor) else (type(value).__name__,)


def _pytorch_enet_state(state: dict, model: ENet, path: str | Path, report: dict) -> dict[str, torch.Tensor]:
    """PyTorch-ENet's state dict under our names, shaped as `model`'s (the class count aside)."""
    own = model.state_dict()
    split = model.initial.conv[1].num_features
    mapped: dict[str, torch.Tensor] = {}
    for key, value in state.items():
        target = _our_key(str(key))
        if target is None:
            raise DataError(path, f"{key}: not a tensor of PyTorch-ENet's ENet (davidtvs/PyTorch-ENet models/enet.py)")
        if not isinstance(value, torch.Tensor):
            raise DataError(path, f"{key}: a {type(value).__name__}, not a tensor")
        if target.startswith("initial.batch_norm."):                  # the BN over the concatenation: split
            name = target.removeprefix("initial.batch_norm.")
            conv, pooled = f"initial.conv.1.{name}", f"initial.pool_norm.{name}"
            if conv not in own:
                raise DataError(path, f"{key}: no such tensor in ENet(layout=pytorch_enet)")
            if value.ndim == 0:                                          # num_batches_tracked
                mapped.update({conv: value, pooled: value})
                continue
            if value.shape != (split + own[pooled].shape[0],):
                raise DataError(path, f"{key} is {_shape(value)}, ENet(layout=pytorch_enet) normalises "
                                      f"{split + own[pooled].shape[0]} channels after its initial block")
            mapped.update({conv: value[:split], pooled: value[split:]})
            continue
        if target not in own:
            raise DataError(path, f"{key}: no such tensor in ENet(layout=pytorch_enet) (would be {target})")
        expected = own[target]
        if _is_prelu(model, target) and value.numel() == 1:             # nn.PReLU(): one slope, broadcast
            value = value.reshape(1).expand(expected.shape).clone()
        if target.startswith("classifier.") and value.ndim == expected.ndim and value.shape[0] == expected.shape[0] \
                and value.shape[2:] == expected.shape[2:] and value.shape[1] != expected.shape[1]:
            report["file_classes"] = int(value.shape[1])                # another class count: keep ours
            continue
        if value.shape != expected.shape:
            raise DataError(path, f"{key} is {_shape(value)}, ENet(layout=pytorch_enet) has {target} "
                                  f"{tuple(expected.shape)}")
        mapped[target] = value
    return mapped


def _is_prelu(model: nn.Module, key: str) -> bool:
    module_name = key.rpartition(".")[0]
    try:
        return isinstance(model.get_submodule(module_name), nn.PReLU)
    except AttributeError:
        return False


def _setting(checkpoint: dict, key: str, default: str) -> str:
    settings = checkpoint.get("model_settings")
    nested = settings.get(key) if isinstance(settings, dict) else None
    return str(checkpoint.get(key) or nested or default)


def _require(path: str | Path, found: dict[str, str], model: ENet, whose: str) -> None:
    """DataError naming the keys to set unless the file's layout and input convention are the model's."""
    built = {"layout": model.layout_name, "preprocessing": model.input_convention.name}
    wrong = [key for key in ("layout", "preprocessing") if found[key] != built[key]]
    if wrong:
        has = ", ".join(f"{key} '{found[key]}'" for key in wrong)
        built_as = ", ".join(f"'{built[key]}'" for key in wrong)
        raise DataError(path, f"{whose} weights have {has}, the network is built with {built_as}: set "
                              + " ".join(f"models.enet.{key}={found[key]}" for key in wrong))


def load_enet_pretrained(model: ENet, path: str | Path) -> dict:
    """Initialise `model` from a PyTorch-ENet checkpoint or one of ours (module docstring); every
    tensor of the network must come from the file, except a classifier for another class count,
    which keeps its initialisation. Returns a report: the file's format, the tensors loaded, the
    file's class count, whether the classifier was re-initialised. Read with weights_only=True."""
    checkpoint = read_checkpoint(path)
    report = {"format": "", "tensors": 0, "file_classes": model.num_classes, "classifier_reinitialised": False}
    if is_pytorch_enet(checkpoint):
        report["format"] = "pytorch_enet"
        _require(path, {"layout": "pytorch_enet", "preprocessing": PYTORCH_ENET_PREPROCESSING}, model,
                 "PyTorch-ENet's (davidtvs/PyTorch-ENet)")
        state = _pytorch_enet_state(checkpoint.get("state_dict", checkpoint), model, path, report)
    else:
        report["format"] = "project"
        network = checkpoint.get("network")
        if network is not None and network != "enet":
            raise DataError(path, f"holds {network} weights, not enet")
        state = checkpoint.get("model", checkpoint)
        if not isinstance(state, dict):
            raise DataError(path, "not a state dict or checkpoint")
        _require(path, {"layout": _setting(checkpoint, "layout", "torch"),
                        "preprocessing": _setting(checkpoint, "preprocessing", "unit")}, model, "its")
        state = _own_state(state, model, path, report)
    own = model.state_dict()
    reinitialised = report["file_classes"] != model.num_classes
    missing = [key for key in own if key not in state and not key.endswith("num_batches_tracked")
               and not (reinitialised and key.startswith("classifier."))]
    if missing:
        raise DataError(path, f"no tensor for {missing[0]} of this ENet (layout {model.layout_name})")
    model.load_state_dict({**own, **state})
    report["tensors"] = len(state)
    report["classifier_reinitialised"] = reinitialised
    return report


def _own_state(state: dict, model: ENet, path: str | Path, report: dict) -> dict:
    """Our state dict, checked tensor by tensor against `model` (a classifier for another class
    count left out)."""
    own = model.state_dict()
    kept = {}
    for key, value in state.items():
        if key not in own:
            raise DataError(path, f"{key}: not a tensor of this ENet (layout {model.layout_name})")
        if not isinstance(value, torch.Tensor) or value.shape != own[key].shape:
            if key.startswith("classifier.") and isinstance(value, torch.Tensor) and value.ndim == own[key].ndim:
                report["file_classes"] = int(value.shape[1] if value.ndim > 1 else value.shape[0])
                continue
            raise DataError(path, f"{key} is {_shape(value)}, this ENet (layout {model.layout_name}) has "
                                  f"{tuple(own[key].shape)}")
        kept[key] = value
    return kept
