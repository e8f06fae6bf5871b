"""The S&Reg multi-task network: a UNet-style encoder/decoder with SE layers for the promising
region (segmentation) and a convolutional regression head, fed with the predicted region,
for the path length (paper Sec. III-A, Figs. 4 and 5).

The encoder returns a list of features and exposes ``out_channels``; the decoder and heads are
built from that alone.  ``forward`` always returns an :class:`SRegOutput`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, NamedTuple

import torch
from torch import nn

from sandreg.models.blocks import (
    DecodeBlock,
    Downsample,
    EncodeBlock,
    FeatureExtract,
    SqueezeExcitation,
)
from sandreg.registry import Registry


class SRegOutput(NamedTuple):
    """What the network returns.

    Attributes:
        region_logits: ``(B, 1, H, W)`` pre-sigmoid region scores.
        region: ``(B, 1, H, W)`` region probabilities (sigmoid of the logits).
        length: ``(B,)`` predicted length, normalised by the map's diagonal.
    """

    region_logits: torch.Tensor
    region: torch.Tensor
    length: torch.Tensor


class Encoder(nn.Module):
    """Five feature-encode blocks with stride-2 convolutions between them."""

    def __init__(self, in_channels: int, channels: tuple[int, ...], dropout: float) -> None:
        super().__init__()
        self.blocks = nn.ModuleList()
        self.downs = nn.ModuleList()
        c_prev = in_channels
        for k, c in enumerate(channels):
            if k > 0:
                self.downs.append(Downsample(c_prev))
            self.blocks.append(EncodeBlock(c_prev, c, dropout))
            c_prev = c
        self.out_channels = tuple(channels)

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        feats = []
        for k, block in enumerate(self.blocks):
            if k > 0:
                x = self.downs[k - 1](x)
            x = block(x)
            feats.append(x)
        return feats


class Decoder(nn.Module):
    """Four decode blocks mirroring the encoder; an SE layer before every upsampling."""

    def __init__(self, encoder_channels: tuple[int, ...], dropout: float, reduction: int) -> None:
        super().__init__()
        chans = list(encoder_channels)
        self.se = nn.ModuleList()
        self.blocks = nn.ModuleList()
        c_in = chans[-1]
        for skip in reversed(chans[:-1]):
            self.se.append(SqueezeExcitation(c_in, reduction))
            self.blocks.append(DecodeBlock(c_in, skip, skip, dropout))
            c_in = skip
        self.out_channels = c_in

    def forward(self, feats: list[torch.Tensor]) -> torch.Tensor:
        x = feats[-1]
        for se, block, skip in zip(self.se, self.blocks, reversed(feats[:-1])):
            x = block(se(x), skip)
        return x


class SegmentationHead(nn.Module):
    """A plain convolution to one channel (the sigmoid is applied by the model)."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.conv = nn.Conv2d(channels, 1, 3, padding=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv(x)


class RegressionHead(nn.Module):
    """Feature-extract blocks on the predicted region, then fully connected layers.

    Paper size: channels (32, 64, 128, 256) take (1, 256, 256) to (256, 16, 16); flattened
    (65,536) into a 1024-unit ReLU layer and one output.
    """

    def __init__(self, input_size: int, channels: tuple[int, ...], hidden: int) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        c_prev = 1
        for c in channels:
            layers.append(FeatureExtract(c_prev, c))
            c_prev = c
        self.features = nn.Sequential(*layers)
        side = input_size // 2 ** len(channels)
        self.fc = nn.Sequential(
            nn.Flatten(),
            nn.Linear(c_prev * side * side, hidden),
            nn.ReLU(inplace=True),
            nn.Linear(hidden, 1),
        )

    def forward(self, region: torch.Tensor) -> torch.Tensor:
        return self.fc(self.features(region)).squeeze(1)


@dataclass(frozen=True)
class SRegConfig:
    """Every init argument of :class:`SRegNet` (stored in checkpoints)."""

    input_size: int = 256
    in_channels: int = 3
    encoder_channels: tuple[int, ...] = (64, 128, 256, 512, 1024)
    dropout: float = 0.1
    se_reduction: int = 16
    head_channels: tuple[int, ...] = (32, 64, 128, 256)
    head_hidden: int = 1024
    input_downsample: int = 1
    detach_region: bool = False

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["encoder_channels"] = list(self.encoder_channels)
        d["head_channels"] = list(self.head_channels)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SRegConfig:
        kw = dict(d)
        kw["encoder_channels"] = tuple(kw["encoder_channels"])
        kw["head_channels"] = tuple(kw["head_channels"])
        return cls(**kw)


PRESETS: Registry[SRegConfig] = Registry("model preset")
for _name, _config in {
    # the paper's size: about 99M parameters (67M in the first fully connected layer)
    "paper": SRegConfig(),
    # shipped on CPU: base-16 encoder run at half resolution (the 256x256 input is average-
    # pooled to 128x128, the region upsampled back), a narrow regression head (8x8x32 -> 256)
    "compact": SRegConfig(
        encoder_channels=(16, 32, 64, 128, 256),
        dropout=0.05,
        head_channels=(16, 32, 64, 32),
        head_hidden=256,
        input_downsample=2,
    ),
}.items():
    PRESETS.add(_name, _config)
preset = PRESETS.get


class SRegNet(nn.Module):
    """The multi-task network.

    Input ``(B, 3, H, W)`` float RGB in [0, 1] (see :func:`sandreg.encoding.render_input`),
    ``H == W == config.input_size``.
    """

    model_name = "sreg"
    config_class = SRegConfig

    def __init__(self, config: SRegConfig | None = None) -> None:
        super().__init__()
        self.config = config or PRESETS.get("compact")
        c = self.config
        inner = c.input_size // c.input_downsample
        strides = 2 ** max(len(c.encoder_channels) - 1, len(c.head_channels))
        if c.input_size % c.input_downsample or inner % strides:
            raise ValueError(f"input_size {c.input_size} is not divisible by the network's strides")
        self.encoder = Encoder(c.in_channels, c.encoder_channels, c.dropout)
        self.decoder = Decoder(self.encoder.out_channels, c.dropout, c.se_reduction)
        self.seg_head = SegmentationHead(self.decoder.out_channels)
        self.reg_head = RegressionHead(inner, c.head_channels, c.head_hidden)

    def forward(self, x: torch.Tensor) -> SRegOutput:
        c = self.config
        if x.ndim != 4 or x.shape[1] != c.in_channels or x.shape[2:] != (c.input_size,) * 2:
            raise ValueError(
                f"expected input (B, {c.in_channels}, {c.input_size}, {c.input_size}), "
                f"got {tuple(x.shape)}"
            )
        d = c.input_downsample
        if d > 1:
            x = nn.functional.avg_pool2d(x, d)
        logits = self.seg_head(self.decoder(self.encoder(x)))
        region_in = torch.sigmoid(logits)
        # detach_region: the length loss trains the regression head only, not the decoder
        length = self.reg_head(region_in.detach() if c.detach_region else region_in)
        if d > 1:
            logits = nn.functional.interpolate(
                logits, scale_factor=d, mode="bilinear", align_corners=False
            )
        return SRegOutput(logits, torch.sigmoid(logits), length)

    def n_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())


def graph_outputs(model: SRegNet, x: torch.Tensor) -> dict[str, torch.Tensor]:
    """The network's output as its graph's named outputs (``region`` ``(B, 1, S, S)``
    probabilities, ``length`` ``(B,)`` normalised): what the torch backend returns."""
    out = model(x)
    return {"region": out.region, "length": out.length}
