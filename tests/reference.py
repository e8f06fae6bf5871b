"""Slow, independent reference implementations used to cross-check the fast code."""

from __future__ import annotations

import heapq
import itertools
import math
from fractions import Fraction

import numpy as np


def _occ(grid: np.ndarray, r: int, c: int) -> bool:
    h, w = grid.shape
    return not (0 <= r < h and 0 <= c < w) or bool(grid[r, c])


def ref_point_free(grid: np.ndarray, x: Fraction, y: Fraction) -> bool:
    """Exact point rule with rational arithmetic, written from the definition."""
    xi, yi = x.denominator == 1, y.denominator == 1
    c, r = math.floor(x), math.floor(y)
    if not xi and not yi:
        return not _occ(grid, r, c)
    if xi and not yi:  # on a vertical grid line between (r, c-1) and (r, c)
        return not (_occ(grid, r, c - 1) and _occ(grid, r, c))
    if yi and not xi:
        return not (_occ(grid, r - 1, c) and _occ(grid, r, c))
    quad = [_occ(grid, r - 1, c - 1), _occ(grid, r - 1, c), _occ(grid, r, c - 1), _occ(grid, r, c)]
    if all(quad):
        return False
    ul, ur, dl, dr = quad
    pinch = (ul and dr and not ur and not dl) or (ur and dl and not ul and not dr)
    return not pinch


def ref_segment_free(grid: np.ndarray, p: tuple, q: tuple) -> bool:
    """Check every grid-line crossing and every piece between crossings exactly."""
    x0, y0 = (Fraction(v) for v in p)
    x1, y1 = (Fraction(v) for v in q)
    dx, dy = x1 - x0, y1 - y0
    ts = {Fraction(0), Fraction(1)}
    for a0, d in ((x0, dx), (y0, dy)):
        if d != 0:
            lo, hi = sorted((a0, a0 + d))
            for k in range(math.floor(lo), math.ceil(hi) + 1):
                t = (k - a0) / d
                if 0 <= t <= 1:
                    ts.add(t)
    ordered = sorted(ts)
    probes = ordered + [(a + b) / 2 for a, b in itertools.pairwise(ordered)]
    return all(ref_point_free(grid, x0 + t * dx, y0 + t * dy) for t in probes)


def dense_segment_free(grid: np.ndarray, p, q, per_pixel: int = 400) -> bool:
    """Dense sampling: free when no sample falls inside an occupied pixel or off the map."""
    p, q = np.asarray(p, float), np.asarray(q, float)
    n = max(2, int(np.hypot(*(q - p)) * per_pixel))
    t = np.linspace(0.0, 1.0, n)
    pts = p + t[:, None] * (q - p)
    h, w = grid.shape
    c = np.floor(pts[:, 0]).astype(int)
    r = np.floor(pts[:, 1]).astype(int)
    inside = (c >= 0) & (c < w) & (r >= 0) & (r < h)
    if not inside.all():
        return False
    return not grid[r, c].any()


def ref_shortest_path(grid: np.ndarray, a, b) -> float:
    """Dijkstra over *all* grid points plus the two query points, with the rational checker.

    Shortest paths bend only at obstacle corners, all of which are grid points, so this
    superset graph gives the exact length without any corner or tautness logic.
    """
    h, w = grid.shape
    nodes = [tuple(Fraction(v) for v in a), tuple(Fraction(v) for v in b)]
    nodes += [(Fraction(x), Fraction(y)) for y in range(h + 1) for x in range(w + 1)]
    nodes = [n for n in nodes if ref_point_free(grid, *n)]
    n = len(nodes)
    dist = [math.inf] * n
    dist[0] = 0.0
    heap = [(0.0, 0)]
    done = [False] * n
    while heap:
        d, u = heapq.heappop(heap)
        if done[u]:
            continue
        done[u] = True
        if u == 1:
            return d
        for v in range(n):
            if done[v]:
                continue
            nd = d + math.dist(map(float, nodes[u]), map(float, nodes[v]))
            if nd < dist[v] and ref_segment_free(grid, nodes[u], nodes[v]):
                dist[v] = nd
                heapq.heappush(heap, (nd, v))
    return math.inf


def ref_corner_edges(occupied: np.ndarray) -> set[tuple[int, int]]:
    """Every taut visible corner pair, by testing all pairs (the oracle's original method)."""
    from sandreg.geometry.oracle import convex_corners
    from sandreg.geometry.segments import FIXED_SCALE, segments_free_fixed

    occ = np.ascontiguousarray(occupied, dtype=np.bool_)
    corners, quad = convex_corners(occ)
    i, j = np.triu_indices(len(corners), 1)
    d = corners[j] - corners[i]
    p = d[:, 0] * d[:, 1]
    taut = (p * quad[i, 0] * quad[i, 1] <= 0) & (p * quad[j, 0] * quad[j, 1] <= 0)
    i, j = i[taut], j[taut]
    free = segments_free_fixed(occ, corners[i] * FIXED_SCALE, corners[j] * FIXED_SCALE)
    return set(zip(i[free].tolist(), j[free].tolist()))
