"""Exact collision checks of points and straight segments against an occupancy grid.

Frame: a point is ``(x, y)`` in pixels, x along columns, y along rows, origin at the
top-left corner of the image; pixel (row r, column c) is the square x in [c, c+1),
y in [r, r+1).  Outside the grid counts as occupied.

A point is **free** when it is not in the interior of the union of occupied pixels and is
not a *pinch point* (a grid corner where exactly two occupied pixels touch diagonally).
A segment is free when every point of it is free: it may run along an obstacle's edge or
touch its corner, but never enter an occupied pixel, never slip along the seam between two
occupied pixels, and never pass between two pixels that touch only diagonally.

The test is exact.  Coordinates are held in fixed point, ``FIXED_SCALE`` (65536) units per
pixel, so that every decision is made in integer arithmetic: integer and half-integer
coordinates (pixel corners and centres) are represented exactly; any other float is first
rounded to the nearest 1/65536 px.  Maps up to 32768 px a side fit in int64.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

FIXED_SCALE = 65536
"""Fixed-point units per pixel used by the exact checks."""

_S = FIXED_SCALE


def to_fixed(points: ArrayLike) -> NDArray[np.int64]:
    """Convert ``(..., 2)`` float pixel points to fixed-point integers (rounded)."""
    arr = np.asarray(points, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise ValueError("points must be finite numbers")
    return np.rint(arr * _S).astype(np.int64)


def from_fixed(points: NDArray[np.int64]) -> NDArray[np.float64]:
    """Convert fixed-point integers back to float pixel points."""
    return np.asarray(points, dtype=np.float64) / _S


@njit(cache=True)
def _occ(occ: np.ndarray, r: int, c: int) -> bool:
    if r < 0 or c < 0 or r >= occ.shape[0] or c >= occ.shape[1]:
        return True
    return occ[r, c]


@njit(cache=True)
def _ceildiv(a: int, b: int) -> int:
    return -((-a) // b)


@njit(cache=True)
def _pinch(occ: np.ndarray, r: int, c: int) -> bool:
    """True when lattice point (x=c, y=r) joins exactly two diagonal occupied pixels."""
    a = _occ(occ, r - 1, c - 1)
    b = _occ(occ, r - 1, c)
    d = _occ(occ, r, c - 1)
    e = _occ(occ, r, c)
    return (a and e and not b and not d) or (b and d and not a and not e)


@njit(cache=True)
def point_free_fixed(occ: np.ndarray, x: int, y: int) -> bool:
    """Exact point test on fixed-point coordinates."""
    on_x = x % _S == 0
    on_y = y % _S == 0
    c = x // _S
    r = y // _S
    if not on_x and not on_y:
        return not _occ(occ, r, c)
    if on_x and not on_y:
        return not (_occ(occ, r, c - 1) and _occ(occ, r, c))
    if on_y and not on_x:
        return not (_occ(occ, r - 1, c) and _occ(occ, r, c))
    a = _occ(occ, r - 1, c - 1)
    b = _occ(occ, r - 1, c)
    d = _occ(occ, r, c - 1)
    e = _occ(occ, r, c)
    if a and b and d and e:
        return False
    return not ((a and e and not b and not d) or (b and d and not a and not e))


@njit(cache=True)
def segment_free_fixed(occ: np.ndarray, x0: int, y0: int, x1: int, y1: int) -> bool:
    """Exact segment test on fixed-point coordinates (see the module docstring)."""
    if not point_free_fixed(occ, x0, y0) or not point_free_fixed(occ, x1, y1):
        return False
    if x0 == x1 and y0 == y1:
        return True
    if x0 > x1:
        x0, y0, x1, y1 = x1, y1, x0, y0
    dx = x1 - x0
    dy = y1 - y0
    if dx == 0:
        ylo = min(y0, y1)
        yhi = max(y0, y1)
        c = x0 // _S
        r0 = ylo // _S
        r1 = _ceildiv(yhi, _S) - 1
        if x0 % _S != 0:
            for r in range(r0, r1 + 1):
                if _occ(occ, r, c):
                    return False
        else:
            for r in range(r0, r1 + 1):
                if _occ(occ, r, c - 1) and _occ(occ, r, c):
                    return False
            for k in range(_ceildiv(ylo, _S), yhi // _S + 1):
                if _pinch(occ, k, c):
                    return False
        return True
    den = dx * _S
    base = y0 * dx
    c0 = x0 // _S
    c1 = _ceildiv(x1, _S) - 1
    for c in range(c0, c1 + 1):
        xa = max(c * _S, x0)
        xb = min((c + 1) * _S, x1)
        if dy == 0:
            if y0 % _S != 0:
                if _occ(occ, y0 // _S, c):
                    return False
            elif _occ(occ, y0 // _S - 1, c) and _occ(occ, y0 // _S, c):
                return False
        else:
            na = base + (xa - x0) * dy
            nb = base + (xb - x0) * dy
            lo = min(na, nb)
            hi = max(na, nb)
            for r in range(lo // den, _ceildiv(hi, den)):
                if _occ(occ, r, c):
                    return False
    # Lattice points on the closed segment lie on column boundaries x = k * S.
    for k in range(_ceildiv(x0, _S), x1 // _S + 1):
        n = base + (k * _S - x0) * dy
        if n % den == 0 and _pinch(occ, n // den, k):
            return False
    return True


@njit(cache=True)
def segments_free_fixed(occ: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Batch version: ``p``, ``q`` are ``(N, 2)`` int64 fixed-point arrays."""
    n = p.shape[0]
    out = np.empty(n, dtype=np.bool_)
    for i in range(n):
        out[i] = segment_free_fixed(occ, p[i, 0], p[i, 1], q[i, 0], q[i, 1])
    return out


