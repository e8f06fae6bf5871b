"""The S&Reg network as a pair predictor: maps of any size in, lengths and regions in map
units out.

Torch-free: the predictor runs on a backend (:mod:`sandreg.models.backends`: OpenVINO, ONNX
Runtime or PyTorch), which supplies only a batch forward pass; rendering the inputs, the
network frame and the bookkeeping live here once.

Inputs are drawn as in training (:func:`sandreg.encoding.render_input`) but incrementally:
the map is drawn once, and each pair only paints its two goal discs into a copy, inside a
small window (byte-identical to ``render_input``; tested).

The lengths a predictor returns are the network's own (the regression head's), raised to
the straight line; how a planner turns the prediction into the lengths it orders the goals
on (for S&Reg by default: real paths kept to the regions) is the planner's
(:mod:`sandreg.planners.lengths`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sandreg.geometry.discs import GOAL_RADIUS_PX, disc_window
from sandreg.maps.netframe import NetworkFrame
from sandreg.maps.occupancy import OccupancyMap
from sandreg.prediction import PairPrediction


def at_least_straight(
    lengths: NDArray[np.floating], a: NDArray[np.float64], b: NDArray[np.float64]
) -> NDArray[np.float64]:
    """``lengths`` raised to the straight-line distance ``|ab|`` where they fall short of it.

    No path between two points is shorter than the segment between them, so a predicted
    length below it is wrong by construction, and the segment's length is closer to the
    truth, so raising such lengths lowers the error (docs/MODEL.md, Evaluation).
    """
    straight = np.hypot(*(np.asarray(b, np.float64) - np.asarray(a, np.float64)).T)
    return np.maximum(np.asarray(lengths, dtype=np.float64), straight)


_START_RGB = (255, 0, 0)
_GOAL_RGB = (0, 0, 255)


class PairRenderer:
    """Draws network inputs for goal pairs on one ``(S, S)`` network-frame map.

    Args:
        occupied: ``(S, S)`` bool, the map in the network frame.
        radius: goal disc radius (network pixels).
    """

    def __init__(self, occupied: NDArray[np.bool_], radius: float = GOAL_RADIUS_PX) -> None:
        self.occupied = np.asarray(occupied, dtype=bool)
        grey = np.where(self.occupied, 0, 255).astype(np.uint8)
        self.base = np.stack([grey, grey, grey])
        self.radius = float(radius)
        self.shape = grey.shape

    def _disc(self, centre: NDArray[np.float64]) -> tuple[slice, slice, NDArray[np.bool_]]:
        """The disc's window and its mask (pixel centres within ``radius``, as disc_mask)."""
        return disc_window(self.shape, centre, self.radius)

    def render_into(
        self, out: NDArray[np.uint8], start: NDArray[np.float64], goal: NDArray[np.float64]
    ) -> None:
        """Write the ``(3, S, S)`` input of one pair into ``out``."""
        out[...] = self.base
        for centre, colour in ((start, _START_RGB), (goal, _GOAL_RGB)):
            rs, cs, mask = self._disc(centre)
            for ch in range(3):
                out[ch, rs, cs][mask] = colour[ch]

    def render(self, start: NDArray[np.float64], goal: NDArray[np.float64]) -> NDArray[np.uint8]:
        out = np.empty_like(self.base)
        self.render_into(out, start, goal)
        return out


class NetRegions:
    """Regions held compactly in the network frame (uint8), resampled to the map on demand.

    ``K`` regions at the network's ``R`` x ``R`` output cost ``K * R * R`` bytes whatever the
    map's size (the shipped network's R = 128: 1,225 pairs for 50 goals take 20 MiB).
    """

    def __init__(self, frame: NetworkFrame, probs_u8: NDArray[np.uint8]) -> None:
        self.frame = frame
        self.probs_u8 = probs_u8

    def __len__(self) -> int:
        return len(self.probs_u8)

    def __getitem__(self, k: int) -> NDArray[np.float32]:
        return self.frame.to_map(self.probs_u8[k]).astype(np.float32) / np.float32(255.0)


