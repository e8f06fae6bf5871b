"""Exact any-angle shortest paths on occupancy grids (the ground-truth oracle).

The obstacles are unions of closed unit squares, so a Euclidean shortest collision-free path
is a polyline that bends only at *convex* obstacle corners: grid points where exactly one of
the four surrounding pixels is occupied (outside the map counts as occupied).  The oracle
builds, once per map, the visibility graph over those corners, keeping only edges that are
*taut* at both ends (a shortest path wraps around a corner; it never turns away from it),
with the exact integer line-of-sight test of :mod:`sandreg.geometry.segments`.  A query
connects its points to the corners they see and runs Dijkstra.

The method is exact up to the fixed-point rounding of non-dyadic query points
(1/65536 px; corners and pixel centres are exact).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from sandreg.geometry.segments import (
    FIXED_SCALE,
    segment_free_fixed,
    segments_free_fixed,
    to_fixed,
)


def convex_corners(occupied: NDArray[np.bool_]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Convex corners of the obstacles.

    Returns:
        ``corners``: ``(V, 2)`` int ``(x, y)`` grid points; ``quadrant``: ``(V, 2)`` signs
        ``(sx, sy)`` of the direction from the corner into its one occupied pixel.
    """
    pad = np.pad(np.asarray(occupied, dtype=bool), 1, constant_values=True)
    ul, ur = pad[:-1, :-1], pad[:-1, 1:]  # pixels (r-1, c-1), (r-1, c) around point (c, r)
    dl, dr = pad[1:, :-1], pad[1:, 1:]  # pixels (r, c-1), (r, c)
    count = ul.astype(np.int8) + ur + dl + dr
    convex = count == 1
    rows, cols = np.nonzero(convex)
    sx = np.where(ur[rows, cols] | dr[rows, cols], 1, -1)
    sy = np.where(dl[rows, cols] | dr[rows, cols], 1, -1)
    corners = np.stack([cols, rows], axis=1).astype(np.int64)
    return corners, np.stack([sx, sy], axis=1).astype(np.int64)


@njit(cache=True)
def _corner_edges(
    occ: np.ndarray, corners: np.ndarray, quad: np.ndarray, scale: int
) -> tuple[np.ndarray, np.ndarray]:
    """All taut, visible corner-corner edges (i < j) with their lengths."""
    v = corners.shape[0]
    cap = 1024
    ei = np.empty(cap, dtype=np.int64)
    ej = np.empty(cap, dtype=np.int64)
    n = 0
    for i in range(v):
        xi = corners[i, 0]
        yi = corners[i, 1]
        si = quad[i, 0] * quad[i, 1]
        for j in range(i + 1, v):
            dx = corners[j, 0] - xi
            dy = corners[j, 1] - yi
            p = dx * dy
            if p * si > 0 or p * quad[j, 0] * quad[j, 1] > 0:
                continue
            if segment_free_fixed(
                occ, xi * scale, yi * scale, corners[j, 0] * scale, corners[j, 1] * scale
            ):
                if n == cap:
                    cap *= 2
                    ei2 = np.empty(cap, dtype=np.int64)
                    ej2 = np.empty(cap, dtype=np.int64)
                    ei2[:n] = ei[:n]
                    ej2[:n] = ej[:n]
                    ei = ei2
                    ej = ej2
                ei[n] = i
                ej[n] = j
                n += 1
    return ei[:n], ej[:n]


