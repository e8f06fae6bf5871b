"""Batched PyTorch inference: rendered pairs in, regions and lengths (in pixels) out."""

from __future__ import annotations

import numpy as np
import torch
from numpy.typing import NDArray

from sandreg.models.pairs import NetworkPairPredictor
from sandreg.models.precision import autocast, resolve_precision
from sandreg.models.sreg import SRegNet


class Predictor(NetworkPairPredictor):
    """Runs an :class:`SRegNet` with PyTorch; a pair predictor for the planners too.

    Args:
        model: the network (put in eval mode here).
        device: ``cpu`` or ``cuda``.
        precision: ``auto`` (bf16 where the hardware has it), ``bf16`` or ``fp32``.
        batch_size: pairs per forward pass.
        lengths: ``region`` (default) or ``regression``
            (:class:`~sandreg.models.pairs.NetworkPairPredictor`).
    """

    name = "torch"

    def __init__(
        self,
        model: SRegNet,
        *,
        device: str = "cpu",
        precision: str = "auto",
        batch_size: int = 32,
        lengths: str = "region",
    ) -> None:
        super().__init__(model.config.input_size, batch_size, lengths)
        self.model = model.to(device).eval()
        self.model.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
        self.device = device
        self.precision = resolve_precision(precision, device)
        self.diagonal = float(np.hypot(self.input_size, self.input_size))

    def forward(self, x: NDArray[np.float32]) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """``(B, 3, S, S)`` float32 in [0, 1] -> regions ``(B, S, S)``, normalised lengths."""
        size = self.input_size
        if x.shape[1:] != (3, size, size):
            raise ValueError(f"inputs must be (3, {size}, {size}), got {x.shape[1:]}")
        with torch.inference_mode():
            t = torch.from_numpy(np.ascontiguousarray(x)).to(self.device)
            t = t.contiguous(memory_format=torch.channels_last)
            with autocast(self.device, self.precision):
                out = self.model(t)
            return out.region.float()[:, 0].cpu().numpy(), out.length.float().cpu().numpy()
