"""Path utilities: shortening a collision-free polyline, and a complete grid path.

:func:`shorten_path` turns a feasible but wandering path (an RRT's first solution) into a
short one that stays collision-free by the exact checker: a greedy *farthest visible*
shortcut, then rounds of densify-and-shortcut that slide the bends onto the obstacle corners
the path wraps around (local tightening), all in one numba kernel.  It never leaves the
path's homotopy class, so the result is close to the shortest path *of that class*; a path
that went around the wrong side of an obstacle stays there.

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
from sandreg.geometry.segments import FIXED_SCALE


def snap(points: ArrayLike) -> NDArray[np.float64]:
    """Round points to the fixed-point grid of the exact checks (1/65536 px)."""
    return np.round(np.asarray(points, dtype=np.float64) * FIXED_SCALE) / FIXED_SCALE


SHORTCUT_WINDOW = 256
"""How many later points of the polyline a point tries to see in one shortcut pass."""


@njit(cache=True)
def _farthest_visible(occ: np.ndarray, fx: np.ndarray) -> np.ndarray:
    """Indices of a greedy shortcut of the fixed-point polyline ``fx`` (``(N, 2)`` int64).

    From each kept point, the next one is the farthest point it sees among the next
    ``SHORTCUT_WINDOW`` (all of them on short paths; the window keeps a long path's pass
    linear in its length instead of quadratic, and the later rounds go on straightening).
    Returns an empty array when some point sees no later point (the input was not free).
    """
    n = fx.shape[0]
    keep = np.empty(n, dtype=np.int64)
    keep[0] = 0
    k = 1
    i = 0
    while i < n - 1:
        nxt = -1
        for j in range(min(n - 1, i + SHORTCUT_WINDOW), i, -1):
            if segment_free_fixed(occ, fx[i, 0], fx[i, 1], fx[j, 0], fx[j, 1]):
                nxt = j
                break
        if nxt < 0:
            return np.empty(0, dtype=np.int64)
        keep[k] = nxt
        k += 1
        i = nxt
    return keep[:k]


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
    pts = np.ascontiguousarray(np.asarray(path, dtype=np.float64).reshape(-1, 2))
    if len(pts) <= 2:
        return pts.copy()
    if not np.all(np.isfinite(pts)):
        raise ValueError("path points must be finite numbers")
    return _shorten(occ, pts, float(spacing), float(min_spacing), int(rounds))


@njit(cache=True)
def _length(pts: np.ndarray) -> float:
    total = 0.0
    for i in range(pts.shape[0] - 1):
        total += math.hypot(pts[i + 1, 0] - pts[i, 0], pts[i + 1, 1] - pts[i, 1])
    return total


@njit(cache=True)
def _fixed(pts: np.ndarray) -> np.ndarray:
    return np.rint(pts * FIXED_SCALE).astype(np.int64)


@njit(cache=True)
def _cut(occ: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """The greedy farthest-visible shortcut of ``pts``; empty when some point sees nothing
    later (the polyline was not free)."""
    idx = _farthest_visible(occ, _fixed(pts))
    out = np.empty((idx.shape[0], 2))
    for k in range(idx.shape[0]):
        out[k] = pts[idx[k]]
    return out


@njit(cache=True)
def _densify_snapped(pts: np.ndarray, spacing: float) -> np.ndarray:
    """:func:`densify`, then the inserted points rounded to the fixed-point grid."""
    n_out = 1
    for i in range(pts.shape[0] - 1):
        d = math.hypot(pts[i + 1, 0] - pts[i, 0], pts[i + 1, 1] - pts[i, 1])
        n_out += max(1, math.ceil(d / spacing))
    out = np.empty((n_out, 2))
    out[0] = pts[0]
    k = 1
    for i in range(pts.shape[0] - 1):
        ax, ay, bx, by = pts[i, 0], pts[i, 1], pts[i + 1, 0], pts[i + 1, 1]
        n = max(1, math.ceil(math.hypot(bx - ax, by - ay) / spacing))
        for j in range(1, n):
            t = j / n
            out[k, 0], out[k, 1] = ax + t * (bx - ax), ay + t * (by - ay)
            k += 1
        out[k, 0], out[k, 1] = bx, by
        k += 1
    for i in range(1, n_out - 1):  # every point but the two ends
        out[i, 0] = np.rint(out[i, 0] * FIXED_SCALE) / FIXED_SCALE
        out[i, 1] = np.rint(out[i, 1] * FIXED_SCALE) / FIXED_SCALE
    return out


@njit(cache=True)
def _seg_free(occ: np.ndarray, ax: float, ay: float, bx: float, by: float) -> bool:
    return segment_free_fixed(
        occ,
        np.int64(np.rint(ax * FIXED_SCALE)),
        np.int64(np.rint(ay * FIXED_SCALE)),
        np.int64(np.rint(bx * FIXED_SCALE)),
        np.int64(np.rint(by * FIXED_SCALE)),
    )


@njit(cache=True)
def _snap_bends(occ: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Move each bend onto a nearby grid point (obstacle corners are grid points) where that
    is shorter and stays free, then drop bends that became unnecessary."""
    pts = path.copy()
    cand = np.empty((16, 2))
    gain = np.empty(16)
    for _ in range(2):
        moved = False
        for i in range(1, pts.shape[0] - 1):
            ux, uy = pts[i - 1, 0], pts[i - 1, 1]
            vx, vy = pts[i, 0], pts[i, 1]
            wx, wy = pts[i + 1, 0], pts[i + 1, 1]
            here = math.hypot(vx - ux, vy - uy) + math.hypot(wx - vx, wy - vy)
            m = 0
            for dx in range(-1, 3):
                for dy in range(-1, 3):
                    cx, cy = math.floor(vx) + dx, math.floor(vy) + dy
                    if math.hypot(cx - vx, cy - vy) <= 1.5:
                        cand[m, 0], cand[m, 1] = cx, cy
                        gain[m] = here - (
                            math.hypot(cx - ux, cy - uy) + math.hypot(wx - cx, wy - cy)
                        )
                        m += 1
            order = np.argsort(-gain[:m], kind="mergesort")
            for k in order:
                if gain[k] <= 1e-9:
                    break
                cx, cy = cand[k, 0], cand[k, 1]
                if _seg_free(occ, ux, uy, cx, cy) and _seg_free(occ, cx, cy, wx, wy):
                    pts[i, 0], pts[i, 1] = cx, cy
                    moved = True
                    break
        if not moved:
            break
        cut = _cut(occ, pts)
        if cut.shape[0] > 0:
            pts = cut
    return pts