@njit(cache=True)
def _query_edges(
    occ: np.ndarray, corners_fx: np.ndarray, quad: np.ndarray, pts: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Edges from each query point to the corners it sees (taut at the corner)."""
    m = pts.shape[0]
    v = corners_fx.shape[0]
    cap = 1024
    ei = np.empty(cap, dtype=np.int64)
    ej = np.empty(cap, dtype=np.int64)
    n = 0
    for a in range(m):
        for j in range(v):
            dx = pts[a, 0] - corners_fx[j, 0]
            dy = pts[a, 1] - corners_fx[j, 1]
            if dx * dy * quad[j, 0] * quad[j, 1] > 0:
                continue
            if segment_free_fixed(occ, pts[a, 0], pts[a, 1], corners_fx[j, 0], corners_fx[j, 1]):
                if n == cap:
                    cap *= 2
                    ei2 = np.empty(cap, dtype=np.int64)
                    ej2 = np.empty(cap, dtype=np.int64)
                    ei2[:n] = ei[:n]
                    ej2[:n] = ej[:n]
                    ei = ei2
                    ej = ej2
                ei[n] = a
                ej[n] = j
                n += 1
    return ei[:n], ej[:n]


@dataclass(frozen=True)
class ShortestPaths:
    """All-pairs exact shortest paths between query points.

    Attributes:
        points: ``(M, 2)`` the query points (after fixed-point rounding).
        lengths: ``(M, M)`` path lengths in pixels; ``inf`` where unreachable.
    """

    points: NDArray[np.float64]
    lengths: NDArray[np.float64]
    _nodes: NDArray[np.float64]
    _pred: NDArray[np.int32]

    def path(self, i: int, j: int) -> NDArray[np.float64]:
        """``(N, 2)`` polyline from point ``i`` to point ``j`` (empty when unreachable)."""
        if not np.isfinite(self.lengths[i, j]):
            return np.empty((0, 2))
        m = len(self.points)
        v = len(self._nodes) - m
        target = v + j
        seq = [target]
        node = target
        while node != v + i:
            node = int(self._pred[i, node])
            if node < 0:  # pragma: no cover - guarded by the finiteness check above
                return np.empty((0, 2))
            seq.append(node)
        return self._nodes[seq[::-1]].copy()


@dataclass(frozen=True)
class VisibilityGraph:
    """The corner visibility graph of one map (build once, query many times)."""

    occupied: NDArray[np.bool_]
    corners: NDArray[np.int64]
    quadrant: NDArray[np.int64]
    edge_i: NDArray[np.int64]
    edge_j: NDArray[np.int64]
    edge_w: NDArray[np.float64]

    @classmethod
    def build(cls, occupied: NDArray[np.bool_]) -> VisibilityGraph:
        occ = np.ascontiguousarray(occupied, dtype=np.bool_)
        corners, quad = convex_corners(occ)
        ei, ej = _corner_edges(occ, corners, quad, FIXED_SCALE)
        d = corners[ej] - corners[ei]
        w = np.hypot(d[:, 0], d[:, 1]).astype(np.float64)
        return cls(occ, corners, quad, ei, ej, w)

    @property
    def n_corners(self) -> int:
        return len(self.corners)

    def shortest_paths(self, points: ArrayLike) -> ShortestPaths:
        """Exact shortest paths between every pair of ``(M, 2)`` points.

        Points must be free (see :func:`sandreg.geometry.segments.point_free`); a point in an
        obstacle simply sees nothing and gets infinite distances.
        """
        pts_fx = to_fixed(np.asarray(points, dtype=np.float64).reshape(-1, 2))
        m = len(pts_fx)
        v = self.n_corners
        corners_fx = self.corners * FIXED_SCALE
        qa, qj = _query_edges(self.occupied, corners_fx, self.quadrant, pts_fx)
        # direct point-point visibility
        ia, ib = np.triu_indices(m, k=1)
        direct = segments_free_fixed(self.occupied, pts_fx[ia], pts_fx[ib]).astype(bool)
        nodes = np.vstack([self.corners.astype(np.float64), pts_fx / FIXED_SCALE])
        src = np.concatenate([self.edge_i, v + qa, v + ia[direct]])
        dst = np.concatenate([self.edge_j, qj, v + ib[direct]])
        dvec = nodes[dst] - nodes[src]
        w = np.hypot(dvec[:, 0], dvec[:, 1])
        # zero-length edges (a query point on a corner) must survive the sparse format
        w = np.maximum(w, 1e-300)
        n = v + m
        graph = coo_matrix((w, (src, dst)), shape=(n, n)).tocsr()
        dist, pred = dijkstra(
            graph, directed=False, indices=np.arange(v, v + m), return_predecessors=True
        )
        lengths = dist[:, v:]
        lengths = np.where(lengths < 1e-200, 0.0, lengths)
        np.fill_diagonal(lengths, 0.0)
        return ShortestPaths(nodes[v:].copy(), lengths, nodes, pred)


def shortest_paths(occupied: NDArray[np.bool_], points: ArrayLike) -> ShortestPaths:
    """Exact all-pairs shortest paths between ``(M, 2)`` points on a grid (one-shot)."""
    return VisibilityGraph.build(occupied).shortest_paths(points)


def shortest_path(
    occupied: NDArray[np.bool_], start: ArrayLike, goal: ArrayLike
) -> tuple[float, NDArray[np.float64]]:
    """Exact shortest path between two points: ``(length, (N, 2) polyline)``."""
    sp = shortest_paths(occupied, np.stack([np.asarray(start, float), np.asarray(goal, float)]))
    return float(sp.lengths[0, 1]), sp.path(0, 1)
