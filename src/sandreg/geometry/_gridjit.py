"""Numba kernels of :mod:`sandreg.geometry.regions`: the A* of :func:`region_path` over free
pixel centres (8 neighbours, no corner cutting) with a cost factor for pixels outside a
preferred mask; grid distances; and the bands' joining levels (:class:`BandLevels`)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sandreg.geometry._oraclejit import _heap_pop, _heap_push

_SQRT2 = math.sqrt(2.0)


@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True)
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


MAX_BUCKETS = 1 << 20
"""Scores of this many steps or more count as +inf in the bands' search: no real distance
comes near (2^20 half pixels is 500,000 px), and each level costs a bucket's memory."""


@njit(cache=True, inline="always")
def _bucket(x: float, step: float) -> int:
    """The bucket of a score: ceil(x / step), at least 0; -2 (never passed) for +inf, NaN
    and scores of ``MAX_BUCKETS`` steps or more, which no band holds."""
    q = x / step
    if not q < MAX_BUCKETS:
        return -2
    if not q > 0:
        return 0
    return int(np.ceil(q))


@njit(cache=True, nogil=True)
def pair_band_levels(
    free: np.ndarray,
    fields: np.ndarray,
    factor: int,
    ia: np.ndarray,
    ib: np.ndarray,
    thr_ptr: np.ndarray,
    thr: np.ndarray,
    targets: np.ndarray,
    src_ptr: np.ndarray,
    src: np.ndarray,
    aims: np.ndarray,
    step: float,
    floors: np.ndarray,
    out: np.ndarray,
    which: np.ndarray,
    lo: int,
    hi: int,
    mark: np.ndarray,
    work: np.ndarray,
) -> None:
    """:func:`band_level` for the pairs ``p = which[q]``, ``lo <= q < hi``, written to
    ``out[p]``: from goal ``a = ia[p]`` to goal ``b = ib[p]``, the score
    ``fields[a] + fields[b]``, the through cells ``thr[thr_ptr[g]:thr_ptr[g + 1]]`` of
    both, the sources ``src[src_ptr[a]:src_ptr[a + 1]]`` and the targets ``targets[b]``
    (aiming at ``aims[b]``), the floor ``floors[p]``.  Inf for a goal with no source."""
    for q in range(lo, hi):
        p = which[q]
        a, b = ia[p], ib[p]
        if src_ptr[a] == src_ptr[a + 1] or src_ptr[b] == src_ptr[b + 1]:
            out[p] = np.inf
            continue
        out[p] = band_level(
            free,
            fields[a],
            fields[b],
            factor,
            thr[thr_ptr[a] : thr_ptr[a + 1]],
            thr[thr_ptr[b] : thr_ptr[b + 1]],
            src[src_ptr[a] : src_ptr[a + 1]],
            targets[b],
            aims[b],
            step,
            floors[p],
            mark,
            work,
        )


@njit(cache=True, nogil=True)
def draw_bands(
    fields: np.ndarray,
    ia: np.ndarray,
    ib: np.ndarray,
    levels: np.ndarray,
    out: np.ndarray,
    lo: int,
    hi: int,
) -> None:
    """``out[p] = 255`` where ``fields[ia[p]] + fields[ib[p]]`` (float32) is at most
    ``levels[p]``, else 0, for ``lo <= p < hi``."""
    rows, cols = fields.shape[1], fields.shape[2]
    for p in range(lo, hi):
        fa, fb, level = fields[ia[p]], fields[ib[p]], levels[p]
        for r in range(rows):
            for c in range(cols):
                out[p, r, c] = 255 if np.float32(fa[r, c] + fb[r, c]) <= level else 0


_SEEN = 1  # mark bits: seen (in a bucket or searched), searched, a through cell
_SEARCHED = 2
_THROUGH = 4


