"""The network as a pair predictor: maps of any size in, lengths and regions in map units out.

Torch-free: the runtimes (:mod:`sandreg.models.inference` for PyTorch,
:mod:`sandreg.models.runtime` for ONNX Runtime) supply only a batch forward pass; rendering
the inputs, the network frame and the bookkeeping live here once.

Inputs are drawn as in training (:func:`sandreg.encoding.render_input`) but incrementally:
the map is drawn once, and each pair only paints its two goal discs into a copy, inside a
small window (byte-identical to ``render_input``; tested).

**Lengths.** By default (``lengths="region"``) a pair's length is not the regression head's
output but the length of a real path that keeps to the pair's predicted region
(:func:`region_lengths`): the network decides *which way* round the obstacles the path goes,
exact geometry measures it.  Measured on the map's own grid (maps up to
:data:`FULL_RESOLUTION_PIXELS`), the length is a real path's, so never below the exact one;
when the region holds the shortest path it is usually equal to it or just above, but in a
wide region the grid search can pass a small obstacle on its other side, which the
shortening cannot undo (docs/MODEL.md, Lengths from the regions;
docs/experiments/2026-12-14-region-lengths-ablation.md).  ``lengths="regression"``
gives the paper's regression head.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator, Sequence

import numpy as np
from numpy.typing import NDArray

from sandreg.geometry.discs import GOAL_RADIUS_PX, disc_window
from sandreg.maps.netframe import NetworkFrame
from sandreg.maps.occupancy import OccupancyMap
from sandreg.prediction import PairPrediction, RegionStack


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


LENGTH_SOURCES = ("region", "regression")
"""Where a :class:`NetworkPairPredictor`'s lengths come from (see the module docstring)."""


def check_lengths(lengths: str) -> str:
    """``lengths`` when it is one of :data:`LENGTH_SOURCES`, else ValueError naming them."""
    if lengths not in LENGTH_SOURCES:
        raise ValueError(f"lengths must be one of {', '.join(LENGTH_SOURCES)}, got {lengths!r}")
    return lengths


REGION_THRESHOLD = 0.5
"""Region probability from which a pixel belongs to the region a length's path keeps to."""


def region_lengths(
    occupied: NDArray[np.bool_],
    regions: RegionStack | Sequence[NDArray[np.generic]] | NDArray[np.generic],
    pts: NDArray[np.float64],
    *,
    threshold: float = REGION_THRESHOLD,
    radius: float = GOAL_RADIUS_PX,
) -> NDArray[np.float64]:
    """For each pair, the length of a real path that keeps to its region; NaN where the map
    does not join the pair (or an end point is not free).

    Args:
        occupied: ``(H, W)`` the map to measure on.
        regions: ``K`` region probabilities, each ``(H, W)``, or ``(R, R)`` with ``R``
            dividing a square map's side (enlarged by nearest neighbour); uint8 means
            probability times 255.
        pts: ``(K, 2, 2)`` the pairs, in ``occupied``'s pixels.
        threshold: region probability from which a pixel is in the region.
        radius: the goal discs added to each region (pixels of ``occupied``).

    The path is :func:`sandreg.geometry.regions.region_path`'s: A* that keeps to the region
    plus the two goal discs (leaving it only where it misses a passage), guided by the exact
    free-space grid distances to the pair's second goal, pulled taut against the map's
    obstacles.  The pairs are taken goal by goal, so each goal's distances are computed once
    and held only while its pairs are measured; a pair's length does not depend on the other
    pairs asked with it.  The goals' groups of pairs run on as many threads as the process
    has cores (the kernels release the GIL), each thread with its own search arrays: the
    lengths are the same, bit for bit, as one thread's.
    """
    import threading

    from sandreg.geometry.oracle import in_chunks
    from sandreg.geometry.regions import RegionPaths
    from sandreg.geometry.segments import path_length

    occ = np.asarray(occupied, dtype=bool)
    pts = np.asarray(pts, dtype=np.float64)
    out = np.full(len(pts), np.nan)
    order = np.lexsort((pts[:, 1, 1], pts[:, 1, 0]))  # pairs sharing a second goal together
    second = pts[order, 1]
    firsts = np.flatnonzero(np.r_[True, np.any(second[1:] != second[:-1], axis=1)])
    bounds = np.r_[firsts, len(order)]  # group g: order[bounds[g]:bounds[g + 1]]
    local = threading.local()

    def run(lo: int, hi: int) -> None:
        search = getattr(local, "search", None)
        if search is None:  # one per thread: its scratch arrays and its goal's distances
            search = local.search = RegionPaths(occ)
        for k in order[bounds[lo] : bounds[hi]]:
            a, b = pts[k]
            p = np.asarray(regions[k])
            mask = p >= (threshold * 255.0 if p.dtype == np.uint8 else threshold)
            if mask.shape != occ.shape:
                f = occ.shape[0] // mask.shape[0]
                if mask.shape[0] != mask.shape[1] or occ.shape != (f * mask.shape[0],) * 2:
                    raise ValueError(
                        f"region shape {mask.shape} does not fit the map's {occ.shape}"
                    )
                mask = np.repeat(np.repeat(mask, f, axis=0), f, axis=1)
            for centre in (a, b):
                rs, cs, disc = disc_window(occ.shape, centre, radius)
                mask[rs, cs] |= disc
            path = search.path(mask, a, b, exact_heuristic=True)
            if path is not None:
                out[k] = path_length(path)

    in_chunks(run, len(firsts), per_thread=8, min_per_thread=1)  # a goal's group: ms each
    return out


