"""The weighted geometric loss (paper Eqs. 6-11)."""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F

from sandreg.models.sreg import SRegOutput

DEFAULT_ALPHAS = (1.0, 1.0, 0.1)
"""Weights (BCE, Dice, MSE) of the log-losses; chosen by the ablation in docs/MODEL.md."""


class LossTerms(NamedTuple):
    total: torch.Tensor
    bce: torch.Tensor
    dice: torch.Tensor
    mse: torch.Tensor


def dice_loss(prob: torch.Tensor, target: torch.Tensor, eps: float = 1e-7) -> torch.Tensor:
    """Eqs. 7-9: ``1 - 2|y . y_hat| / (|y|^2 + |y_hat|^2)`` per sample, averaged."""
    dims = tuple(range(1, prob.ndim))
    inter = (prob * target).sum(dims)
    denom = (target * target).sum(dims) + (prob * prob).sum(dims)
    return (1.0 - 2.0 * inter / (denom + eps)).mean()


def geometric_loss(
    out: SRegOutput,
    region: torch.Tensor,
    length: torch.Tensor,
    alphas: tuple[float, float, float] = DEFAULT_ALPHAS,
    eps: float = 1e-8,
) -> LossTerms:
    """``sum_i alpha_i * log(L_i)`` over BCE (Eq. 6), Dice (Eqs. 7-9) and MSE (Eq. 10).

    Args:
        out: the network's output.
        region: ``(B, 1, H, W)`` target region in {0, 1}.
        length: ``(B,)`` target length, normalised like the network's output.
        alphas: the importance of each loss (Eq. 11).

    BCE is the pixel mean rather than Eq. 6's sum: inside a logarithm the two differ by a
    constant, so their gradients are the same.
    """
    logits = out.region_logits.float()
    target = region.float()
    bce = F.binary_cross_entropy_with_logits(logits, target)
    dice = dice_loss(torch.sigmoid(logits), target)
    mse = F.mse_loss(out.length.float(), length.float())
    a1, a2, a3 = alphas
    total = a1 * torch.log(bce + eps) + a2 * torch.log(dice + eps) + a3 * torch.log(mse + eps)
    return LossTerms(total, bce, dice, mse)