class NetworkPairPredictor:
    """A :class:`~sandreg.prediction.PairPredictor` for the S&Reg network, on a backend.

    Args:
        backend: what runs the network's graph (:mod:`sandreg.models.backends`): drawn
            ``(B, 3, S, S)`` uint8 inputs -> ``region`` probabilities ``(B, 1, R, R)`` (any
            square resolution ``R`` dividing ``S``) and ``length`` ``(B,)`` normalised by
            the input's diagonal ``S * sqrt(2)``.
        batch_size: pairs per forward pass (bounds memory).
    """

    kind = "sreg"

    def __init__(self, backend: Any, *, batch_size: int = 8) -> None:
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        self.backend = backend
        self.input_size = int(backend.input_size)
        self.batch_size = int(batch_size)

    @property
    def name(self) -> str:
        """The runtime the network runs in (``openvino``, ``onnx``, ``torch``)."""
        return str(self.backend.name)

    def forward_uint8(
        self, x: NDArray[np.uint8]
    ) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """Region probabilities ``(B, R, R)`` and normalised lengths ``(B,)`` for drawn inputs."""
        out = self.backend.forward(x)
        region, length = out["region"], out["length"]
        return region[:, 0].copy(), np.asarray(length, dtype=np.float32).reshape(-1)

    def _batches(self, n: int) -> Iterator[tuple[int, int]]:
        for i in range(0, n, self.batch_size):
            yield i, min(n, i + self.batch_size)

    def predict_images(
        self, images: Sequence[NDArray[np.uint8]] | NDArray[np.uint8]
    ) -> tuple[NDArray[np.float32], NDArray[np.float64]]:
        """Regions ``(N, S, S)`` (probabilities; a lower-resolution output is enlarged by
        nearest neighbour) and lengths ``(N,)`` in input pixels, for rendered inputs."""
        n, size = len(images), self.input_size
        regions = np.empty((n, size, size), dtype=np.float32)
        lengths = np.empty(n, dtype=np.float64)
        for i, j in self._batches(n):
            chunk = np.stack(list(images[i:j]))
            if chunk.shape[1:] != (3, size, size):
                raise ValueError(f"inputs must be (3, {size}, {size}), got {chunk.shape[1:]}")
            probs, norm = self.forward_uint8(chunk.astype(np.uint8, copy=False))
            f = size // probs.shape[-1]
            regions[i:j] = np.repeat(np.repeat(probs, f, axis=-2), f, axis=-1) if f > 1 else probs
            lengths[i:j] = np.asarray(norm, dtype=np.float64) * size * math.sqrt(2.0)
        return regions, lengths

    def predict_pairs(self, occupancy: OccupancyMap, pairs: NDArray[np.float64]) -> PairPrediction:
        """The network's lengths (map pixels, raised to the straight line) and regions (on
        the map's grid, held in the network frame) for ``(K, 2, 2)`` goal pairs."""
        pts = pairs_array(pairs)
        t0 = time.perf_counter()
        size = self.input_size
        frame = NetworkFrame.fit(occupancy.shape, size)
        renderer = PairRenderer(frame.occupancy_to_net(occupancy.occupied))
        net_pts = frame.points_to_net(pts)
        k = len(pts)
        lengths = np.empty(k, dtype=np.float64)
        regions: NDArray[np.uint8] | None = None
        buf = np.empty((min(self.batch_size, max(k, 1)), 3, size, size), dtype=np.uint8)
        render_s, infer_s = time.perf_counter() - t0, 0.0
        for i, j in self._batches(k):
            t1 = time.perf_counter()
            for b in range(j - i):
                renderer.render_into(buf[b], net_pts[i + b, 0], net_pts[i + b, 1])
            t2 = time.perf_counter()
            probs, norm = self.forward_uint8(buf[: j - i])
            if regions is None:
                regions = np.empty((k, *probs.shape[-2:]), dtype=np.uint8)
            regions[i:j] = np.rint(np.clip(probs, 0.0, 1.0) * 255.0)
            lengths[i:j] = np.asarray(norm, dtype=np.float64) * size * math.sqrt(2.0)
            t3 = time.perf_counter()
            render_s += t2 - t1
            infer_s += t3 - t2
        if regions is None:
            regions = np.empty((0, size, size), dtype=np.uint8)
        return network_prediction(
            occupancy, frame, net_pts, regions, lengths, {"render": render_s, "inference": infer_s}
        )


def pairs_array(pairs: NDArray[np.float64]) -> NDArray[np.float64]:
    """``pairs`` as a ``(K, 2, 2)`` float array (map-frame points), or a ValueError."""
    pts = np.asarray(pairs, dtype=np.float64)
    if pts.ndim != 3 or pts.shape[1:] != (2, 2):
        raise ValueError(f"pairs must have shape (K, 2, 2), got {pts.shape}")
    return pts


def network_prediction(
    occupancy: OccupancyMap,
    frame: NetworkFrame,
    net_pts: NDArray[np.float64],
    regions: NDArray[np.uint8],
    lengths: NDArray[np.float64],
    timings: dict[str, float],
) -> PairPrediction:
    """A :class:`PairPrediction` from network-frame regions ``(K, R, R)`` (uint8,
    probability x 255) and lengths ``(K,)`` (network pixels, raised to the straight line
    and taken to the map's pixels); ``net_pts`` are the pairs in the network frame."""
    held = NetRegions(NetworkFrame.fit(occupancy.shape, regions.shape[-1]), regions)
    map_lengths = frame.lengths_to_map(at_least_straight(lengths, net_pts[:, 0], net_pts[:, 1]))
    return PairPrediction(lengths=map_lengths, regions=held, timings=timings, frame=frame)
