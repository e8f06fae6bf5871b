"""Building blocks of the S&Reg network (paper Fig. 5)."""

from __future__ import annotations

import torch
from torch import nn


def conv_bn_act(
    c_in: int, c_out: int, *, stride: int = 1, dropout: float = 0.0, slope: float = 0.01
) -> nn.Sequential:
    """3x3 convolution, batch norm, (dropout,) LeakyReLU."""
    layers: list[nn.Module] = [
        nn.Conv2d(c_in, c_out, 3, stride=stride, padding=1, bias=False),
        nn.BatchNorm2d(c_out),
    ]
    if dropout > 0:
        layers.append(nn.Dropout2d(dropout))
    layers.append(nn.LeakyReLU(slope, inplace=True))
    return nn.Sequential(*layers)


class EncodeBlock(nn.Sequential):
    """Feature-encode block: two 3x3 convolutions, each with batch norm, dropout, LeakyReLU."""

    def __init__(self, c_in: int, c_out: int, dropout: float = 0.0) -> None:
        super().__init__(
            conv_bn_act(c_in, c_out, dropout=dropout), conv_bn_act(c_out, c_out, dropout=dropout)
        )


class Downsample(nn.Sequential):
    """Stride-2 3x3 convolution with batch norm and LeakyReLU (the paper's, not pooling)."""

    def __init__(self, channels: int) -> None:
        super().__init__(conv_bn_act(channels, channels, stride=2))


class SqueezeExcitation(nn.Module):
    """Squeeze-and-Excitation (Hu et al.): channel gates from global average pooling."""

    def __init__(self, channels: int, reduction: int = 16) -> None:
        super().__init__()
        hidden = max(1, channels // reduction)
        self.fc1 = nn.Conv2d(channels, hidden, 1)
        self.fc2 = nn.Conv2d(hidden, channels, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        s = x.mean(dim=(2, 3), keepdim=True)
        s = torch.sigmoid(self.fc2(torch.relu(self.fc1(s))))
        return x * s


class DecodeBlock(nn.Module):
    """Feature-decode block: nearest x2 upsampling, 1x1 conv halving the channels,
    concatenation with the encoder feature of the same scale, two 3x3 convolutions."""

    def __init__(self, c_in: int, c_skip: int, c_out: int, dropout: float = 0.0) -> None:
        super().__init__()
        self.up = nn.Upsample(scale_factor=2, mode="nearest")
        self.reduce = nn.Conv2d(c_in, c_in // 2, 1)
        self.convs = EncodeBlock(c_in // 2 + c_skip, c_out, dropout)

    def forward(self, x: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        x = self.reduce(self.up(x))
        return self.convs(torch.cat([x, skip], dim=1))


class FeatureExtract(nn.Sequential):
    """Regression feature-extract block: 3x3 conv (stride 1), batch norm, LeakyReLU,
    2x2 max pooling."""

    def __init__(self, c_in: int, c_out: int) -> None:
        super().__init__(conv_bn_act(c_in, c_out), nn.MaxPool2d(2))
