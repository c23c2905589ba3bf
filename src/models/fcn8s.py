"""FCN-8s (Long, Shelhamer, Darrell 2015), the study's reference for timing (App. B.1.2, Fig. B.2,
Table B.1): VGG16 with fc6/fc7 as convolutions, scores fused from pool4 and pool3, upsampled by
transposed convolutions. Same-padding convolutions and cropping replace the original's 100-pixel
padding, so any input size gives an output of that size."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from src.models.preprocessing import InputConvention
from src.models.segnet import VGG16_STAGES, scaled_channels


def _bilinear_kernel(channels: int, size: int) -> torch.Tensor:
    """Weights that make a transposed conv a bilinear upsampler (FCN's initialisation)."""
    factor = (size + 1) // 2
    centre = factor - 1 if size % 2 == 1 else factor - 0.5
    grid = torch.arange(size, dtype=torch.float32)
    profile = 1 - (grid - centre).abs() / factor
    weight = torch.zeros(channels, channels, size, size)
    weight[range(channels), range(channels)] = profile[:, None] * profile[None, :]
    return weight


def _upsampler(channels: int, factor: int) -> nn.ConvTranspose2d:
    layer = nn.ConvTranspose2d(channels, channels, 2 * factor, stride=factor, padding=factor // 2, bias=False)
    with torch.no_grad():
        layer.weight.copy_(_bilinear_kernel(channels, 2 * factor))
    return layer


class FCN8s(nn.Module):
    """VGG16 convolutions (conv + ReLU, no BN), 2x2 max-pools; fc6 (7x7, 4096) and fc7 (1x1, 4096)
    as convolutions with dropout; 1x1 score layers on fc7, pool4 and pool3; x2, x2 and x8
    upsampling with the 8s skip fusion. `width` scales every channel count (1.0 = the real one)."""

    def __init__(self, num_classes: int, width: float = 1.0, in_channels: int = 3, preprocessing: str = "unit"):
        super().__init__()
        self.input_convention = InputConvention(preprocessing)   # RGB in [0, 1] -> the weights' convention
        channels = scaled_channels(width)
        stages, previous = [], in_channels
        for stage_channels, (_, count) in zip(channels, VGG16_STAGES, strict=True):
            layers: list[nn.Module] = []
            for _ in range(count):
                layers += [nn.Conv2d(previous, stage_channels, 3, padding=1), nn.ReLU(inplace=True)]
                previous = stage_channels
            layers.append(nn.MaxPool2d(2, stride=2, ceil_mode=True))
            stages.append(nn.Sequential(*layers))
        self.to_pool3 = nn.Sequential(*stages[:3])
        self.to_pool4 = stages[3]
        self.to_pool5 = stages[4]
        fully_connected = max(8, round(4096 * width))
        self.fc = nn.Sequential(
            nn.Conv2d(channels[4], fully_connected, 7, padding=3), nn.ReLU(inplace=True), nn.Dropout2d(0.5),
            nn.Conv2d(fully_connected, fully_connected, 1), nn.ReLU(inplace=True), nn.Dropout2d(0.5),
        )
        self.score_fc = nn.Conv2d(fully_connected, num_classes, 1)
        self.score_pool4 = nn.Conv2d(channels[3], num_classes, 1)
        self.score_pool3 = nn.Conv2d(channels[2], num_classes, 1)
        self.up_fc = _upsampler(num_classes, 2)
        self.up_pool4 = _upsampler(num_classes, 2)
        self.up_final = _upsampler(num_classes, 8)
        self.num_classes = num_classes

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        height, width = x.shape[-2:]
        pool3 = self.to_pool3(self.input_convention(x))
        pool4 = self.to_pool4(pool3)
        scores = self.score_fc(self.fc(self.to_pool5(pool4)))
        scores = _crop(self.up_fc(scores), pool4) + self.score_pool4(pool4)
        scores = _crop(self.up_pool4(scores), pool3) + self.score_pool3(pool3)
        return self.up_final(scores)[:, :, :height, :width]


def _crop(x: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """x cut (or zero-padded, for ceil-mode remainders) to the spatial size of `like`."""
    height, width = like.shape[-2:]
    x = x[:, :, :height, :width]
    return F.pad(x, (0, width - x.shape[-1], 0, height - x.shape[-2]))
