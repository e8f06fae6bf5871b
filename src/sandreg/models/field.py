"""A learned geodesic distance field: one network pass per goal instead of one per
goal pair.

:class:`FieldNet` looks at the map with one goal drawn on it and predicts the shortest-path
distance from that goal to every pixel (the exact labels come from
:func:`sandreg.geometry.fields.geodesic_field`).  It is S&Reg's encoder and decoder
(:mod:`sandreg.models.sreg`) with a one-channel head and no regression head; the distance is
normalised by the input's diagonal, as S&Reg's length is.  Pairwise lengths and promising
regions are read off two goals' fields by
:class:`sandreg.models.field_pairs.FieldPairPredictor`.

Input ``(B, 2, S, S)`` float in [0, 1]: channel 0 the free space (1 free, 0 occupied),
channel 1 the goal's disc (:func:`render_field_input`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from sandreg.models.sreg import Decoder, Encoder
from sandreg.registry import Registry


class FieldOutput(NamedTuple):
    """What :class:`FieldNet` returns.

    Attributes:
        field: ``(B, 1, S, S)`` predicted distance from the goal, normalised by the input's
            diagonal ``S * sqrt(2)`` (>= 0).
    """

    field: torch.Tensor


@dataclass(frozen=True)
class FieldConfig:
    """Every init argument of :class:`FieldNet` (stored in checkpoints)."""

    input_size: int = 256
    in_channels: int = 2
    encoder_channels: tuple[int, ...] = (16, 32, 64, 128, 256)
    dropout: float = 0.0
    se_reduction: int = 16
    input_downsample: int = 2

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["encoder_channels"] = list(self.encoder_channels)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> FieldConfig:
        kw = dict(d)
        kw["encoder_channels"] = tuple(kw["encoder_channels"])
        return cls(**kw)


FIELD_PRESETS: Registry[FieldConfig] = Registry("field model preset")
# compact: S&Reg compact's encoder and decoder (base 16, run at half resolution)
FIELD_PRESETS.add("compact", FieldConfig())


class FieldNet(nn.Module):
    """Encoder, decoder and a one-channel distance head (softplus, so never negative)."""

    model_name = "field"
    config_class = FieldConfig

    def __init__(self, config: FieldConfig | None = None) -> None:
        super().__init__()
        self.config = config or FIELD_PRESETS.get("compact")
        c = self.config
        inner = c.input_size // c.input_downsample
        if c.input_size % c.input_downsample or inner % 2 ** (len(c.encoder_channels) - 1):
            raise ValueError(f"input_size {c.input_size} is not divisible by the network's strides")
        self.encoder = Encoder(c.in_channels, c.encoder_channels, c.dropout)
        self.decoder = Decoder(self.encoder.out_channels, c.dropout, c.se_reduction)
        self.head = nn.Conv2d(self.decoder.out_channels, 1, 3, padding=1)

    def forward(self, x: torch.Tensor) -> FieldOutput:
        c = self.config
        if x.ndim != 4 or x.shape[1] != c.in_channels or x.shape[2:] != (c.input_size,) * 2:
            raise ValueError(
                f"expected input (B, {c.in_channels}, {c.input_size}, {c.input_size}), "
                f"got {tuple(x.shape)}"
            )
        d = c.input_downsample
        if d > 1:
            x = F.avg_pool2d(x, d)
        y = F.softplus(self.head(self.decoder(self.encoder(x))).float())
        if d > 1:
            y = F.interpolate(y, scale_factor=d, mode="bilinear", align_corners=False)
        return FieldOutput(y)

    def n_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())


def graph_outputs(model: FieldNet, x: torch.Tensor) -> dict[str, torch.Tensor]:
    """The network's output as its graph's named output (``field`` ``(B, 1, S, S)``,
    normalised): what the torch backend returns."""
    return {"field": model(x).field}


FIELD_FLOOR = 8.0 / (256 * 2**0.5)
"""The relative error's denominator is at least this (8 px at 256x256, normalised): near the
goal a pixel's error counts as absolute, not relative."""


class FieldLossTerms(NamedTuple):
    total: torch.Tensor
    rel: torch.Tensor
    """Mean relative error over the reachable free pixels."""
    grad: torch.Tensor
    """Mean absolute error of the field's finite differences (per pixel, normalised)."""


def field_loss(out: FieldOutput, target: torch.Tensor, weight_grad: float = 1.0) -> FieldLossTerms:
    """Relative L1 error of the predicted field on the pixels the goal reaches (``target``
    finite), plus ``weight_grad`` times the L1 error of its horizontal and vertical finite
    differences where both pixels are reached (the gradient term: the field's slope is 1
    along a path and bends at walls).  ``target`` ``(B, 1, S, S)``, normalised like the
    prediction, ``inf`` where unreached."""
    pred = out.field.float()
    reach = torch.isfinite(target)
    t = torch.where(reach, target, torch.zeros_like(target))
    w = reach.float()
    err = (pred - t).abs() / t.clamp_min(FIELD_FLOOR)
    rel = (err * w).sum() / w.sum().clamp_min(1.0)
    terms = []
    for dim in (2, 3):
        both = w.narrow(dim, 1, w.shape[dim] - 1) * w.narrow(dim, 0, w.shape[dim] - 1)
        dp = pred.diff(dim=dim)
        dt = t.diff(dim=dim)
        terms.append(((dp - dt).abs() * both).sum() / both.sum().clamp_min(1.0))
    # per pixel the exact slope is at most 1 / (S * sqrt(2)); scale the term to order 1
    grad = (terms[0] + terms[1]) * (pred.shape[-1] * 2**0.5) / 2
    return FieldLossTerms(rel + weight_grad * grad, rel, grad)
