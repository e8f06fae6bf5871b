"""Region repair: make a predicted promising region join its two goals.

A region-guided planner samples mostly inside the predicted region; when the thresholded
region misses a passage (a door, a gap the network closed), the goals are not joined and
the planner falls back to wider sampling.  :func:`connect_region` adds, only then, the
grid shortest path between the goals weighted by ``1 - p`` (through free pixels,
4-connected, so it prefers the network's own probable pixels:
:func:`sandreg.geometry.grid.shortest_cells`), dilated by ``width`` pixels, so the region
always joins its goals when the map does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sandreg._cpu import in_chunks
from sandreg.geometry.discs import GOAL_RADIUS_PX, disc_mask, disc_window
from sandreg.geometry.grid import (
    cells_at,
    components,
    draw_bands,
    grid_distances,
    masked_astar,
    pair_band_levels,
    shortest_cells,
)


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
    labels = components(mask)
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

    free = ~np.asarray(occupied, dtype=bool)
    a, b = _cell(free, start, radius), _cell(free, goal, radius)
    if a is None or b is None:
        return p, False
    cost = 0.05 + (1.0 - np.clip(p, 0.0, 1.0))  # (float32, as p)
    chain = shortest_cells(free, a, b, neighbours=4, cost=cost)
    if chain is None:
        return p, False
    band = np.zeros(free.shape, dtype=bool)
    band.flat[chain] = True
    if width > 0:  # (scipy dilates until nothing changes for iterations=0)
        band = ndimage.binary_dilation(band, iterations=width)
    band &= free
    out = p.copy()
    out[band] = np.maximum(out[band], floor)
    return out, True


class BandLevels:
    """Low levels at which score maps' bands join pairs of goals, on one map.

    For a score ``s`` over the map's pixels (e.g. ``f_i + f_j`` for two distance fields),
    the bands ``{s <= t}`` grow with ``t``; a joining level is a ``t`` at which the band
    plus the two goal discs joins the goals through free pixels, 4-connected: the check of
    :func:`region_joins`, so ``region_joins(occupied, s <= t, start, goal)`` holds for
    every ``t`` at or above it.  The exact search gives the least such ``t``.

    A score coarser than the map by a whole factor ``f`` (each value covers a block of
    ``f`` x ``f`` pixels, as a half-resolution network's) is searched first over the
    blocks that are wholly free: ``f * f`` times fewer cells, and a path of such blocks is
    a path of their pixels, so the level found there joins the band too.  Such a path
    starts at any whole block holding a pixel of the start's disc that the disc's free
    pixels join to the start (so a goal beside a wall needs no block of its own), and ends
    at such a block of the goal.  It is the least over those paths, so a passage narrower
    than a block can leave it higher than the least; where no such path exists, the
    pixels are searched.

    Levels are found to within ``step`` (rounded up, so the band at one still joins).
    Scores of ``2**20`` steps or more (500,000 px at the default step) count as +inf: no
    band passes them.

    Args:
        occupied: ``(H, W)`` bool grid.
        radius: the goal discs' radius (pixels).
        step: the levels' resolution (score units).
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
        self._blocks: dict[int, NDArray[np.bool_]] = {}
        self._ends: dict[tuple[float, float], _End] = {}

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
        if np.ndim(score) != 2:
            raise ValueError(
                f"score shape {np.shape(score)} does not tile the map's {self.occupied.shape}"
            )
        fields = np.stack([score, np.zeros_like(score)]).astype(np.float32)  # (s + 0 == s)
        points = np.array([start, goal], dtype=np.float64)
        one = np.zeros(1, np.intp)
        return float(self.pair_levels(fields, points, one, one + 1, exact=exact)[0])

    def pair_levels(
        self,
        fields: NDArray[np.float32],
        points: NDArray[np.float64],
        ia: NDArray[np.intp],
        ib: NDArray[np.intp],
        *,
        floors: NDArray[np.float64] | None = None,
        exact: bool = False,
    ) -> NDArray[np.float64]:
        """Joining levels (as :meth:`level`'s) for many pairs at once, on threads: for
        pair ``p``, of the score ``fields[ia[p]] + fields[ib[p]]`` (float32 sums, never
        built) from ``points[ia[p]]`` to ``points[ib[p]]``.

        ``fields`` ``(G, R, R)`` is one score per point of ``points`` ``(G, 2)``, tiling
        the map as :meth:`level`'s score does.  With ``floors``, a pair whose level is at
        most ``floors[p]`` gets -inf: the search stops at the first path it finds below
        the floor (most pairs of good fields) instead of ruling out each lower level."""
        h, w = self.occupied.shape
        fields = np.ascontiguousarray(fields, dtype=np.float32)
        ia = np.ascontiguousarray(ia, dtype=np.int64)
        ib = np.ascontiguousarray(ib, dtype=np.int64)
        sh = fields.shape[1:]
        factor = h // sh[0] if fields.ndim == 3 and sh[0] else 0
        if fields.ndim != 3 or factor < 1 or sh[0] * factor != h or sh[1] * factor != w:
            raise ValueError(f"score shape {fields.shape[1:]} does not tile the map's {(h, w)}")
        if len(points) != len(fields) or ia.shape != ib.shape or ia.ndim != 1:
            raise ValueError("need one field per point and as many ends as starts")
        if len(ia) and not (0 <= min(ia.min(), ib.min()) and max(ia.max(), ib.max()) < len(fields)):
            raise ValueError("pair ends must index the points")
        below = np.full(len(ia), -np.inf) if floors is None else np.asarray(floors, np.float64)
        if below.shape != ia.shape:
            raise ValueError(f"need one floor per pair, got {below.shape} for {ia.shape}")
        ends = [self._end(np.asarray(pt, np.float64)) for pt in points]
        out = np.full(len(ia), np.inf)
        todo = np.arange(len(ia))
        if factor > 1 and not exact:  # first over the whole blocks
            if factor not in self._blocks:
                self._blocks[factor] = _whole_blocks(self.free, factor)
            blocks = self._blocks[factor]
            self._search(
                blocks,
                fields,
                1,
                [e.on(blocks, factor) for e in ends],
                ia,
                ib,
                below,
                out,
                todo,
            )
            todo = todo[out[todo] == np.inf]
        if len(todo):  # the pixels
            self._search(
                self.free,
                fields,
                factor,
                [e.on(self.free, 1) for e in ends],
                ia,
                ib,
                below,
                out,
                todo,
            )
        return out

    def _end(self, point: NDArray[np.float64]) -> _End:
        key = (float(point[0]), float(point[1]))
        if key not in self._ends:
            self._ends[key] = _End(self.free, point, self.radius)
        return self._ends[key]

    def _search(
        self,
        free: NDArray[np.bool_],
        fields: NDArray[np.float32],
        factor: int,
        ends: list[_Cells],
        ia: NDArray[np.int64],
        ib: NDArray[np.int64],
        floors: NDArray[np.float64],
        out: NDArray[np.float64],
        which: NDArray[np.intp],
    ) -> None:
        """``out[p]`` for the pairs ``which`` over the cells ``free`` (each value of a field
        covering ``factor`` x ``factor`` of them), the goals' ``ends`` given on those cells
        (:meth:`_End.on`): on threads, a scratch each."""
        targets = np.zeros((len(ends), *free.shape), dtype=bool)
        for g, e in enumerate(ends):
            targets[g, e.rows, e.cols] = e.targets
        thr_ptr, thr = _flat_lists([e.through for e in ends])
        src_ptr, src = _flat_lists([e.sources for e in ends])
        aims = np.array([e.aim for e in ends], dtype=np.int64)
        which = np.ascontiguousarray(which, dtype=np.int64)

        def run(lo: int, hi: int) -> None:
            mark = np.zeros(free.size, dtype=np.int8)
            work = np.empty((3, free.size), dtype=np.int64)
            pair_band_levels(
                free,
                fields,
                factor,
                ia,
                ib,
                thr_ptr,
                thr,
                targets,
                src_ptr,
                src,
                aims,
                self.step,
                floors,
                out,
                which,
                lo,
                hi,
                mark,
                work,
            )

        in_chunks(run, len(which))


class _End:
    """A goal as the band search sees it, in a window of the map around its disc: its free
    pixel, its disc's free pixels (passed at any level), and the part of the disc those
    pixels join to it (reaching one is reaching the goal)."""

    def __init__(self, free: NDArray[np.bool_], point: NDArray[np.float64], radius: float) -> None:
        self.width = free.shape[1]
        self.cell = _cell(free, point, radius)
        rows, cols, disc = disc_window(free.shape, point, radius)
        bounds = [rows.start, rows.stop, cols.start, cols.stop] if disc.size else []
        if self.cell is not None:  # (the window holds the goal's pixel too)
            r, c = divmod(self.cell, self.width)
            bounds = [r, r + 1, c, c + 1] if not bounds else bounds
            bounds = [
                min(bounds[0], r),
                max(bounds[1], r + 1),
                min(bounds[2], c),
                max(bounds[3], c + 1),
            ]
        r0, r1, c0, c1 = bounds or [0, 0, 0, 0]
        self.rows, self.cols = slice(r0, r1), slice(c0, c1)
        self.disc = np.zeros((r1 - r0, c1 - c0), dtype=bool)
        if disc.size:
            self.disc[rows.start - r0 : rows.stop - r0, cols.start - c0 : cols.stop - c0] = disc
        self.disc &= free[self.rows, self.cols]
        self.near = np.zeros_like(self.disc)
        if self.cell is not None:  # the goal's pixel's 4-connected component in its disc
            mask = self.disc.copy()
            r, c = self.cell // self.width - r0, self.cell % self.width - c0
            mask[r, c] = True
            labels = components(mask)
            self.near = labels == labels[r, c]
        self._on: dict[int, _Cells] = {}

    def on(self, grid: NDArray[np.bool_], factor: int) -> _Cells:
        """The end on ``grid``, the map's free pixels (``factor`` 1) or its whole blocks of
        ``factor`` x ``factor`` pixels: the free cells wholly in the disc (``through``), the
        cells holding a pixel of :attr:`near` (``targets``, and as flat indices of the
        grid, ``sources``; on the pixels, the goal's pixel alone), and the goal's cell."""
        if factor not in self._on:
            f, w = factor, self.width
            r0, c0 = self.rows.start // f, self.cols.start // f
            r1, c1 = -(-self.rows.stop // f), -(-self.cols.stop // f)
            pad = np.zeros(((r1 - r0) * f, (c1 - c0) * f), dtype=bool)
            dr, dc = self.rows.start - r0 * f, self.cols.start - c0 * f
            shape = self.disc.shape
            pad[dr : dr + shape[0], dc : dc + shape[1]] = self.disc
            tr, tc = np.nonzero(_whole_blocks(pad, f))
            through = ((tr + r0) * grid.shape[1] + tc + c0).astype(np.int64)
            pad[:] = False
            pad[dr : dr + shape[0], dc : dc + shape[1]] = self.near
            targets = _any_blocks(pad, f) & grid[r0:r1, c0:c1]
            aim = 0
            sources = np.zeros(0, np.int64)
            if self.cell is not None:
                aim = (self.cell // w // f) * grid.shape[1] + (self.cell % w) // f
                if f == 1:
                    sources = np.array([self.cell], np.int64)
                else:
                    tr, tc = np.nonzero(targets)
                    sources = ((tr + r0) * grid.shape[1] + tc + c0).astype(np.int64)
            self._on[factor] = _Cells(slice(r0, r1), slice(c0, c1), through, targets, sources, aim)
        return self._on[factor]


@dataclass(frozen=True)
class _Cells:
    """:meth:`_End.on`'s answer: the window ``rows, cols`` of the grid and, there, the
    ``targets`` cells; the ``through`` cells, the ``sources`` and the ``aim`` as flat
    indices of the whole grid."""

    rows: slice
    cols: slice
    through: NDArray[np.int64]
    targets: NDArray[np.bool_]
    sources: NDArray[np.int64]
    aim: int


def band_masks(
    fields: NDArray[np.float32],
    ia: NDArray[np.intp],
    ib: NDArray[np.intp],
    levels: NDArray[np.float64],
) -> NDArray[np.uint8]:
    """``(K, R, R)`` uint8 bands, 255 where ``fields[ia[p]] + fields[ib[p]]`` (float32
    sums) is at most ``levels[p]`` and 0 elsewhere, on threads."""
    fields = np.ascontiguousarray(fields, dtype=np.float32)
    ia = np.ascontiguousarray(ia, dtype=np.int64)
    ib = np.ascontiguousarray(ib, dtype=np.int64)
    levels = np.ascontiguousarray(levels, dtype=np.float64)
    out = np.empty((len(ia), *fields.shape[1:]), dtype=np.uint8)
    in_chunks(lambda lo, hi: draw_bands(fields, ia, ib, levels, out, lo, hi), len(ia))
    return out


def _flat_lists(lists: list[NDArray[np.int64]]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """``(ptr, flat)``: list ``g`` is ``flat[ptr[g]:ptr[g + 1]]``."""
    ptr = np.zeros(len(lists) + 1, dtype=np.int64)
    ptr[1:] = np.cumsum([len(x) for x in lists])
    flat = np.concatenate(lists).astype(np.int64) if lists else np.zeros(0, np.int64)
    return ptr, flat


def _any_blocks(mask: NDArray[np.bool_], factor: int) -> NDArray[np.bool_]:
    """The blocks of ``factor`` x ``factor`` pixels holding a pixel of ``mask``."""
    h, w = mask.shape
    blocks = np.zeros((h // factor, w // factor), dtype=bool)
    for dr in range(factor):
        for dc in range(factor):
            blocks |= mask[dr::factor, dc::factor]
    return blocks


def _whole_blocks(mask: NDArray[np.bool_], factor: int) -> NDArray[np.bool_]:
    """The blocks of ``factor`` x ``factor`` pixels wholly inside ``mask``."""
    h, w = mask.shape
    blocks = np.ones((h // factor, w // factor), dtype=bool)
    for dr in range(factor):
        for dc in range(factor):
            blocks &= mask[dr::factor, dc::factor]
    return blocks


REGION_PENALTY = 4.0
"""Cost factor of a step outside the region in :func:`region_path` (chosen against 3, 8
and 30 in docs/experiments/2026-12-14-region-lengths-ablation.md)."""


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
        from sandreg.geometry.paths import cells_path, shorten_path
        from sandreg.geometry.segments import point_free

        occ = self.occupied
        if np.shape(inside) != occ.shape:
            raise ValueError(f"region shape {np.shape(inside)} differs from the map's {occ.shape}")
        w = occ.shape[1]
        s, g = np.asarray(start, np.float64), np.asarray(goal, np.float64)
        cells = []
        for p in (s, g):
            at = cells_at(self.free, p)
            if not at or not point_free(occ, p):  # (a point on a pinch is not free)
                return None
            cells.append(at[0])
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
