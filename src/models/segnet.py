"""SegNet (Badrinarayanan, Kendall, Cipolla 2017), the study's segmentation network
(App. B.1.2, Fig. B.3): a VGG16-BN encoder whose max-pooling indices drive the mirrored decoder."""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from src.core.errors import DataError
from src.models.layers import TAP_POOLINGS, BranchTap, conv_bn_relu, max_pool_with_indices, tap_depth, unpool
from src.models.preprocessing import InputConvention
from src.models.weights import read_checkpoint

# (channels, convolutions) of the five VGG16 stages
VGG16_STAGES = ((64, 2), (128, 2), (256, 3), (512, 3), (512, 3))


def scaled_channels(width: float) -> list[int]:
    """Stage widths for a width multiplier (1.0 = the real network)."""
    if width <= 0:
        raise ValueError(f"width must be positive, got {width}")
    return [max(4, round(channels * width)) for channels, _ in VGG16_STAGES]


class SegNet(nn.Module):
    """Encoder: 13 conv-BN-ReLU layers in five stages, each closed by a 2x2 max-pool that keeps its
    indices. Decoder: per stage, unpool with the stored indices, then conv-BN-ReLU layers mirroring
    the encoder (the last one of a stage narrows to the next stage's width). A final 3x3 conv gives
    `num_classes` logits (no BN/ReLU). Any input size works: unpooling restores the stored sizes.
    Input: RGB in [0, 1], converted first to the weights' `preprocessing` (src/models/preprocessing.py).

    `branch_channels[at]` describes the roughness branch's tap `at` (layers.TAPS): the channels of the
    features and of each unpooling step's indices, deepest first."""

    branch_channels: dict[str, tuple[int, list[int | None]]]

    def __init__(self, num_classes: int, width: float = 1.0, in_channels: int = 3, preprocessing: str = "unit"):
        super().__init__()
        self.input_convention = InputConvention(preprocessing)
        channels = scaled_channels(width)
        counts = [count for _, count in VGG16_STAGES]
        self.encoder = nn.ModuleList()
        previous = in_channels
        for stage_channels, count in zip(channels, counts, strict=True):
            layers = [conv_bn_relu(previous if i == 0 else stage_channels, stage_channels) for i in range(count)]
            self.encoder.append(nn.Sequential(*layers))
            previous = stage_channels
        self.decoder = nn.ModuleList()
        for stage in reversed(range(len(channels))):
            out = channels[max(stage - 1, 0)]
            layers = [conv_bn_relu(channels[stage], channels[stage]) for _ in range(counts[stage] - 1)]
            if stage > 0:
                layers.append(conv_bn_relu(channels[stage], out))
            self.decoder.append(nn.Sequential(*layers))
        self.classifier = nn.Conv2d(channels[0], num_classes, kernel_size=3, padding=1)
        self.num_classes = num_classes
        # per tap: the channels the roughness branch reads (pool<n>'s output, channels[n - 1]) and those of
        # the indices it unpools with, pool<n>'s first, then each shallower one's down to pool1's
        self.branch_channels = {at: (channels[depth - 1], [channels[stage] for stage in reversed(range(depth))])
                                for at, depth in TAP_POOLINGS.items()}

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.forward_with_tap(x)[0]

    def tap(self, x: torch.Tensor, at: str = "pool2") -> BranchTap:
        """What the roughness branch reads (Sec. III-B): the output of the pooling layer `at` (pool2,
        the study's, or pool3) with its indices and those of each shallower pooling layer, and the
        sizes they were pooled from, deepest first. Runs only the encoder stages under the tap."""
        steps = []
        x = self.input_convention(x)
        for stage in self.encoder[:tap_depth(at)]:
            x = stage(x)
            size = (x.shape[-2], x.shape[-1])
            x, indices = max_pool_with_indices(x)
            steps.insert(0, (indices, size))
        return BranchTap(x, steps)

    def tap_layers(self, at: str = "pool2") -> list[nn.Module]:
        """The layers `tap` runs: what learns with the branch when it is trained from scratch (Fig. 6)."""
        return [self.input_convention, *self.encoder[:tap_depth(at)]]

    def forward_with_tap(self, x: torch.Tensor, at: str = "pool2") -> tuple[torch.Tensor, BranchTap]:
        """Logits and the roughness branch's tap at `at` from one pass (the same logits at every tap)."""
        tap = self.tap(x, at)
        steps = list(reversed(tap.unpool_steps))           # (indices, size) of pool1, pool2, ...
        x = tap.features
        for stage in self.encoder[len(steps):]:
            x = stage(x)
            size = (x.shape[-2], x.shape[-1])
            x, indices = max_pool_with_indices(x)
            steps.append((indices, size))
        for stage, (indices, size) in zip(self.decoder, reversed(steps), strict=True):
            x = stage(unpool(x, indices, size))
        return self.classifier(x), tap

    def encoder_convolutions(self) -> list[nn.Conv2d]:
        return [module for module in self.encoder.modules() if isinstance(module, nn.Conv2d)]


