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
from numpy.typing import ArrayLike, NDArray

from sandreg import _native

FIXED_SCALE = 65536
"""Fixed-point units per pixel used by the exact checks."""

_S = FIXED_SCALE


point_free_fixed = _native.point_free_fixed
points_free_fixed = _native.points_free_fixed
segment_free_fixed = _native.segment_free_fixed
segments_free_fixed = _native.segments_free_fixed


def to_fixed(points: ArrayLike) -> NDArray[np.int64]:
    """Convert ``(..., 2)`` float pixel points to fixed-point integers (rounded)."""
    arr = np.asarray(points, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise ValueError("points must be finite numbers")
    return np.rint(arr * _S).astype(np.int64)


def from_fixed(points: NDArray[np.int64]) -> NDArray[np.float64]:
    """Convert fixed-point integers back to float pixel points."""
    return np.asarray(points, dtype=np.float64) / _S


def _as_grid(occupied: NDArray[np.bool_]) -> NDArray[np.bool_]:
    grid = np.asarray(occupied)
    if grid.ndim != 2 or grid.dtype != np.bool_:
        raise ValueError(f"occupancy must be a 2-D bool array, got {grid.dtype} {grid.shape}")
    return np.ascontiguousarray(grid)


def point_free(occupied: NDArray[np.bool_], point: ArrayLike) -> bool:
    """Exact test of one ``(x, y)`` pixel point."""
    x, y = to_fixed(point)
    return bool(_native.point_free_fixed(_as_grid(occupied), int(x), int(y)))


def points_free(occupied: NDArray[np.bool_], points: ArrayLike) -> NDArray[np.bool_]:
    """Exact test of ``(N, 2)`` pixel points; returns ``(N,)`` bool."""
    p = to_fixed(np.atleast_2d(np.asarray(points, dtype=np.float64)))
    return np.asarray(_native.points_free_fixed(_as_grid(occupied), p))


def segment_free(occupied: NDArray[np.bool_], start: ArrayLike, end: ArrayLike) -> bool:
    """Exact test of the segment from ``start`` to ``end`` (``(x, y)`` pixel points)."""
    (x0, y0), (x1, y1) = to_fixed(start), to_fixed(end)
    return bool(_native.segment_free_fixed(_as_grid(occupied), int(x0), int(y0), int(x1), int(y1)))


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
    return np.asarray(_native.segments_free_fixed(_as_grid(occupied), p, q))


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
