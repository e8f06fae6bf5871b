"""Path utilities: shortening a collision-free polyline, and a complete grid path.

:func:`shorten_path` turns a feasible but wandering path (an RRT's first solution) into a
short one that stays collision-free by the exact checker: a greedy *farthest visible*
shortcut, then rounds of densify-and-shortcut that slide the bends onto the obstacle corners
the path wraps around (local tightening), all in one C kernel (``src/csrc/paths.c``).  It
never leaves the path's homotopy class, so the result is close to the shortest path *of that
class*; a path that went around the wrong side of an obstacle stays there.

:func:`grid_path` is a complete fallback: Dijkstra over the centres of free pixels with 8
neighbours (a diagonal move only where both pixels beside it are free), joined to the exact
end points.  Any two points of one free component are connected.
"""

from __future__ import annotations

import ctypes
import itertools
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sandreg._native import F64, I64, INT, PTR, contiguous, fn, grid_arg, take
from sandreg.geometry.segments import FIXED_SCALE


def snap(points: ArrayLike) -> NDArray[np.float64]:
    """Round points to the fixed-point grid of the exact checks (1/65536 px)."""
    return np.round(np.asarray(points, dtype=np.float64) * FIXED_SCALE) / FIXED_SCALE


SHORTCUT_WINDOW = 256
"""How many later points of the polyline a point tries to see in one shortcut pass."""


_c_farthest_visible = fn("sr_paths_farthest_visible", I64, PTR, I64, I64, PTR, I64, I64, PTR)
_c_length = fn("sr_paths_length", F64, PTR, I64)
_c_fixed = fn("sr_paths_fixed", None, PTR, I64, PTR)
_c_seg_free = fn("sr_paths_seg_free", INT, PTR, I64, I64, F64, F64, F64, F64)
_c_cut = fn("sr_paths_cut", I64, PTR, I64, I64, PTR, I64, I64, PTR)
_c_densify_snapped = fn("sr_paths_densify_snapped", I64, PTR, I64, F64, PTR)
_c_snap_bends = fn("sr_paths_snap_bends", I64, PTR, I64, I64, PTR, I64, I64, PTR)
_c_shorten = fn("sr_paths_shorten", I64, PTR, I64, I64, PTR, I64, F64, F64, I64, I64, PTR)


def _points(pts: ArrayLike) -> NDArray[np.float64]:
    return contiguous(pts, np.float64).reshape(-1, 2)


def _polyline(n: int, out: ctypes.c_void_p) -> NDArray[np.float64]:
    """The ``(n, 2)`` polyline a kernel malloc'd at ``out`` (``n < 0``: it ran out of memory)."""
    if n < 0:
        raise MemoryError("out of memory in a path kernel")
    return take(out, 2 * n, np.float64, (n, 2))


def _farthest_visible(occ: np.ndarray, fx: np.ndarray) -> np.ndarray:
    """Indices of a greedy shortcut of the fixed-point polyline ``fx`` (``(N, 2)`` int64).

    From each kept point, the next one is the farthest point it sees among the next
    ``SHORTCUT_WINDOW`` (all of them on short paths; the window keeps a long path's pass
    linear in its length instead of quadratic, and the later rounds go on straightening).
    Returns an empty array when some point sees no later point (the input was not free).
    """
    _g, gp, h, w = grid_arg(occ)
    fx = contiguous(fx, np.int64).reshape(-1, 2)
    keep = np.empty(len(fx), dtype=np.int64)
    k = _c_farthest_visible(gp, h, w, fx.ctypes.data, len(fx), SHORTCUT_WINDOW, keep.ctypes.data)
    return keep[:k].copy()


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


def _length(pts: np.ndarray) -> float:
    """The length of the polyline ``pts`` (``(N, 2)``)."""
    p = _points(pts)
    return float(_c_length(p.ctypes.data, len(p)))


def _fixed(pts: np.ndarray) -> np.ndarray:
    """``pts`` in fixed point: ``rint(pts * FIXED_SCALE)`` as int64, of the same shape."""
    a = contiguous(pts, np.float64)
    out = np.empty(a.shape, dtype=np.int64)
    _c_fixed(a.ctypes.data, a.size, out.ctypes.data)
    return out


def _cut(occ: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """The greedy farthest-visible shortcut of ``pts``; empty when some point sees nothing
    later (the polyline was not free)."""
    _g, gp, h, w = grid_arg(occ)
    p, out = _points(pts), PTR()
    n = _c_cut(gp, h, w, p.ctypes.data, len(p), SHORTCUT_WINDOW, ctypes.byref(out))
    return _polyline(n, out)


def _densify_snapped(pts: np.ndarray, spacing: float) -> np.ndarray:
    """:func:`densify`, then the inserted points rounded to the fixed-point grid."""
    p, out = _points(pts), PTR()
    n = _c_densify_snapped(p.ctypes.data, len(p), float(spacing), ctypes.byref(out))
    return _polyline(n, out)


def _seg_free(occ: np.ndarray, ax: float, ay: float, bx: float, by: float) -> bool:
    """The exact segment test between two float points rounded to the fixed-point grid."""
    _g, gp, h, w = grid_arg(occ)
    return bool(_c_seg_free(gp, h, w, float(ax), float(ay), float(bx), float(by)))


def _snap_bends(occ: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Move each bend onto a nearby grid point (obstacle corners are grid points) where that
    is shorter and stays free, then drop bends that became unnecessary."""
    _g, gp, h, w = grid_arg(occ)
    p, out = _points(path), PTR()
    n = _c_snap_bends(gp, h, w, p.ctypes.data, len(p), SHORTCUT_WINDOW, ctypes.byref(out))
    return _polyline(n, out)


def _shorten(
    occ: np.ndarray, pts: np.ndarray, spacing: float, min_spacing: float, rounds: int
) -> np.ndarray:
    """The kernel of :func:`shorten_path`: a farthest-visible shortcut, then up to ``rounds``
    rounds of densify (``spacing``, halved down to ``min_spacing`` when neither direction
    improves) and shortcut, alternately forwards and backwards, then :func:`_snap_bends`."""
    _g, gp, h, w = grid_arg(occ)
    p, out = _points(pts), PTR()
    n = _c_shorten(
        gp,
        h,
        w,
        p.ctypes.data,
        len(p),
        float(spacing),
        float(min_spacing),
        int(rounds),
        SHORTCUT_WINDOW,
        ctypes.byref(out),
    )
    return _polyline(n, out)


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
