"""How a learned planner turns a network's prediction into the lengths it orders the goals on.

A :class:`LengthStrategy` takes the map, the goal pairs and a
:class:`~sandreg.prediction.PairPrediction` and returns :class:`PairLengths`: a length per
pair and, where it found one, the real path it measured.  The planner keeps those paths:
a leg of the tour whose pair has one starts from it (:mod:`sandreg.planners.sreg`), so no
leg is searched twice.

* ``region`` (:class:`RegionLengths`, S&Reg's default): the length of a real path that keeps
  to the pair's predicted region: the network decides *which way* round the obstacles the
  path goes, exact geometry measures it (:func:`region_lengths`).  A real path's length is
  never below the exact one; when the region holds the shortest path it is usually equal
  to it or just above, though in a wide region the grid search can pass a small obstacle on
  its other side, which the shortening cannot undo (docs/MODEL.md, Lengths from the
  regions).  Maps of at most :data:`FULL_RESOLUTION_PIXELS` pixels are measured on their
  own grid (the paths are kept); larger ones in the network frame (where gaps narrower than
  about ``1 / scale + 1`` map pixels are closed, so lengths through them come out long; no
  paths are kept).  A pair whose region the map does not join keeps the network's length.
* ``regression`` (:class:`NetworkLengths`): the network's own lengths (S&Reg's regression
  head, as in the paper; a field network's readings).

Every length is at least its pair's straight-line distance.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from sandreg._cpu import in_chunks
from sandreg.geometry.discs import GOAL_RADIUS_PX, disc_window
from sandreg.geometry.regions import RegionPaths
from sandreg.geometry.segments import path_length
from sandreg.maps.netframe import NetworkFrame
from sandreg.maps.occupancy import OccupancyMap
from sandreg.prediction import PairPrediction, RegionStack
from sandreg.registry import Registry

REGION_THRESHOLD = 0.5
"""Region probability from which a pixel belongs to the region a length's path keeps to."""

FULL_RESOLUTION_PIXELS = 512 * 512
"""Maps of at most this many pixels have their region lengths measured on their own grid;
larger ones in the network frame."""


@dataclass(frozen=True)
class PairLengths:
    """The lengths a planner orders the goals on, pair by pair.

    Attributes:
        lengths: ``(K,)`` map pixels, each at least the straight-line distance.
        paths: pair index -> the real path ``(N, 2)`` (map pixels, from the pair's first
            point to its second) whose length it is, where the strategy measured one on
            the map's own grid.
        measured: ``(K,)`` True where the length is a real path's (not the network's).
        seconds: time spent.
    """

    lengths: NDArray[np.float64]
    paths: dict[int, NDArray[np.float64]] = field(default_factory=dict)
    measured: NDArray[np.bool_] | None = None
    seconds: float = 0.0


class LengthStrategy(Protocol):
    """Lengths for the pairs of a prediction (module docstring)."""

    name: str

    def lengths(
        self, occupancy: OccupancyMap, pairs: NDArray[np.float64], prediction: PairPrediction
    ) -> PairLengths: ...


def _at_least_straight(lengths: NDArray[np.floating], pairs: NDArray[np.float64]) -> NDArray:
    straight = np.hypot(*(pairs[:, 1] - pairs[:, 0]).T)
    return np.maximum(np.asarray(lengths, dtype=np.float64), straight)


class NetworkLengths:
    """The network's own lengths (its regression head, or a field network's readings)."""

    name = "regression"

    def lengths(
        self, occupancy: OccupancyMap, pairs: NDArray[np.float64], prediction: PairPrediction
    ) -> PairLengths:
        return PairLengths(_at_least_straight(prediction.lengths, pairs))


class RegionLengths:
    """The length of a real path kept to each pair's region (module docstring).

    Args:
        threshold: region probability from which a pixel is in the region.
    """

    name = "region"

    def __init__(self, threshold: float = REGION_THRESHOLD) -> None:
        self.threshold = float(threshold)

    def lengths(
        self, occupancy: OccupancyMap, pairs: NDArray[np.float64], prediction: PairPrediction
    ) -> PairLengths:
        t0 = time.perf_counter()
        out = np.asarray(prediction.lengths, dtype=np.float64).copy()
        frame = prediction.frame or NetworkFrame.fit(occupancy.shape, 256)
        paths: dict[int, NDArray[np.float64]] = {}
        if occupancy.occupied.size <= FULL_RESOLUTION_PIXELS:
            radius = max(GOAL_RADIUS_PX / frame.scale, 1.0)
            geo, paths = region_paths(
                occupancy.occupied, prediction.regions, pairs, threshold=self.threshold,
                radius=radius,
            )  # fmt: skip
        else:
            net_regions = getattr(prediction.regions, "probs_u8", prediction.regions)
            net_occ = frame.occupancy_to_net(occupancy.occupied)
            net_geo, _ = region_paths(
                net_occ, net_regions, frame.points_to_net(pairs), threshold=self.threshold
            )
            geo = frame.lengths_to_map(net_geo)
        measured = np.isfinite(geo)
        out[measured] = geo[measured]
        lengths = _at_least_straight(out, pairs)
        return PairLengths(lengths, paths, measured, time.perf_counter() - t0)


