"""The weighted geometric loss (paper Eqs. 6-11)."""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F

from sandreg.models.sreg import SRegOutput

DEFAULT_ALPHAS: tuple[float, ...] = (1.0, 1.0, 0.1)
"""Weights (BCE, Dice, MSE[, path recall]) of the log-losses; chosen by the ablations in
docs/MODEL.md. A missing fourth weight is 0."""

PATH_LOG_FLOOR = 0.02
"""Added to the path recall term inside its logarithm: ``log(L_path + 0.02)``.

Without it the term's gradient grows as ``1 / L_path`` while the region covers ever more of
the path; late in a long run it then takes over, painting the region far wider than its label
(docs/experiments/2026-12-14-retraining-on-new-families.md). With the floor the term stops
pulling once the path is about 98% covered."""


class LossTerms(NamedTuple):
    total: torch.Tensor
    bce: torch.Tensor
    dice: torch.Tensor
    mse: torch.Tensor
    path: torch.Tensor
    """1 - the share of the exact path's pixels the region covers (0 without a path mask)."""


def dice_loss(prob: torch.Tensor, target: torch.Tensor, eps: float = 1e-7) -> torch.Tensor:
    """Eqs. 7-9: ``1 - 2|y . y_hat| / (|y|^2 + |y_hat|^2)`` per sample, averaged."""
    dims = tuple(range(1, prob.ndim))
    inter = (prob * target).sum(dims)
    denom = (target * target).sum(dims) + (prob * prob).sum(dims)
    return (1.0 - 2.0 * inter / (denom + eps)).mean()


def path_recall_loss(prob: torch.Tensor, path: torch.Tensor) -> torch.Tensor:
    """``1 - sum(p * S) / sum(S)`` per sample, averaged: S marks the exact path's pixels.

    A skeleton-recall term (the band label's skeleton is the path itself): it is 0 only when
    the predicted region covers every pixel the optimal path crosses, which is what joins
    the goals; Dice alone barely notices a thin break at a door.
    """
    dims = tuple(range(1, prob.ndim))
    covered = (prob * path).sum(dims) / path.sum(dims).clamp_min(1.0)
    return 1.0 - covered.mean()


def geometric_loss(
    out: SRegOutput,
    region: torch.Tensor,
    length: torch.Tensor,
    alphas: tuple[float, ...] = DEFAULT_ALPHAS,
    eps: float = 1e-8,
    path: torch.Tensor | None = None,
    path_floor: float = PATH_LOG_FLOOR,
) -> LossTerms:
    """``sum_i alpha_i * log(L_i)`` over BCE (Eq. 6), Dice (Eqs. 7-9), MSE (Eq. 10) and,
    beyond the paper, path recall (:func:`path_recall_loss`, as ``log(L + PATH_LOG_FLOOR)``).

    Args:
        out: the network's output.
        region: ``(B, 1, H, W)`` target region in {0, 1}.
        length: ``(B,)`` target length, normalised like the network's output.
        alphas: the importance of each loss (Eq. 11): three weights, or four with the path
            recall's.
        path: ``(B, 1, H, W)`` the exact path's pixels in {0, 1}; needed when the fourth
            weight is not 0.
        path_floor: added to the path recall term inside its logarithm
            (:data:`PATH_LOG_FLOOR`; 0 lets the term pull ever harder as the region covers
            more of the path, which widens the regions).

    BCE is the pixel mean rather than Eq. 6's sum: inside a logarithm the two differ by a
    constant, so their gradients are the same.
    """
    if len(alphas) not in (3, 4):
        raise ValueError(f"alphas must hold three or four weights, got {len(alphas)}")
    logits = out.region_logits.float()
    target = region.float()
    bce = F.binary_cross_entropy_with_logits(logits, target)
    prob = torch.sigmoid(logits)
    dice = dice_loss(prob, target)
    mse = F.mse_loss(out.length.float(), length.float())
    a1, a2, a3 = alphas[:3]
    a4 = alphas[3] if len(alphas) == 4 else 0.0
    total = a1 * torch.log(bce + eps) + a2 * torch.log(dice + eps) + a3 * torch.log(mse + eps)
    recall = torch.zeros((), device=logits.device)
    if path is not None:
        recall = path_recall_loss(prob, path.float())
    elif a4:
        raise ValueError("a path recall weight needs the path mask (path=...)")
    if path_floor < 0:
        raise ValueError(f"path_floor must be >= 0, got {path_floor}")
    if a4:
        total = total + a4 * torch.log(recall + (path_floor or eps))
    return LossTerms(total, bce, dice, mse, recall)
