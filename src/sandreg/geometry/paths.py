"""Path utilities: shortening a collision-free polyline, and a complete grid path.

:func:`shorten_path` turns a feasible but wandering path (an RRT's first solution) into a
short one that stays collision-free by the exact checker: a greedy *farthest visible*
shortcut, then rounds of densify-and-shortcut that slide the bends onto the obstacle corners
the path wraps around (local tightening), all in one C kernel (``src/csrc/paths.c``).  It
never leaves the path's homotopy class, so the result is close to the shortest path *of that
class*; a path that went around the wrong side of an obstacle stays there.

:func:`grid_path` is a complete fallback: a shortest grid path over the centres of free
pixels (:func:`sandreg.geometry.grid.shortest_cells`: 8 neighbours, a diagonal move only
where both pixels beside it are free), joined to the exact end points.  Any two points of
one free component are connected.
"""

from __future__ import annotations

import ctypes
import itertools
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sandreg._native import F64, I64, INT, PTR, contiguous, fn, grid_arg, take
from sandreg.geometry.grid import cells_at, shortest_cells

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
    free = ~np.asarray(occupied, dtype=bool)
    s = np.asarray(start, dtype=np.float64)
    g = np.asarray(goal, dtype=np.float64)
    ends = [cells_at(free, p) for p in (s, g)]
    if not (ends[0] and ends[1]):
        return None
    chain = shortest_cells(free, ends[0][0], ends[1][0])
    return None if chain is None else cells_path(chain, free.shape[1], s, g)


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