def region_paths(
    occupied: NDArray[np.bool_],
    regions: RegionStack | Sequence[NDArray[np.generic]] | NDArray[np.generic],
    pts: NDArray[np.float64],
    *,
    threshold: float = REGION_THRESHOLD,
    radius: float = GOAL_RADIUS_PX,
) -> tuple[NDArray[np.float64], dict[int, NDArray[np.float64]]]:
    """For each pair, a real path that keeps to its region, and its length; NaN (and no path)
    where the map does not join the pair (or an end point is not free).

    Args:
        occupied: ``(H, W)`` the map to measure on.
        regions: ``K`` region probabilities, each ``(H, W)``, or ``(R, R)`` with ``R``
            dividing a square map's side (enlarged by nearest neighbour); uint8 means
            probability times 255.
        pts: ``(K, 2, 2)`` the pairs, in ``occupied``'s pixels.
        threshold: region probability from which a pixel is in the region.
        radius: the goal discs added to each region (pixels of ``occupied``).

    Returns:
        ``(lengths (K,), paths)``: ``paths[k]`` from ``pts[k, 0]`` to ``pts[k, 1]``.

    The path is :class:`sandreg.geometry.regions.RegionPaths`'s: A* that keeps to the region
    plus the two goal discs (leaving it only where it misses a passage), guided by the exact
    free-space grid distances to the pair's second goal, pulled taut against the map's
    obstacles.  The pairs are taken goal by goal, so each goal's distances are computed once
    and held only while its pairs are measured; a pair's path does not depend on the other
    pairs asked with it.  The goals' groups of pairs run on as many threads as the process
    has cores (the kernels release the GIL), each thread with its own search arrays: the
    results are the same, bit for bit, as one thread's.
    """
    occ = np.asarray(occupied, dtype=bool)
    pts = np.asarray(pts, dtype=np.float64)
    out = np.full(len(pts), np.nan)
    found: dict[int, NDArray[np.float64]] = {}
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
            path = search.path(region_mask(occ, regions[k], a, b, threshold, radius), a, b,
                               exact_heuristic=True)  # fmt: skip
            if path is not None:
                out[k] = path_length(path)
                found[int(k)] = path

    in_chunks(run, len(firsts), per_thread=8, min_per_thread=1)  # a goal's group: ms each
    return out, found


def region_mask(
    occ: NDArray[np.bool_],
    region: NDArray[np.generic],
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    threshold: float = REGION_THRESHOLD,
    radius: float = GOAL_RADIUS_PX,
) -> NDArray[np.bool_]:
    """The pixels of ``region`` at or above ``threshold`` (on ``occ``'s grid: a square
    region whose side divides the map's is enlarged by nearest neighbour), plus the two
    goal discs of ``radius``."""
    p = np.asarray(region)
    mask = p >= (threshold * 255.0 if p.dtype == np.uint8 else threshold)
    if mask.shape != occ.shape:
        f = occ.shape[0] // mask.shape[0]
        if mask.shape[0] != mask.shape[1] or occ.shape != (f * mask.shape[0],) * 2:
            raise ValueError(f"region shape {mask.shape} does not fit the map's {occ.shape}")
        mask = np.repeat(np.repeat(mask, f, axis=0), f, axis=1)
    for centre in (a, b):
        rs, cs, disc = disc_window(occ.shape, centre, radius)
        mask[rs, cs] |= disc
    return mask


def region_lengths(
    occupied: NDArray[np.bool_],
    regions: RegionStack | Sequence[NDArray[np.generic]] | NDArray[np.generic],
    pts: NDArray[np.float64],
    *,
    threshold: float = REGION_THRESHOLD,
    radius: float = GOAL_RADIUS_PX,
) -> NDArray[np.float64]:
    """The lengths of :func:`region_paths` alone."""
    return region_paths(occupied, regions, pts, threshold=threshold, radius=radius)[0]


LENGTHS: Registry[type] = Registry("length strategy")
LENGTHS.add("region", RegionLengths)
LENGTHS.add("regression", NetworkLengths)


def length_strategy(name: str) -> LengthStrategy:
    """A fresh strategy by name (``region``, ``regression``); ValueError naming the known."""
    if name not in LENGTHS:
        raise ValueError(f"lengths must be one of {', '.join(LENGTHS.names())}, got {name!r}")
    strategy: LengthStrategy = LENGTHS.get(name)()
    return strategy
