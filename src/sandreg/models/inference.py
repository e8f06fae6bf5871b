"""Batched inference: rendered pairs in, regions and lengths (in pixels) out."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from numpy.typing import NDArray

from sandreg.data.sample import render_input
from sandreg.models.sreg import SRegNet
from sandreg.train.precision import autocast, resolve_precision


class Predictor:
    """Runs an :class:`SRegNet` on ``(3, H, W)`` uint8 inputs.

    Args:
        model: the network (put in eval mode here).
        device: ``cpu`` or ``cuda``.
        precision: ``auto`` (bf16 where the hardware has it), ``bf16`` or ``fp32``.
        batch_size: pairs per forward pass.
    """

    def __init__(
        self, model: SRegNet, *, device: str = "cpu", precision: str = "auto", batch_size: int = 32
    ) -> None:
        self.model = model.to(device).eval()
        self.model.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
        self.device = device
        self.precision = resolve_precision(precision, device)
        self.batch_size = batch_size
        size = model.config.input_size
        self.diagonal = float(np.hypot(size, size))

    def predict_images(
        self, images: Sequence[NDArray[np.uint8]] | NDArray[np.uint8]
    ) -> tuple[NDArray[np.float32], NDArray[np.float64]]:
        """Regions ``(N, H, W)`` (probabilities) and lengths ``(N,)`` in input pixels."""
        n = len(images)
        size = self.model.config.input_size
        regions = np.empty((n, size, size), dtype=np.float32)
        lengths = np.empty(n, dtype=np.float64)
        with torch.inference_mode():
            for i in range(0, n, self.batch_size):
                chunk = np.stack(list(images[i : i + self.batch_size]))
                if chunk.shape[1:] != (3, size, size):
                    raise ValueError(f"inputs must be (3, {size}, {size}), got {chunk.shape[1:]}")
                x = torch.from_numpy(chunk).to(self.device).float().div_(255.0)
                x = x.contiguous(memory_format=torch.channels_last)
                with autocast(self.device, self.precision):
                    out = self.model(x)
                regions[i : i + len(chunk)] = out.region.float()[:, 0].cpu().numpy()
                lengths[i : i + len(chunk)] = out.length.float().cpu().numpy() * self.diagonal
        return regions, lengths

    def predict_pairs(
        self, occupied: NDArray[np.bool_], pairs: NDArray[np.float64]
    ) -> tuple[NDArray[np.float32], NDArray[np.float64]]:
        """For ``(K, 2, 2)`` goal pairs on one map: regions ``(K, H, W)`` and lengths (px)."""
        images = [render_input(occupied, a, b) for a, b in np.asarray(pairs, dtype=float)]
        return self.predict_images(images)
