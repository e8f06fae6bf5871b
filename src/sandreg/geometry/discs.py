"""Pixel sets around points and polylines: goal discs and path bands, on a pixel grid.

A pixel belongs to a disc (a band) when its centre ``(c + 0.5, r + 0.5)`` lies within the
radius (half the width) of the point (the polyline).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from numpy.typing import NDArray

GOAL_RADIUS_PX = 3.0
"""Radius of a goal disc (pixels, at the network's 256x256): drawn on the network input
(:mod:`sandreg.encoding`) and added to every predicted region."""


def _pixel_centres(shape: tuple[int, int]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    h, w = shape
    ys, xs = np.mgrid[0:h, 0:w]
    return xs + 0.5, ys + 0.5


def disc_mask(
    shape: tuple[int, int], centre: NDArray[np.float64], radius: float
) -> NDArray[np.bool_]:
    """Pixels whose centre lies within ``radius`` of ``centre``."""
    mask = np.zeros(shape, dtype=bool)
    rows, cols, disc = disc_window(shape, centre, radius)
    mask[rows, cols] = disc
    return mask


def disc_window(
    shape: tuple[int, int], centre: NDArray[np.float64], radius: float
) -> tuple[slice, slice, NDArray[np.bool_]]:
    """:func:`disc_mask` as the window of the pixels that can hold it and the mask there:
    ``disc_mask(shape, centre, radius)[rows, cols] == disc``, False outside."""
    h, w = shape
    cx, cy, r = float(centre[0]), float(centre[1]), float(radius)
    if not math.isfinite(cx + cy + r):  # (the whole grid tested)
        x, y = _pixel_centres(shape)
        return slice(0, h), slice(0, w), np.hypot(x - cx, y - cy) <= r
    r0, r1 = max(0, math.floor(cy - r - 1)), min(h, math.ceil(cy + r + 1))
    c0, c1 = max(0, math.floor(cx - r - 1)), min(w, math.ceil(cx + r + 1))
    if r0 >= r1 or c0 >= c1:
        return slice(0, 0), slice(0, 0), np.zeros((0, 0), bool)
    ys, xs = np.mgrid[r0:r1, c0:c1]
    return slice(r0, r1), slice(c0, c1), np.hypot(xs + 0.5 - cx, ys + 0.5 - cy) <= r


def band_mask(shape: tuple[int, int], path: NDArray[np.float64], width: float) -> NDArray[np.bool_]:
    """Pixels whose centre lies within ``width / 2`` of the polyline ``path``."""
    x, y = _pixel_centres(shape)
    half = width / 2.0
    best = np.full(shape, np.inf)
    pts = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 1:
        pts = np.vstack([pts, pts])
    for (ax, ay), (bx, by) in itertools.pairwise(pts):
        dx, dy = bx - ax, by - ay
        denom = dx * dx + dy * dy
        if denom == 0:
            t = np.zeros(shape)
        else:
            t = np.clip(((x - ax) * dx + (y - ay) * dy) / denom, 0.0, 1.0)
        d = np.hypot(x - (ax + t * dx), y - (ay + t * dy))
        np.minimum(best, d, out=best)
    return best <= half