@njit(cache=True)
def points_free_fixed(occ: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Batch point test: ``p`` is ``(N, 2)`` int64 fixed point."""
    n = p.shape[0]
    out = np.empty(n, dtype=np.bool_)
    for i in range(n):
        out[i] = point_free_fixed(occ, p[i, 0], p[i, 1])
    return out


def _as_grid(occupied: NDArray[np.bool_]) -> NDArray[np.bool_]:
    grid = np.asarray(occupied)
    if grid.ndim != 2 or grid.dtype != np.bool_:
        raise ValueError(f"occupancy must be a 2-D bool array, got {grid.dtype} {grid.shape}")
    return np.ascontiguousarray(grid)


def point_free(occupied: NDArray[np.bool_], point: ArrayLike) -> bool:
    """Exact test of one ``(x, y)`` pixel point."""
    x, y = to_fixed(point)
    return bool(point_free_fixed(_as_grid(occupied), int(x), int(y)))


def points_free(occupied: NDArray[np.bool_], points: ArrayLike) -> NDArray[np.bool_]:
    """Exact test of ``(N, 2)`` pixel points; returns ``(N,)`` bool."""
    p = to_fixed(np.atleast_2d(np.asarray(points, dtype=np.float64)))
    return np.asarray(points_free_fixed(_as_grid(occupied), p))


def segment_free(occupied: NDArray[np.bool_], start: ArrayLike, end: ArrayLike) -> bool:
    """Exact test of the segment from ``start`` to ``end`` (``(x, y)`` pixel points)."""
    (x0, y0), (x1, y1) = to_fixed(start), to_fixed(end)
    return bool(segment_free_fixed(_as_grid(occupied), int(x0), int(y0), int(x1), int(y1)))


def segments_free(
    occupied: NDArray[np.bool_], starts: ArrayLike, ends: ArrayLike
) -> NDArray[np.bool_]:
    """Exact test of many segments at once.

    Args:
        occupied: ``(H, W)`` bool grid, True = occupied.
        starts: ``(N, 2)`` segment start points ``(x, y)``.
        ends: ``(N, 2)`` segment end points.

    Returns:
        ``(N,)`` bool, True where the segment is free.
    """
    p = to_fixed(np.asarray(starts, dtype=np.float64).reshape(-1, 2))
    q = to_fixed(np.asarray(ends, dtype=np.float64).reshape(-1, 2))
    if p.shape != q.shape:
        raise ValueError(f"starts and ends differ in shape: {p.shape} vs {q.shape}")
    return np.asarray(segments_free_fixed(_as_grid(occupied), p, q))


def path_free(occupied: NDArray[np.bool_], path: ArrayLike) -> bool:
    """True when every segment of the ``(N, 2)`` polyline ``path`` is free."""
    pts = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 1:
        return point_free(occupied, pts[0])
    return bool(np.all(segments_free(occupied, pts[:-1], pts[1:])))


def path_length(path: ArrayLike) -> float:
    """Euclidean length of an ``(N, 2)`` polyline."""
    pts = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    if len(pts) < 2:
        return 0.0
    return float(np.sum(np.hypot(*np.diff(pts, axis=0).T)))
