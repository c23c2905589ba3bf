"""The input convention a network's weights expect, as the network's first layer.

Every path of the pipeline (training, evaluation, export, inference, the robot) feeds RGB in
[0, 1] (pixel / 255). Weights trained elsewhere expect their own convention, so each network
converts at its input, with the convention stored in its weights file and exported in its ONNX
graph: a model is never fed the wrong one.

| name | what the first convolution sees | whose weights |
|---|---|---|
| `unit` | RGB, pixel / 255 (nothing done) | trained here from scratch |
| `imagenet` | RGB, (pixel / 255 - mean) / std (IMAGENET_MEAN, IMAGENET_STD below) | torchvision's VGG16 |
| `caffe_bgr` | BGR, 0-255 | SegNet-Tutorial's Caffe models (their data layer subtracts no mean) |
| `caffe_bgr_mean` | BGR, 0-255 minus the ILSVRC mean (103.939, 116.779, 123.68) | the Caffe VGG_ILSVRC_16_layers |
"""

from __future__ import annotations

import torch
from torch import nn

from src.core.config.models import PREPROCESSINGS

IMAGENET_MEAN, IMAGENET_STD = (0.485, 0.456, 0.406), (0.229, 0.224, 0.225)   # RGB, of pixel / 255
ILSVRC_MEAN_BGR = (103.939, 116.779, 123.68)                                 # BGR, of pixels 0-255

# name -> (channel order, scale, shift): y[:, c] = x[:, order[c]] * scale[c] + shift[c]
CONVENTIONS = {
    "unit": ((0, 1, 2), (1.0, 1.0, 1.0), (0.0, 0.0, 0.0)),
    "imagenet": ((0, 1, 2), tuple(1.0 / s for s in IMAGENET_STD),
                 tuple(-m / s for m, s in zip(IMAGENET_MEAN, IMAGENET_STD, strict=True))),
    "caffe_bgr": ((2, 1, 0), (255.0, 255.0, 255.0), (0.0, 0.0, 0.0)),
    "caffe_bgr_mean": ((2, 1, 0), (255.0, 255.0, 255.0), tuple(-m for m in ILSVRC_MEAN_BGR)),
}
assert tuple(CONVENTIONS) == PREPROCESSINGS, "src/core/config/models.py names the conventions"   # noqa: S101


class InputConvention(nn.Module):
    """RGB in [0, 1] -> the convention `name` (a per-channel affine map after a channel reorder,
    which the ONNX export keeps as two ops; `unit` is the identity and adds none)."""

    def __init__(self, name: str = "unit"):
        super().__init__()
        if name not in CONVENTIONS:
            raise ValueError(f"unknown input preprocessing '{name}' (known: {', '.join(PREPROCESSINGS)})")
        order, scale, shift = CONVENTIONS[name]
        self.name = name
        self.order = list(order)
        self.register_buffer("scale", torch.tensor(scale).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("shift", torch.tensor(shift).view(1, 3, 1, 1), persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.name == "unit":
            return x
        if self.order != [0, 1, 2]:
            x = x[:, self.order]
        return x * self.scale + self.shift

    def extra_repr(self) -> str:
        return self.name