@njit(cache=True, nogil=True)
def band_level(
    free: np.ndarray,
    fa: np.ndarray,
    fb: np.ndarray,
    factor: int,
    through_a: np.ndarray,
    through_b: np.ndarray,
    sources: np.ndarray,
    targets: np.ndarray,
    aim: int,
    step: float,
    floor: float,
    mark: np.ndarray,
    work: np.ndarray,
) -> float:
    """The least level ``k * step`` (``k`` a whole number) such that the free cells of
    score ``fa + fb`` (float32) at most that level, plus the through cells ``through_a``
    and ``through_b`` (flat indices), join a cell of ``sources`` (flat indices) to one of
    ``targets``, 4-connected: at most ``step`` above the exact least level; -inf when the
    through cells alone join them, or when the level is at most ``floor``; inf when no
    free path does.

    Cell ``(r, c)`` of ``free`` ``(H, W)`` has score ``fa[r // factor, c // factor] +
    fb[...]`` (a coarser grid's value over each block of ``factor`` x ``factor`` cells); a
    cell of score +inf or NaN is in no band, so is never passed (unless through).  A
    flood fill that raises its level one bucket of width ``step`` at a time (a bottleneck
    Dijkstra on a bucket queue): every cell below the answer is visited once, with no
    heap.  The buckets up to ``floor`` are searched as one, trying the step towards the
    cell ``aim`` first, so a pair that joins below the floor is done at the first path
    found instead of after every lower level was ruled out.  Scratch: ``mark``
    ``(H * W,)`` int8, all 0 on entry and on return; ``work`` ``(3, H * W)`` int64.
    """
    h, w = free.shape
    # flat views: a cell's index is its offset in each
    free_, tg = free.reshape(-1), targets.reshape(-1)
    fa_, fb_ = fa.reshape(-1), fb.reshape(-1)
    fw = fa.shape[1]
    heads = np.full(1024, -1, dtype=np.int64)  # bucket k: cells of level k, linked by nxt
    nxt = work[0]
    stack = work[1]
    touched = work[2]
    for i in range(len(through_a)):
        mark[through_a[i]] = _THROUGH
    for i in range(len(through_b)):
        mark[through_b[i]] = _THROUGH
    gr, gc = aim // w, aim % w
    cap = -1  # the buckets up to cap are one level: those of k * step <= floor
    if floor >= 0:
        q = floor / step
        cap = MAX_BUCKETS if not q < MAX_BUCKETS else int(np.floor(q))
        if cap < MAX_BUCKETS and (cap + 1) * step <= floor:  # (q rounded down past k)
            cap += 1
    # the sources: the lowest open the search, the others wait in their buckets
    none = 1 << 62
    level = none
    for i in range(len(sources)):
        ku = _cell_bucket(fa_, fb_, factor, fw, mark, sources[i], w, step)
        if ku != -2:
            level = min(level, ku)
    top = 0
    n_touched = 0
    found = False
    if level != none:
        level = max(level, cap)
        for i in range(len(sources)):
            u = sources[i]
            if mark[u] & _SEEN:
                continue
            ku = _cell_bucket(fa_, fb_, factor, fw, mark, u, w, step)
            if ku == -2:
                continue
            touched[n_touched] = u
            n_touched += 1
            if ku <= level:
                mark[u] |= _SEEN | _SEARCHED
                stack[top] = u
                top += 1
                found = found or tg[u]
            else:
                mark[u] |= _SEEN
                heads = _into_bucket(heads, nxt, u, ku)
    while level != none and not found:
        while top > 0 and not found:
            top -= 1
            u = stack[top]
            ur, uc = u // w, u % w
            # the step towards the aim pushed last, so tried first
            dr, dc = gr - ur, gc - uc
            sr, sc = (1 if dr >= 0 else -1), (1 if dc >= 0 else -1)
            rows_first = abs(dr) >= abs(dc)
            for k in range(4):
                if rows_first:
                    vr = ur + (-sr if k == 1 else sr if k == 3 else 0)
                    vc = uc + (-sc if k == 0 else sc if k == 2 else 0)
                else:
                    vr = ur + (-sr if k == 0 else sr if k == 2 else 0)
                    vc = uc + (-sc if k == 1 else sc if k == 3 else 0)
                if vr < 0 or vr >= h or vc < 0 or vc >= w:
                    continue
                v = vr * w + vc
                mv = mark[v]
                if mv & _SEARCHED or not free_[v]:
                    continue
                kv = _cell_bucket(fa_, fb_, factor, fw, mark, v, w, step)
                if kv == -2:
                    continue
                if not mv & _SEEN:
                    touched[n_touched] = v
                    n_touched += 1
                if kv <= level:
                    mark[v] = mv | _SEEN | _SEARCHED
                    stack[top] = v
                    top += 1
                    if tg[v]:
                        found = True
                        break
                elif not mv & _SEEN:
                    mark[v] = mv | _SEEN
                    heads = _into_bucket(heads, nxt, v, kv)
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
            if not mark[v] & _SEARCHED:
                mark[v] |= _SEARCHED
                stack[top] = v
                top += 1
                found = found or tg[v]
            v = nxt[v]
    out = np.inf
    if found:
        out = -np.inf if level <= cap else level * step
    for k in range(n_touched):
        mark[touched[k]] = 0
    for i in range(len(through_a)):
        mark[through_a[i]] = 0
    for i in range(len(through_b)):
        mark[through_b[i]] = 0
    return out


@njit(cache=True, nogil=True, inline="always")
def _cell_bucket(
    fa: np.ndarray,
    fb: np.ndarray,
    factor: int,
    fw: int,
    mark: np.ndarray,
    v: int,
    w: int,
    step: float,
) -> int:
    """Cell ``v``'s bucket (flat arrays; ``w`` the grid's width, ``fw`` the fields'): -1
    for a through cell (``mark``), else its score's (:func:`_bucket`)."""
    if mark[v] & _THROUGH:
        return -1
    i = v
    if factor != 1:
        i = (v // w // factor) * fw + (v % w) // factor
    return _bucket(np.float32(fa[i] + fb[i]), step)


@njit(cache=True, nogil=True)
def _into_bucket(heads: np.ndarray, nxt: np.ndarray, v: int, k: int) -> np.ndarray:
    """Link cell ``v`` into bucket ``k`` (growing ``heads`` when needed); the heads."""
    if k >= heads.shape[0]:
        grown = np.full(max(2 * heads.shape[0], k + 1), -1, dtype=np.int64)
        grown[: heads.shape[0]] = heads
        heads = grown
    nxt[v] = heads[k]
    heads[k] = v
    return heads