FULL_RESOLUTION_PIXELS = 512 * 512
"""Maps of at most this many pixels have their region lengths measured on their own grid;
larger ones in the network frame (see :meth:`NetworkPairPredictor.predict_pairs`)."""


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
    """A :class:`~sandreg.prediction.PairPredictor` around a batch forward pass.

    Subclasses implement :meth:`forward`: ``(B, 3, S, S)`` float32 inputs in [0, 1] ->
    region probabilities ``(B, R, R)`` (any square resolution ``R``) and lengths ``(B,)``
    normalised by the input's diagonal ``S * sqrt(2)``.

    Args:
        input_size: ``S``, the network's side.
        batch_size: pairs per forward pass (bounds memory).
        lengths: ``region`` (default) or ``regression`` (see the module docstring).
    """

    name = "network"

    def __init__(self, input_size: int, batch_size: int = 16, lengths: str = "region") -> None:
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        self.input_size = int(input_size)
        self.batch_size = int(batch_size)
        self.lengths = check_lengths(lengths)

    def forward(self, x: NDArray[np.float32]) -> tuple[NDArray[np.floating], NDArray[np.floating]]:
        raise NotImplementedError

    def forward_uint8(
        self, x: NDArray[np.uint8]
    ) -> tuple[NDArray[np.floating], NDArray[np.floating]]:
        """:meth:`forward` on drawn ``uint8`` inputs (``x / 255``); a runtime that scales
        the inputs itself overrides this and saves the float copy."""
        return self.forward(x.astype(np.float32) / np.float32(255.0))

    def using(self, lengths: str) -> NetworkPairPredictor:
        """This predictor with its lengths from ``lengths``, sharing the loaded network."""
        import copy

        other = copy.copy(self)
        other.lengths = check_lengths(lengths)
        return other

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
        """Lengths (map pixels) and regions (map grid) for ``(K, 2, 2)`` goal pairs.

        With ``lengths="region"`` a length is that of a real path that keeps to the pair's
        region (:func:`region_lengths`), measured on the map's own grid when it has at most
        :data:`FULL_RESOLUTION_PIXELS` pixels, else in the network frame (where gaps
        narrower than about ``1 / scale + 1`` map pixels are closed, so lengths through them
        come out long); a pair that is not joined keeps the regression head's length.  A
        length is never below its pair's straight-line distance (:func:`at_least_straight`).
        """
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
        timings = {"render": render_s, "inference": infer_s}
        return finish_prediction(
            occupancy,
            frame,
            renderer.occupied,
            pts,
            net_pts,
            regions,
            lengths,
            self.lengths,
            timings,
        )


def pairs_array(pairs: NDArray[np.float64]) -> NDArray[np.float64]:
    """``pairs`` as a ``(K, 2, 2)`` float array (map-frame points), or a ValueError."""
    pts = np.asarray(pairs, dtype=np.float64)
    if pts.ndim != 3 or pts.shape[1:] != (2, 2):
        raise ValueError(f"pairs must have shape (K, 2, 2), got {pts.shape}")
    return pts


def finish_prediction(
    occupancy: OccupancyMap,
    frame: NetworkFrame,
    net_occupied: NDArray[np.bool_],
    pts: NDArray[np.float64],
    net_pts: NDArray[np.float64],
    regions: NDArray[np.uint8],
    lengths: NDArray[np.float64],
    source: str,
    timings: dict[str, float],
) -> PairPrediction:
    """A :class:`PairPrediction` from network-frame regions ``(K, R, R)`` (uint8,
    probability x 255) and lengths ``(K,)`` (network pixels): the lengths raised to the
    straight line and, with ``source="region"``, replaced by those of real paths kept to
    the regions (see :meth:`NetworkPairPredictor.predict_pairs`); ``net_pts`` are ``pts`` in
    the network frame."""
    held = NetRegions(NetworkFrame.fit(occupancy.shape, regions.shape[-1]), regions)
    map_lengths = frame.lengths_to_map(at_least_straight(lengths, net_pts[:, 0], net_pts[:, 1]))
    from_region = np.zeros(len(pts), dtype=bool)
    if source == "region":  # all pairs at once: the goals they share are reused
        t4 = time.perf_counter()
        if occupancy.occupied.size <= FULL_RESOLUTION_PIXELS:
            radius = GOAL_RADIUS_PX / frame.scale
            geo = region_lengths(occupancy.occupied, held, pts, radius=max(radius, 1.0))
        else:
            geo = frame.lengths_to_map(region_lengths(net_occupied, regions, net_pts))
        from_region = np.isfinite(geo)
        map_lengths[from_region] = at_least_straight(geo, pts[:, 0], pts[:, 1])[from_region]
        timings["lengths"] = time.perf_counter() - t4
    return PairPrediction(
        lengths=map_lengths,
        regions=held,
        timings=timings,
        from_region=from_region if source == "region" else None,
    )
