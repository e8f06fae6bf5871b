"""Path utilities: shortening a collision-free polyline, and a complete grid path.

:func:`shorten_path` turns a feasible but wandering path (an RRT's first solution) into a
short one that stays collision-free by the exact checker: a greedy *farthest visible*
shortcut, then rounds of densify-and-shortcut that slide the bends onto the obstacle corners
the path wraps around (local tightening).  It never leaves the path's homotopy class, so the
result is close to the shortest path *of that class*; a path that went around the wrong side
of an obstacle stays there.

:func:`grid_path` is a complete fallback: Dijkstra over the centres of free pixels with 8
neighbours (a diagonal move only where both pixels beside it are free), joined to the exact
end points.  Any two points of one free component are connected.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from sandreg.geometry._segjit import segment_free_fixed
from sandreg.geometry.segments import FIXED_SCALE, path_length, segment_free


def snap(points: ArrayLike) -> NDArray[np.float64]:
    """Round points to the fixed-point grid of the exact checks (1/65536 px)."""
    return np.round(np.asarray(points, dtype=np.float64) * FIXED_SCALE) / FIXED_SCALE


@njit(cache=True)
def _farthest_visible(occ: np.ndarray, fx: np.ndarray) -> np.ndarray:
    """Indices of a greedy shortcut of the fixed-point polyline ``fx`` (``(N, 2)`` int64).

    From each kept point, the next one is the farthest later point it sees.  Returns an empty
    array when some point sees no later point (the input itself was not free).
    """
    n = fx.shape[0]
    keep = np.empty(n, dtype=np.int64)
    keep[0] = 0
    k = 1
    i = 0
    while i < n - 1:
        nxt = -1
        for j in range(n - 1, i, -1):
            if segment_free_fixed(occ, fx[i, 0], fx[i, 1], fx[j, 0], fx[j, 1]):
                nxt = j
                break
        if nxt < 0:
            return np.empty(0, dtype=np.int64)
        keep[k] = nxt
        k += 1
        i = nxt
    return keep[:k]


def _shortcut(occ: NDArray[np.bool_], pts: NDArray[np.float64]) -> NDArray[np.float64] | None:
    fx = np.rint(pts * FIXED_SCALE).astype(np.int64)
    idx = _farthest_visible(occ, fx)
    return pts[idx] if len(idx) else None


def densify(path: ArrayLike, spacing: float) -> NDArray[np.float64]:
    """Insert points along each segment so that none is longer than ``spacing``."""
    pts = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    if len(pts) < 2:
        return pts.copy()
    out = [pts[:1]]
    for a, b in itertools.pairwise(pts):
        n = max(1, math.ceil(float(np.hypot(*(b - a))) / spacing))
        t = np.arange(1, n)[:, None] / n
        out.append(a + t * (b - a))
        out.append(b[None])  # the vertex itself, exactly
    return np.vstack(out)


def shorten_path(
    occupied: NDArray[np.bool_],
    path: ArrayLike,
    *,
    spacing: float = 2.0,
    min_spacing: float = 1.0,
    rounds: int = 24,
) -> NDArray[np.float64]:
    """A shorter collision-free path with the same end points (see the module docstring).

    Args:
        occupied: ``(H, W)`` bool grid.
        path: ``(N, 2)`` a collision-free polyline.
        spacing: first densify spacing of the tightening rounds (pixels); halved whenever
            neither direction improves, down to ``min_spacing``: the bends end within
            about that distance of the corners they wrap.
        min_spacing: the finest spacing.
        rounds: at most this many densify-and-shortcut rounds.

    Returns:
        ``(K, 2)`` with ``path[0]`` and ``path[-1]`` kept exactly; never longer than ``path``.
    """
    occ = np.ascontiguousarray(np.asarray(occupied, dtype=bool))
    pts = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    if len(pts) <= 2:
        return pts.copy()
    best = pts
    cut = _shortcut(occ, pts)
    if cut is not None and path_length(cut) <= path_length(best):
        best = cut
    stalled = 0
    step = spacing
    for k in range(rounds):
        # alternate directions: a bend left past a corner by the forward pass is pulled
        # back onto the corner by the backward pass (a one-way greedy stalls there)
        dense = densify(best if k % 2 == 0 else best[::-1], step)
        dense[1:-1] = snap(dense[1:-1])
        cut = _shortcut(occ, dense)
        if cut is not None and k % 2 == 1:
            cut = cut[::-1]
        if cut is None or path_length(cut) >= path_length(best) - 1e-9:
            stalled += 1
            if stalled == 2:  # neither direction improves: look closer, or stop
                if step <= min_spacing:
                    break
                step, stalled = max(min_spacing, step / 2), 0
            continue
        stalled = 0
        best = cut
    return _snap_bends(occ, best)


def _snap_bends(occ: NDArray[np.bool_], pts: NDArray[np.float64]) -> NDArray[np.float64]:
    """Move each bend onto a nearby grid point (obstacle corners are grid points) where that
    is shorter and stays free, then drop bends that became unnecessary."""
    pts = pts.copy()
    offsets = np.array([(dx, dy) for dx in range(-1, 3) for dy in range(-1, 3)], dtype=float)
    for _ in range(2):
        moved = False
        for i in range(1, len(pts) - 1):
            u, v, w = pts[i - 1], pts[i], pts[i + 1]
            cand = np.floor(v) + offsets
            cand = cand[np.hypot(*(cand - v).T) <= 1.5]
            gain = (np.hypot(*(v - u)) + np.hypot(*(w - v))) - (
                np.hypot(*(cand - u).T) + np.hypot(*(w - cand).T)
            )
            for k in np.argsort(-gain):
                if gain[k] <= 1e-9:
                    break
                c = cand[k]
                if segment_free(occ, u, c) and segment_free(occ, c, w):
                    pts[i] = c
                    moved = True
                    break
        if not moved:
            break
        cut = _shortcut(occ, pts)
        if cut is not None:
            pts = cut
    return pts


def grid_path(
    occupied: NDArray[np.bool_], start: ArrayLike, goal: ArrayLike
) -> NDArray[np.float64] | None:
    """A collision-free path through free pixel centres, or None when there is none.

    ``start`` and ``goal`` must be free points; the path leaves each through the centre of
    a free pixel it lies in (a segment inside one pixel is free).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    occ = np.asarray(occupied, dtype=bool)
    h, w = occ.shape
    s = np.asarray(start, dtype=np.float64)
    g = np.asarray(goal, dtype=np.float64)
    cells = []
    for p in (s, g):
        c, r = _free_cell(occ, p)
        if r < 0:
            return None
        cells.append(r * w + c)
    free = ~occ
    idx = np.arange(h * w).reshape(h, w)
    rows, cols, lens = [], [], []
    moves = ((0, 1, 1.0), (1, 0, 1.0), (1, 1, math.sqrt(2.0)), (1, -1, math.sqrt(2.0)))
    for dr, dc, d in moves:
        r0, r1 = 0, h - dr
        c0, c1 = max(0, -dc), w - max(0, dc)
        a = free[r0:r1, c0:c1] & free[r0 + dr : r1 + dr, c0 + dc : c1 + dc]
        if dr and dc:  # a diagonal move needs both pixels beside it free (no corner cutting)
            a &= free[r0 + dr : r1 + dr, c0:c1] & free[r0:r1, c0 + dc : c1 + dc]
        u = idx[r0:r1, c0:c1][a]
        v = idx[r0 + dr : r1 + dr, c0 + dc : c1 + dc][a]
        rows += [u, v]
        cols += [v, u]
        lens.append(np.full(2 * len(u), d))
    graph = coo_matrix(
        (np.concatenate(lens), (np.concatenate(rows), np.concatenate(cols))), shape=(h * w,) * 2
    ).tocsr()
    dist, pred = dijkstra(graph, indices=cells[0], return_predecessors=True)
    if not np.isfinite(dist[cells[1]]):
        return None
    chain = [cells[1]]
    while chain[-1] != cells[0]:
        chain.append(int(pred[chain[-1]]))
    chain.reverse()
    rc = np.array(chain)
    centres = np.stack([rc % w + 0.5, rc // w + 0.5], axis=1)
    if len(centres) > 2:  # keep only the centres where the move direction changes
        step = np.diff(centres, axis=0)
        turn = np.any(step[1:] != step[:-1], axis=1)
        centres = np.vstack([centres[:1], centres[1:-1][turn], centres[-1:]])
    return np.vstack([s, centres, g])


def _free_cell(occ: NDArray[np.bool_], p: NDArray[np.float64]) -> tuple[int, int]:
    """A free pixel ``(col, row)`` containing point ``p`` (on an edge: any adjacent free one)."""
    h, w = occ.shape
    x, y = float(p[0]), float(p[1])
    cols = {math.floor(x)} | ({int(x) - 1} if x == int(x) else set())
    rows = {math.floor(y)} | ({int(y) - 1} if y == int(y) else set())
    for r in sorted(rows):
        for c in sorted(cols):
            if 0 <= r < h and 0 <= c < w and not occ[r, c]:
                return c, r
    return -1, -1
