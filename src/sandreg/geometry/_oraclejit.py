"""The numba kernels of the exact oracle (:mod:`sandreg.geometry.oracle`).

Reached through :func:`sandreg._kernels.kernels`; this module imports numba.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from sandreg.geometry._segjit import FIXED_SCALE, segment_free_fixed
from sandreg.geometry.sweep import corner_successors


@njit(cache=True, nogil=True)
def _query_edges(
    occ: np.ndarray, corners: np.ndarray, quad: np.ndarray, pt: np.ndarray, cand: np.ndarray
) -> np.ndarray:
    """The corners of ``cand`` that the fixed-point point ``pt`` sees (taut at the corner)."""
    s = FIXED_SCALE
    out = np.empty(cand.shape[0], dtype=np.int64)
    n = 0
    for m in range(cand.shape[0]):
        j = cand[m]
        dx = pt[0] - corners[j, 0] * s
        dy = pt[1] - corners[j, 1] * s
        if dx * dy * quad[j, 0] * quad[j, 1] > 0:
            continue
        if segment_free_fixed(occ, pt[0], pt[1], corners[j, 0] * s, corners[j, 1] * s):
            out[n] = j
            n += 1
    return out[:n].copy()


@njit(cache=True, inline="always")
def _heap_push(
    hd: np.ndarray, hv: np.ndarray, size: int, d: float, v: int
) -> tuple[np.ndarray, np.ndarray, int]:
    if size == hd.shape[0]:
        hd2 = np.empty(size * 2, dtype=np.float64)
        hv2 = np.empty(size * 2, dtype=np.int64)
        hd2[:size] = hd[:size]
        hv2[:size] = hv[:size]
        hd = hd2
        hv = hv2
    pos = size
    while pos > 0:
        par = (pos - 1) // 2
        if hd[par] <= d:
            break
        hd[pos] = hd[par]
        hv[pos] = hv[par]
        pos = par
    hd[pos] = d
    hv[pos] = v
    return hd, hv, size + 1


@njit(cache=True, inline="always")
def _heap_pop(hd: np.ndarray, hv: np.ndarray, size: int) -> tuple[float, int, int]:
    d = hd[0]
    v = hv[0]
    size -= 1
    ld = hd[size]
    lv = hv[size]
    pos = 0
    while True:
        c = 2 * pos + 1
        if c >= size:
            break
        if c + 1 < size and hd[c + 1] < hd[c]:
            c += 1
        if hd[c] < ld:
            hd[pos] = hd[c]
            hv[pos] = hv[c]
            pos = c
        else:
            break
    hd[pos] = ld
    hv[pos] = lv
    return d, v, size


@njit(cache=True, nogil=True)
def _dijkstra(
    indptr: np.ndarray,
    indices: np.ndarray,
    weights: np.ndarray,
    source: int,
    targets: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Dijkstra from ``source`` with a binary heap; stops once every target is settled."""
    n = indptr.shape[0] - 1
    dist = np.full(n, np.inf)
    pred = np.full(n, -1, dtype=np.int64)
    done = np.zeros(n, dtype=np.bool_)
    is_target = np.zeros(n, dtype=np.bool_)
    left = 0
    for t in targets:
        if not is_target[t]:
            is_target[t] = True
            left += 1
    hd = np.empty(64, dtype=np.float64)
    hv = np.empty(64, dtype=np.int64)
    dist[source] = 0.0
    hd, hv, size = _heap_push(hd, hv, 0, 0.0, source)
    while size > 0 and left > 0:
        d, v, size = _heap_pop(hd, hv, size)
        if done[v]:
            continue
        done[v] = True
        if is_target[v]:
            left -= 1
        for e in range(indptr[v], indptr[v + 1]):
            w = indices[e]
            nd = d + weights[e]
            if nd < dist[w]:
                dist[w] = nd
                pred[w] = v
                hd, hv, size = _heap_push(hd, hv, size, nd, w)
    return dist, pred


