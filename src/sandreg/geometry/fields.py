"""Exact geodesic distance fields: the shortest collision-free path length from one goal to
every free pixel centre of a map.

The distances are the oracle's (:mod:`sandreg.geometry.oracle`): a shortest path bends
only at convex obstacle corners, so the distance from the goal ``g`` to a point ``x`` is
the minimum, over the *sources* (``g`` and every corner) that see ``x``, of the source's own
exact distance from ``g`` plus the straight segment to ``x``.  The corners' distances come
from one Dijkstra over the oracle's visibility graph; each pixel then takes its minimum
with the exact integer sight test of :mod:`sandreg.geometry.segments`.  A real grid path's
length (:func:`sandreg.geometry.grid.grid_distances`, 8 neighbours) bounds each pixel
from above, so only the sources that could beat it are tested.

The goal is taken at the oracle's fixed-point resolution (1/65536 px; pixel centres and
corners are exact), so the field equals the oracle's lengths from the same point.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sandreg import _native
from sandreg._cpu import in_chunks
from sandreg.errors import SandregError
from sandreg.geometry.grid import cells_at, grid_distances
from sandreg.geometry.oracle import VisibilityGraph, _csr
from sandreg.geometry.segments import FIXED_SCALE, point_free, to_fixed


class FieldError(SandregError):
    """A distance field was asked from a point that is not free on the map."""


def geodesic_field(
    occupied: NDArray[np.bool_],
    goal: ArrayLike,
    *,
    graph: VisibilityGraph | None = None,
) -> NDArray[np.float64]:
    """``(H, W)`` exact shortest-path distances (pixels) from ``goal`` ``(x, y)`` to every
    free pixel centre; ``inf`` at occupied pixels and where the map does not join them.

    Args:
        occupied: ``(H, W)`` bool grid, True = occupied.
        goal: the field's goal, a free point.
        graph: the map's :class:`~sandreg.geometry.oracle.VisibilityGraph`, to reuse its
            edges across the goals of one map (built here when None).
    """
    from sandreg.geometry._fieldjit import field_from_sources

    occ = np.ascontiguousarray(occupied, dtype=np.bool_)
    # the goal as the exact tests see it (1/65536 px): the bound, the corners' distances and
    # the pixels' tests must all measure from the same point
    g_fx = to_fixed(np.asarray(goal, dtype=np.float64).reshape(2))
    g = g_fx / FIXED_SCALE
    if not point_free(occ, g):
        raise FieldError(f"the goal {tuple(g.tolist())} is not a free point of the map")
    vg = graph if graph is not None else VisibilityGraph.build(occ)
    if vg.occupied.shape != occ.shape or not np.array_equal(vg.occupied, occ):
        raise ValueError("graph was built for another map")
    v = vg.n_corners
    edges = vg.edges()
    seen = _native.query_edges(occ, vg.corners, vg.quadrant, g_fx, np.arange(v, dtype=np.int64))
    src = np.concatenate([edges[:, 0], np.full(len(seen), v, dtype=np.int64)])
    dst = np.concatenate([edges[:, 1], seen])
    nodes = np.vstack([vg.corners.astype(np.float64), g[None, :]])
    weights = np.hypot(*(nodes[dst] - nodes[src]).T)
    indptr, indices, w = _csr(v + 1, src, dst, weights)
    dist, _ = _native.dijkstra(indptr, indices, w, v, np.arange(v, dtype=np.int64))
    reached = np.flatnonzero(np.isfinite(dist[:v]))
    order = reached[np.argsort(dist[reached], kind="stable")]
    src_fx = np.vstack([g_fx[None, :], vg.corners[order] * FIXED_SCALE]).astype(np.int64)
    src_d = np.concatenate([[0.0], dist[order]])
    upper = _upper_bound(occ, g)
    h, w = occ.shape
    out = np.empty((h, w), dtype=np.float64)
    winner = np.empty((h, w), dtype=np.int64)
    # rows in bands, on threads
    in_chunks(
        lambda lo, hi: field_from_sources(occ, src_fx, src_d, upper, out, winner, lo, hi),
        h,
        per_thread=4,
    )
    return out


def _upper_bound(occ: NDArray[np.bool_], g: NDArray[np.float64]) -> NDArray[np.float64]:
    """Each pixel's 8-neighbour grid distance from a free pixel whose closed square holds
    the goal, plus the straight step from the goal to that pixel's centre (it stays in the
    square): a real path's length, so at least the exact distance."""
    h, w = occ.shape
    free = ~occ
    best = np.full((h, w), np.inf)
    for cell in cells_at(free, g):
        r, c = divmod(cell, w)
        step = math.hypot(g[0] - c - 0.5, g[1] - r - 0.5)
        best = np.minimum(best, grid_distances(free, cell).reshape(h, w) + step)
    return best