def load_vgg16_encoder(model: SegNet, state_dict: dict[str, torch.Tensor]) -> int:
    """Copy a torchvision-style VGG16 / VGG16-BN `features.*` state dict into the encoder, layer by
    layer in order (conv weights and biases, and BN statistics when present). Returns the number
    of tensors copied; a shape mismatch (e.g. another width) is a ValueError."""
    def layer_number(key: str) -> int:
        return int(key.split(".")[1])

    feature_keys = sorted({layer_number(k) for k in state_dict if k.startswith("features.")})
    convs = [n for n in feature_keys if state_dict[f"features.{n}.weight"].ndim == 4]
    norms = [n for n in feature_keys if f"features.{n}.running_mean" in state_dict]
    targets = [m for m in model.encoder.modules() if isinstance(m, (nn.Conv2d, nn.BatchNorm2d))]
    target_convs = [m for m in targets if isinstance(m, nn.Conv2d)]
    target_norms = [m for m in targets if isinstance(m, nn.BatchNorm2d)]
    if len(convs) != len(target_convs) or (norms and len(norms) != len(target_norms)):
        raise ValueError(f"expected {len(target_convs)} VGG16 convolutions, found {len(convs)}")
    copied = 0
    pairs = [(n, m) for n, m in zip(convs, target_convs, strict=True)]
    pairs += [(n, m) for n, m in zip(norms, target_norms, strict=False)]
    with torch.no_grad():
        for number, module in pairs:
            for name, tensor in module.state_dict().items():
                source = state_dict[f"features.{number}.{name}"]
                if source.shape != tensor.shape:
                    raise ValueError(f"features.{number}.{name}: shape {tuple(source.shape)}, "
                                     f"this SegNet has {tuple(tensor.shape)}")
                tensor.copy_(source)
                copied += 1
    return copied


def expected_preprocessing(checkpoint: dict, vgg16: bool) -> str:
    """The input convention a weights file was trained with: its `preprocessing` entry (our
    checkpoints and the Caffe import write one), else torchvision's for a VGG16 `features.*` state
    dict and ours (unit) for any other."""
    return str(checkpoint.get("preprocessing") or checkpoint.get("model_settings", {}).get("preprocessing")
               or ("imagenet" if vgg16 else "unit"))


def load_pretrained(model: SegNet, path: str | Path) -> dict[str, list[str]]:
    """Initialise from a file the user supplies (the study starts from Cityscapes or SUN RGB-D
    weights): a torchvision VGG16(-BN) state dict, or a project checkpoint / SegNet state dict
    (python -m src.models.caffe writes one from the Caffe files), of which every tensor whose name
    and shape match is copied (a classifier for another class count is left out). The file's input
    convention must be the model's (models.segnet.preprocessing). Loaded with weights_only=True:
    the file cannot run code."""
    try:
        checkpoint = read_checkpoint(path)
    except DataError as error:
        raise ValueError(str(error)) from error
    state = checkpoint.get("model", checkpoint)
    if not isinstance(state, dict):
        raise ValueError(f"{path}: not a state dict or checkpoint")
    vgg16 = any(key.startswith("features.") for key in state)
    expected = expected_preprocessing(checkpoint, vgg16)
    if expected != model.input_convention.name:
        raise ValueError(f"{path}: its weights expect '{expected}' input, the network is built for "
                         f"'{model.input_convention.name}': set models.segnet.preprocessing={expected}")
    if vgg16:
        load_vgg16_encoder(model, state)
        return {"loaded": ["encoder (VGG16)"], "left_out": []}
    own = model.state_dict()
    loaded = [k for k, v in state.items() if k in own and own[k].shape == v.shape]
    if not any(key.startswith("encoder.") for key in loaded):
        raise ValueError(f"{path}: no encoder tensor of this SegNet found (another width?)")
    model.load_state_dict({**own, **{k: state[k] for k in loaded}})
    return {"loaded": loaded, "left_out": sorted(set(state) - set(loaded))}