@njit(cache=True, nogil=True)
def _astar(
    occ: np.ndarray,
    tables: tuple[np.ndarray, ...],
    corners: np.ndarray,
    quad: np.ndarray,
    a_fx: np.ndarray,
    b_fx: np.ndarray,
    ell: np.ndarray,
    max_expansions: int,
) -> tuple[float, np.ndarray, int]:
    """A* from point a to point b over the corners inside the ellipse ``ell[0]``.

    Successors come from a clipped sweep of the corner being expanded, so only the corners
    A* expands are ever swept.  Returns the length (``inf`` when b is not reached inside the
    ellipse, ``nan`` when ``max_expansions`` ran out first), the path as node ids (corners;
    -1 for a, -2 for b) and the expansions.
    """
    s = FIXED_SCALE
    v = corners.shape[0]
    start = v
    goal = v + 1
    bx = b_fx[0] / s
    by = b_fx[1] / s
    e0 = ell[0]
    g = np.full(v + 2, np.inf)
    pred = np.full(v + 2, -1, dtype=np.int64)
    closed = np.zeros(v + 2, dtype=np.bool_)
    hd = np.empty(256, dtype=np.float64)
    hv = np.empty(256, dtype=np.int64)
    out = np.empty((256, 2), dtype=np.int64)
    cur = np.empty((16, 5), dtype=np.int64)
    nxt = np.empty((16, 5), dtype=np.int64)
    e_idx = np.zeros(1, dtype=np.int64)
    g[start] = 0.0
    hd, hv, size = _heap_push(hd, hv, 0, np.hypot(a_fx[0] / s - bx, a_fx[1] / s - by), start)
    expanded = 0
    while size > 0:
        _, u, size = _heap_pop(hd, hv, size)
        if closed[u]:
            continue
        closed[u] = True
        if u == goal:
            break
        expanded += 1
        if expanded > max_expansions:
            return np.nan, np.empty(0, dtype=np.int64), expanded
        gu = g[u]
        if u == start:
            ux = a_fx[0] / s
            uy = a_fx[1] / s
            if segment_free_fixed(occ, a_fx[0], a_fx[1], b_fx[0], b_fx[1]):
                d = np.hypot(bx - ux, by - uy)
                if d < g[goal]:
                    g[goal] = d
                    pred[goal] = start
                    hd, hv, size = _heap_push(hd, hv, size, d, goal)
            for j in range(v):
                cx = float(corners[j, 0])
                cy = float(corners[j, 1])
                if np.hypot(cx - e0[0], cy - e0[1]) + np.hypot(cx - e0[2], cy - e0[3]) > e0[4]:
                    continue
                dx = a_fx[0] - corners[j, 0] * s
                dy = a_fx[1] - corners[j, 1] * s
                if dx * dy * quad[j, 0] * quad[j, 1] > 0:
                    continue
                if segment_free_fixed(occ, a_fx[0], a_fx[1], corners[j, 0] * s, corners[j, 1] * s):
                    d = np.hypot(cx - ux, cy - uy)
                    if d < g[j]:
                        g[j] = d
                        pred[j] = start
                        f = d + np.hypot(cx - bx, cy - by)
                        hd, hv, size = _heap_push(hd, hv, size, f, j)
            continue
        ux = float(corners[u, 0])
        uy = float(corners[u, 1])
        dxb = b_fx[0] - corners[u, 0] * s
        dyb = b_fx[1] - corners[u, 1] * s
        if dxb * dyb * quad[u, 0] * quad[u, 1] <= 0:
            if segment_free_fixed(occ, corners[u, 0] * s, corners[u, 1] * s, b_fx[0], b_fx[1]):
                d = gu + np.hypot(bx - ux, by - uy)
                if d < g[goal]:
                    g[goal] = d
                    pred[goal] = u
                    hd, hv, size = _heap_push(hd, hv, size, d, goal)
        out, n, cur, nxt = corner_successors(
            occ, tables, corners, quad, u, ell, e_idx, out, cur, nxt
        )
        for m in range(n):
            w = out[m, 1]
            if closed[w]:
                continue
            cx = float(corners[w, 0])
            cy = float(corners[w, 1])
            d = gu + np.hypot(cx - ux, cy - uy)
            if d < g[w]:
                g[w] = d
                pred[w] = u
                hd, hv, size = _heap_push(hd, hv, size, d + np.hypot(cx - bx, cy - by), w)
    if not closed[goal]:
        return np.inf, np.empty(0, dtype=np.int64), expanded
    seq = [goal]
    while seq[-1] != start:
        seq.append(pred[seq[-1]])
    path = np.empty(len(seq), dtype=np.int64)
    for k in range(len(seq)):
        node = seq[len(seq) - 1 - k]
        path[k] = -1 if node == start else (-2 if node == goal else node)
    return g[goal], path, expanded


@njit(cache=True)
def _free_components(occ: np.ndarray) -> np.ndarray:
    """4-connected labels of the free pixels (-1 on obstacles).

    Free space is connected exactly as its pixels are 4-connected: two free pixels that share
    an edge are joined through it, and two that touch only at a corner are joined through
    that corner only when a third free pixel beside them joins them anyway (else it is a
    pinch point, which is not free).
    """
    h, w = occ.shape
    label = np.full((h, w), -1, dtype=np.int64)
    stack = np.empty(h * w, dtype=np.int64)
    n = 0
    for r0 in range(h):
        for c0 in range(w):
            if occ[r0, c0] or label[r0, c0] >= 0:
                continue
            label[r0, c0] = n
            top = 0
            stack[0] = r0 * w + c0
            top = 1
            while top > 0:
                top -= 1
                r = stack[top] // w
                c = stack[top] % w
                for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                    rr = r + dr
                    cc = c + dc
                    if 0 <= rr < h and 0 <= cc < w and not occ[rr, cc] and label[rr, cc] < 0:
                        label[rr, cc] = n
                        stack[top] = rr * w + cc
                        top += 1
            n += 1
    return label