@njit(cache=True, nogil=True)
def _shorten(
    occ: np.ndarray, pts: np.ndarray, spacing: float, min_spacing: float, rounds: int
) -> np.ndarray:
    best = pts
    cut = _cut(occ, pts)
    if cut.shape[0] > 0 and _length(cut) <= _length(best):
        best = cut
    best_len = _length(best)
    stalled = 0
    step = spacing
    for k in range(rounds):
        # alternate directions: a bend left past a corner by the forward pass is pulled
        # back onto the corner by the backward pass (a one-way greedy stalls there)
        src = best if k % 2 == 0 else best[::-1].copy()
        cut = _cut(occ, _densify_snapped(src, step))
        if cut.shape[0] > 0 and k % 2 == 1:
            cut = cut[::-1].copy()
        if cut.shape[0] == 0 or _length(cut) >= best_len - 1e-9:
            stalled += 1
            if stalled == 2:  # neither direction improves: look closer, or stop
                if step <= min_spacing:
                    break
                step, stalled = max(min_spacing, step / 2), 0
            continue
        stalled = 0
        best = cut
        best_len = _length(best)
    return _snap_bends(occ, best)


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
    return cells_path(np.array(chain), w, s, g)


def cells_path(
    cells: NDArray[np.int64], width: int, start: NDArray[np.float64], goal: NDArray[np.float64]
) -> NDArray[np.float64]:
    """The polyline ``start``, the centres of the grid path ``cells`` (flat indices on a grid
    ``width`` pixels wide) where its move direction changes, ``goal``."""
    centres = np.stack([cells % width + 0.5, cells // width + 0.5], axis=1)
    if len(centres) > 2:  # keep only the centres where the move direction changes
        step = np.diff(centres, axis=0)
        turn = np.any(step[1:] != step[:-1], axis=1)
        centres = np.vstack([centres[:1], centres[1:-1][turn], centres[-1:]])
    return np.vstack([start, centres, goal])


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
