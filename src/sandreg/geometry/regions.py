"""Region repair: make a predicted promising region join its two goals.

A region-guided planner samples mostly inside the predicted region; when the thresholded
region misses a passage (a door, a gap the network closed), the goals are not joined and
the planner falls back to wider sampling.  :func:`connect_region` adds, only then, the
grid shortest path between the goals weighted by ``1 - p`` (through free pixels,
4-connected, so it prefers the network's own probable pixels), dilated by ``width`` pixels,
so the region always joins its goals when the map does.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from sandreg._kernels import kernels
from sandreg.data.sample import GOAL_RADIUS_PX, disc_mask


def _cell(free: NDArray[np.bool_], point: NDArray[np.float64], radius: float) -> int | None:
    """A free pixel (flat index) at the point, or the nearest one inside its goal disc."""
    h, w = free.shape
    c, r = min(max(int(point[0]), 0), w - 1), min(max(int(point[1]), 0), h - 1)
    if free[r, c]:
        return r * w + c
    rows, cols = np.nonzero(disc_mask(free.shape, point, max(radius, 1.5)) & free)
    if not len(rows):
        return None
    k = int(np.argmin((rows + 0.5 - point[1]) ** 2 + (cols + 0.5 - point[0]) ** 2))
    return int(rows[k] * w + cols[k])


def region_joins(
    occupied: NDArray[np.bool_],
    region: NDArray[np.bool_],
    start: NDArray[np.float64],
    goal: NDArray[np.float64],
    radius: float = GOAL_RADIUS_PX,
) -> bool:
    """Whether the region plus the two goal discs joins the goals through free pixels
    (4-connected)."""
    mask = (
        region | disc_mask(occupied.shape, start, radius) | disc_mask(occupied.shape, goal, radius)
    )
    mask &= ~occupied
    labels = kernels().free_components(np.ascontiguousarray(~mask))
    a, b = _cell(mask, start, radius), _cell(mask, goal, radius)
    if a is None or b is None:
        return False
    la, lb = labels.flat[a], labels.flat[b]
    return bool(la >= 0 and la == lb)


def connect_region(
    occupied: NDArray[np.bool_],
    prob: NDArray[np.floating],
    start: NDArray[np.float64],
    goal: NDArray[np.float64],
    *,
    threshold: float = 0.5,
    radius: float = GOAL_RADIUS_PX,
    width: int = 1,
    floor: float = 0.9,
) -> tuple[NDArray[np.float32], bool]:
    """``(region, repaired)``: the region as given when it joins its goals, else with a
    corridor of probability ``floor`` along the ``1 - p`` weighted grid shortest path.

    The region is left as it is (``repaired`` False) also when no free grid path exists.
    """
    p = np.asarray(prob, dtype=np.float32)
    if region_joins(occupied, p > threshold, start, goal, radius):
        return p, False
    from scipy import ndimage
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    free = ~np.asarray(occupied, dtype=bool)
    h, w = free.shape
    a, b = _cell(free, start, radius), _cell(free, goal, radius)
    if a is None or b is None:
        return p, False
    cost = 0.05 + (1.0 - np.clip(p, 0.0, 1.0)).ravel()
    idx = np.arange(h * w).reshape(h, w)
    right = free[:, :-1] & free[:, 1:]
    down = free[:-1, :] & free[1:, :]
    src = np.concatenate([idx[:, :-1][right], idx[:-1, :][down]])
    dst = np.concatenate([idx[:, 1:][right], idx[1:, :][down]])
    weights = 0.5 * (cost[src] + cost[dst])
    graph = coo_matrix((weights, (src, dst)), shape=(h * w, h * w)).tocsr()
    dist, pred = dijkstra(graph, directed=False, indices=a, return_predecessors=True)
    if not np.isfinite(dist[b]):
        return p, False
    corridor = np.zeros(h * w, dtype=bool)
    node = b
    while node >= 0:
        corridor[node] = True
        node = int(pred[node]) if node != a else -1
    band = corridor.reshape(h, w)
    if width > 0:  # (scipy dilates until nothing changes for iterations=0)
        band = ndimage.binary_dilation(band, iterations=width)
    band &= free
    out = p.copy()
    out[band] = np.maximum(out[band], floor)
    return out, True


class BandLevels:
    """A low level at which a score map's band joins two goals, on one map.

    For a score ``s`` over the map's pixels (e.g. ``f_i + f_j`` for two distance fields),
    the bands ``{s <= t}`` grow with ``t``; :meth:`level` finds a ``t`` at which the band
    plus the two goal discs joins the goals through free pixels, 4-connected: the check of
    :func:`region_joins`, so ``region_joins(occupied, s <= t, start, goal)`` holds for
    every ``t >= level``.  With ``exact`` it is the least such ``t``.

    A score coarser than the map by a whole factor ``f`` (each value covers a block of
    ``f`` x ``f`` pixels, as a half-resolution network's) is searched first over the
    blocks that are wholly free: ``f * f`` times fewer cells, and a path of such
    blocks is a path of their pixels, so the level found there joins the band too.  It is
    the least over paths of whole blocks, so a passage narrower than a block can leave it
    higher than the least; where no path of whole blocks exists, the pixels are searched.

    The level is found to within ``step`` (rounded up, so the band at it still joins).

    Args:
        occupied: ``(H, W)`` bool grid.
        radius: the goal discs' radius (pixels).
        step: the level's resolution (score units).
    """

    def __init__(
        self, occupied: NDArray[np.bool_], *, radius: float = GOAL_RADIUS_PX, step: float = 0.5
    ) -> None:
        if not (step > 0 and math.isfinite(step)):
            raise ValueError(f"step must be a finite number > 0, got {step}")
        self.step = float(step)
        self.occupied = np.ascontiguousarray(np.asarray(occupied, dtype=bool))
        self.free = ~self.occupied
        self.radius = float(radius)
        self._scratch: dict[int, tuple[NDArray[np.int8], NDArray[np.int64]]] = {}
        self._blocks: dict[int, NDArray[np.bool_]] = {}
        self._disc_cache: dict[tuple[float, float, int], NDArray[np.bool_]] = {}
        self._ends: dict[tuple[float, float], tuple[int | None, NDArray[np.bool_]]] = {}

    def _end(self, point: NDArray[np.float64]) -> tuple[int | None, NDArray[np.bool_]]:
        key = (float(point[0]), float(point[1]))
        if key not in self._ends:
            disc = disc_mask(self.occupied.shape, point, self.radius) & self.free
            self._ends[key] = (_cell(self.free, point, self.radius), disc)
        return self._ends[key]

    def _search(
        self,
        free: NDArray[np.bool_],
        score: NDArray[np.float32],
        factor: int,
        through: NDArray[np.bool_],
        a: int,
        b: int,
    ) -> float:
        from sandreg.geometry._gridjit import band_bottleneck

        if free.size not in self._scratch:
            self._scratch[free.size] = (
                np.zeros(free.size, dtype=np.int8),
                np.empty((3, free.size), dtype=np.int64),
            )
        mark, work = self._scratch[free.size]
        return float(band_bottleneck(free, score, factor, through, a, b, self.step, mark, work))

    def level(
        self,
        score: NDArray[np.floating],
        start: NDArray[np.float64],
        goal: NDArray[np.float64],
        *,
        exact: bool = False,
    ) -> float:
        """A joining level of ``score`` (the map's shape, or coarser by a whole factor),
        rounded up to a multiple of ``step`` (class docstring; ``exact``: the least);
        -inf when the goal discs alone join, inf when the map does not join the goals."""
        h, w = self.occupied.shape
        sh = np.shape(score)
        factor = h // sh[0] if len(sh) == 2 and sh[0] else 0
        if len(sh) != 2 or factor < 1 or sh[0] * factor != h or sh[1] * factor != w:
            raise ValueError(f"score shape {sh} does not tile the map's {self.occupied.shape}")
        a, disc_a = self._end(np.asarray(start, np.float64))
        b, disc_b = self._end(np.asarray(goal, np.float64))
        if a is None or b is None:
            return math.inf
        s32 = np.ascontiguousarray(score, dtype=np.float32)
        if factor > 1 and not exact:
            if factor not in self._blocks:
                self._blocks[factor] = _whole_blocks(self.free, factor)
            blocks = self._blocks[factor]
            ca = (a // w // factor) * sh[1] + (a % w) // factor
            cb = (b // w // factor) * sh[1] + (b % w) // factor
            if blocks.flat[ca] and blocks.flat[cb]:
                inside = self._disc_blocks(start, disc_a, factor) | self._disc_blocks(
                    goal, disc_b, factor
                )
                found = self._search(blocks, s32, 1, inside, ca, cb)
                if found < math.inf:
                    return found
        return self._search(self.free, s32, factor, disc_a | disc_b, a, b)

    def _disc_blocks(
        self, point: NDArray[np.float64], disc: NDArray[np.bool_], factor: int
    ) -> NDArray[np.bool_]:
        key = (float(point[0]), float(point[1]), factor)
        if key not in self._disc_cache:
            self._disc_cache[key] = _whole_blocks(disc, factor)
        return self._disc_cache[key]


def _whole_blocks(mask: NDArray[np.bool_], factor: int) -> NDArray[np.bool_]:
    """The blocks of ``factor`` x ``factor`` pixels wholly inside ``mask``."""
    h, w = mask.shape
    blocks = np.ones((h // factor, w // factor), dtype=bool)
    for dr in range(factor):
        for dc in range(factor):
            blocks &= mask[dr::factor, dc::factor]
    return blocks


REGION_PENALTY = 4.0
"""Cost factor of a step outside the region in :func:`region_path` (chosen in
docs/MODEL.md: 3, 8 and 30 gave the same lengths to 0.1% on 420 test pairs)."""


class RegionPaths:
    """:func:`region_path` for many regions on one map, reusing the search's buffers.

    Args:
        occupied: ``(H, W)`` bool grid.
        penalty: cost factor of a step outside the region (>= 1).

    :meth:`path` with ``exact_heuristic=True`` first computes the free-space grid distances
    to the goal (kept for the next call with the same goal pixel) and guides the A* by them
    instead of the octile distance: a path of the same cost (both heuristics are consistent;
    among equally cheap grid paths the heuristic picks one, so the shortened lengths can
    differ by a few percent), found after expanding little more than the path itself
    instead of most of the region.  It pays when several pairs share a goal (a planner's M
    goals: M - 1 distance maps for M(M-1)/2 pairs).
    """

    def __init__(self, occupied: NDArray[np.bool_], *, penalty: float = REGION_PENALTY) -> None:
        if not (penalty >= 1.0 and math.isfinite(penalty)):
            raise ValueError(f"penalty must be a finite number >= 1, got {penalty}")
        self.occupied = np.ascontiguousarray(np.asarray(occupied, dtype=bool))
        self.free = ~self.occupied
        self.penalty = float(penalty)
        n = self.occupied.size
        self._g = np.full(n, np.inf)
        self._closed = np.zeros(n, dtype=bool)
        self._parent = np.empty(n, dtype=np.int64)
        self._field_cell = -1  # the goal pixel of the distances held (one at a time)
        self._field = np.empty(0, dtype=np.float64)
        self._no_field = np.empty(0, dtype=np.float64)

    def path(
        self,
        inside: NDArray[np.bool_],
        start: NDArray[np.float64],
        goal: NDArray[np.float64],
        *,
        shorten: bool = True,
        exact_heuristic: bool = False,
    ) -> NDArray[np.float64] | None:
        """See :func:`region_path` (and the class's docstring for ``exact_heuristic``)."""
        from sandreg.geometry._gridjit import grid_distances, masked_astar
        from sandreg.geometry.paths import _free_cell, cells_path, shorten_path
        from sandreg.geometry.segments import point_free

        occ = self.occupied
        if np.shape(inside) != occ.shape:
            raise ValueError(f"region shape {np.shape(inside)} differs from the map's {occ.shape}")
        w = occ.shape[1]
        s, g = np.asarray(start, np.float64), np.asarray(goal, np.float64)
        cells = []
        for p in (s, g):
            c, r = _free_cell(occ, p)
            if r < 0 or not point_free(occ, p):  # (a point on a pinch is not free)
                return None
            cells.append(r * w + c)
        heuristic = self._no_field
        if exact_heuristic:
            if cells[1] != self._field_cell:
                self._field = grid_distances(self.free, cells[1])
                self._field_cell = cells[1]
            heuristic = self._field
        chain = masked_astar(
            self.free,
            np.ascontiguousarray(inside, dtype=bool),
            self.penalty,
            cells[0],
            cells[1],
            1.0 + 1e-6,  # breaks ties towards the goal (equal-cost pixels abound on a grid)
            self._g,
            self._closed,
            self._parent,
            heuristic,
        )
        if not len(chain):
            return None
        path = cells_path(chain, w, s, g)
        return shorten_path(occ, path) if shorten else path


def region_path(
    occupied: NDArray[np.bool_],
    inside: NDArray[np.bool_],
    start: NDArray[np.float64],
    goal: NDArray[np.float64],
    *,
    penalty: float = REGION_PENALTY,
    shorten: bool = True,
) -> NDArray[np.float64] | None:
    """A collision-free path from ``start`` to ``goal`` that keeps to ``inside`` where it can,
    or None when the map does not join them (or an end point is not free).

    A* over the centres of free pixels (8 neighbours, no corner cutting), a step outside
    ``inside`` costing ``penalty`` times its length: the path keeps to the region, and leaves
    it only where the region misses a passage (so it exists whenever the map joins the
    goals).  Then :func:`sandreg.geometry.paths.shorten_path` pulls it taut against the map's
    obstacles (not the region's edge).  Its length is therefore the length of a real path: at
    least the shortest path's; when the region holds the shortest path usually equal to it,
    though in a wide region the grid path can pass a small obstacle on the other side, which
    the shortening keeps.  Many regions on one map: :class:`RegionPaths`.
    """
    return RegionPaths(occupied, penalty=penalty).path(inside, start, goal, shorten=shorten)
