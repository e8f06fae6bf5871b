"""Numba kernel of :func:`sandreg.geometry.regions.region_path`: A* over free pixel centres
(8 neighbours, no corner cutting) with a cost factor for pixels outside a preferred mask."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sandreg.geometry._oraclejit import _heap_pop, _heap_push

_SQRT2 = math.sqrt(2.0)


@njit(cache=True)
def masked_astar(
    free: np.ndarray,
    inside: np.ndarray,
    penalty: float,
    start: int,
    goal: int,
    greed: float,
    g: np.ndarray,
    closed: np.ndarray,
    parent: np.ndarray,
    heuristic: np.ndarray,
) -> np.ndarray:
    """Flat pixel indices of a cheapest 8-connected path ``start`` -> ``goal`` over ``free``
    pixels, or an empty array when there is none.

    A move costs its length (1 or sqrt 2) times the mean of its two pixels' factors: 1 inside
    ``inside``, ``penalty`` (>= 1) outside.  A diagonal move needs both pixels beside it free.
    The heuristic is ``greed`` times the octile distance to ``goal``, or, when ``heuristic``
    is not empty, ``greed`` times ``heuristic[v]``: the free-space grid distance from each
    pixel to ``goal`` (:func:`grid_distances`), which no path that pays factors >= 1 beats,
    and which prunes every pixel that cannot reach the goal (inf).  With ``greed`` 1 either
    is admissible and consistent, so the path is a cheapest one; the exact distances make
    the search expand little more than the path when the region holds the free-space
    shortest path.

    ``g`` (``H * W`` float64, all inf), ``closed`` (``H * W`` bool, all False) and ``parent``
    (``H * W`` int64, any values: read only where ``g`` was set) are scratch buffers, reused
    across calls on one map: the pixels a search touched are reset on return, so a call
    costs what it explores, not the map's size.
    """
    h, w = free.shape
    touched = np.empty(1024, dtype=np.int64)
    keys = np.empty(1024, dtype=np.float64)
    vals = np.empty(1024, dtype=np.int64)
    gr, gc = goal // w, goal % w
    use_field = heuristic.shape[0] > 0
    g[start] = 0.0
    touched[0] = start
    n_touched = 1
    keys, vals, size = _heap_push(keys, vals, 0, 0.0, start)
    found = False
    while size > 0:
        _, u, size = _heap_pop(keys, vals, size)
        if closed[u]:
            continue
        closed[u] = True
        if u == goal:
            found = True
            break
        ur, uc = u // w, u % w
        fu = 1.0 if inside[ur, uc] else penalty
        for dr in range(-1, 2):
            for dc in range(-1, 2):
                if dr == 0 and dc == 0:
                    continue
                vr, vc = ur + dr, uc + dc
                if vr < 0 or vr >= h or vc < 0 or vc >= w or not free[vr, vc]:
                    continue
                if dr != 0 and dc != 0 and not (free[ur + dr, uc] and free[ur, uc + dc]):
                    continue
                v = vr * w + vc
                if closed[v]:
                    continue
                fv = 1.0 if inside[vr, vc] else penalty
                step = _SQRT2 if dr != 0 and dc != 0 else 1.0
                ng = g[u] + step * 0.5 * (fu + fv)
                if ng < g[v]:
                    if use_field:
                        hv = heuristic[v]
                        if hv == np.inf:
                            continue
                    else:
                        ddr, ddc = abs(vr - gr), abs(vc - gc)
                        lo, hi = min(ddr, ddc), max(ddr, ddc)
                        hv = (hi - lo) + _SQRT2 * lo
                    if g[v] == np.inf:
                        if n_touched == touched.shape[0]:
                            t2 = np.empty(2 * n_touched, dtype=np.int64)
                            t2[:n_touched] = touched[:n_touched]
                            touched = t2
                        touched[n_touched] = v
                        n_touched += 1
                    g[v] = ng
                    parent[v] = u
                    keys, vals, size = _heap_push(keys, vals, size, ng + greed * hv, v)
    out = np.empty(0, dtype=np.int64)
    if found:
        out = _chain(parent, start, goal)
    for k in range(n_touched):
        g[touched[k]] = np.inf
        closed[touched[k]] = False
    return out


@njit(cache=True)
def _chain(parent: np.ndarray, start: int, goal: int) -> np.ndarray:
    """The pixels from ``start`` to ``goal`` along ``parent`` links."""
    count = 1
    node = goal
    while node != start:
        node = parent[node]
        count += 1
    out = np.empty(count, dtype=np.int64)
    node = goal
    for k in range(count - 1, -1, -1):
        out[k] = node
        node = parent[node]
    return out


@njit(cache=True)
def grid_distances(free: np.ndarray, source: int) -> np.ndarray:
    """Shortest distances from ``source`` over free pixel centres (8 neighbours, no corner
    cutting, a move costs its length): ``(H * W,)``, inf where unreachable.

    Dijkstra with buckets of width 1 (Dial's algorithm): every move costs at least the
    bucket width, so a pixel settled from bucket ``k`` only ever improves pixels of buckets
    ``k + 1`` and ``k + 2``, and the order within a bucket does not matter: the distances are
    exact, without a heap's log factor.

    The move rule is :func:`masked_astar`'s, written out in both loops: a shared numba
    helper for it measured 2x slower here (4.2 -> 9.5 ms on a 256 px map).
    """
    h, w = free.shape
    dist = np.full(h * w, np.inf)
    done = np.zeros(h * w, dtype=np.bool_)
    cap = 1024
    buckets = np.empty((3, cap), dtype=np.int64)
    counts = np.zeros(3, dtype=np.int64)
    dist[source] = 0.0
    buckets[0, 0] = source
    counts[0] = 1
    pending = 1
    k = 0
    while pending > 0:
        b = k % 3
        i = 0
        while i < counts[b]:  # (no move lands in the bucket being read: moves cost >= 1)
            u = buckets[b, i]
            i += 1
            if done[u]:
                continue
            done[u] = True
            ur, uc = u // w, u % w
            for dr in range(-1, 2):
                for dc in range(-1, 2):
                    if dr == 0 and dc == 0:
                        continue
                    vr, vc = ur + dr, uc + dc
                    if vr < 0 or vr >= h or vc < 0 or vc >= w or not free[vr, vc]:
                        continue
                    if dr != 0 and dc != 0 and not (free[ur + dr, uc] and free[ur, uc + dc]):
                        continue
                    v = vr * w + vc
                    if done[v]:
                        continue
                    nd = dist[u] + (_SQRT2 if dr != 0 and dc != 0 else 1.0)
                    if nd < dist[v]:
                        dist[v] = nd
                        t = int(nd) % 3
                        if counts[t] == cap:
                            grown = np.empty((3, 2 * cap), dtype=np.int64)
                            grown[:, :cap] = buckets
                            buckets = grown
                            cap *= 2
                        buckets[t, counts[t]] = v
                        counts[t] += 1
                        pending += 1
        pending -= counts[b]
        counts[b] = 0
        k += 1
    return dist


@njit(cache=True, inline="always")
def _bucket(x: float, step: float) -> int:
    """The bucket of a score: ceil(x / step), at least 0; -2 (never passed) for +inf and
    NaN, which no band holds."""
    if not x < np.inf:
        return -2
    k = int(np.ceil(x / step))
    return k if k > 0 else 0


@njit(cache=True)
def band_bottleneck(
    free: np.ndarray,
    score: np.ndarray,
    factor: int,
    through: np.ndarray,
    start: int,
    goal: int,
    step: float,
    mark: np.ndarray,
    work: np.ndarray,
) -> float:
    """The least level ``k * step`` (``k`` a whole number) such that the free pixels of
    score at most that level, plus the ``through`` pixels, join ``start`` to ``goal``
    4-connected: at most ``step`` above the exact least level; -inf when the ``through``
    pixels alone join them, inf when no free path does.

    Pixel ``(r, c)`` of ``free`` ``(H, W)`` has score ``score[r // factor, c // factor]``
    (a coarser grid's value over each block of ``factor`` x ``factor`` pixels); a pixel of
    score +inf or NaN is in no band, so is never passed (unless ``through``).  A flood
    fill that raises its level one bucket of width ``step`` at a time (a bottleneck
    Dijkstra on a bucket queue): every pixel below the answer is visited once, with no
    heap.  Scratch: ``mark`` ``(H * W,)`` int8, all 0 on entry and on return; ``work``
    ``(3, H * W)`` int64.
    """
    h, w = free.shape
    heads = np.full(1024, -1, dtype=np.int64)  # bucket k: pixels of level k, linked by nxt
    nxt = work[0]
    stack = work[1]
    touched = work[2]
    sr, sc = start // w, start % w
    level = -1
    if not through[sr, sc]:
        level = _bucket(score[sr // factor, sc // factor], step)
        if level == -2:
            return np.inf
    mark[start] = 2
    touched[0] = start
    n_touched = 1
    stack[0] = start
    top = 1
    out = np.inf
    found = start == goal
    while not found:
        while top > 0 and not found:
            top -= 1
            u = stack[top]
            ur, uc = u // w, u % w
            for k in range(4):
                vr = ur + (1 if k == 0 else -1 if k == 1 else 0)
                vc = uc + (1 if k == 2 else -1 if k == 3 else 0)
                if vr < 0 or vr >= h or vc < 0 or vc >= w or not free[vr, vc]:
                    continue
                v = vr * w + vc
                if mark[v] == 2:
                    continue
                kv = -1 if through[vr, vc] else _bucket(score[vr // factor, vc // factor], step)
                if kv == -2:
                    continue
                if mark[v] == 0:
                    touched[n_touched] = v
                    n_touched += 1
                if kv <= level:
                    mark[v] = 2
                    stack[top] = v
                    top += 1
                    if v == goal:
                        found = True
                        break
                elif mark[v] == 0:
                    mark[v] = 1
                    if kv >= heads.shape[0]:
                        grown = np.full(max(2 * heads.shape[0], kv + 1), -1, dtype=np.int64)
                        grown[: heads.shape[0]] = heads
                        heads = grown
                    nxt[v] = heads[kv]
                    heads[kv] = v
        if found:
            break
        level += 1
        while level < heads.shape[0] and heads[level] < 0:
            level += 1
        if level >= heads.shape[0]:
            break
        v = heads[level]
        heads[level] = -1
        while v >= 0:
            if mark[v] == 1:
                mark[v] = 2
                stack[top] = v
                top += 1
                if v == goal:
                    found = True
            v = nxt[v]
    if found:
        out = -np.inf if level < 0 else level * step
    for k in range(n_touched):
        mark[touched[k]] = 0
    return out
