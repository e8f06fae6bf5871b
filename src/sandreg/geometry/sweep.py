"""Which corners a corner can see: an exact octant sweep that visits only what is visible.

Testing every corner pair costs V^2 segment walks, which explodes on cluttered maps (76k
corners: ~3e9 pairs).  Instead, each corner sweeps the two quadrants its taut edges may leave
through, octant by octant, column by column, keeping the set of slopes that are still open as
closed intervals of exact rationals.  An occupied run of pixels in a column removes the *open*
interval of slopes whose rays enter its interior; what remains is a superset of the visible
directions (a ray that grazes a corner, slides along an edge or passes a pinch point is kept).
The sweep therefore visits only the pixels that are (nearly) visible, and every candidate
corner it meets is confirmed with the exact segment test of :mod:`sandreg.geometry.segments`,
so the edges are exactly those of the all-pairs method.

Local octant frame: ``a`` (>= 1) along the major axis, ``b`` in ``[0, a]`` along the minor one;
a ray has slope ``b / a`` in ``[0, 1]``.  Pixel column ``k`` spans ``a`` in ``[k-1, k]``, pixel
row ``t`` spans ``b`` in ``[t, t+1]``.  A run of occupied rows ``ta..tb`` in column ``k`` blocks
the open slope interval ``(ta / k, (tb + 1) / (k - 1))`` (``+inf`` for ``k = 1``).  Slopes are
``(numerator, denominator)`` int64 pairs compared by cross-multiplication (denominator 0 is
``+inf``), so no decision depends on rounding.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from sandreg.geometry._segjit import FIXED_SCALE, segment_free_fixed

# the eight octants as (major x, major y, minor x, minor y) unit vectors
_OCTANTS = np.array(
    [
        [1, 0, 0, 1],
        [0, 1, 1, 0],
        [0, 1, -1, 0],
        [-1, 0, 0, 1],
        [-1, 0, 0, -1],
        [0, -1, -1, 0],
        [0, -1, 1, 0],
        [1, 0, 0, -1],
    ],
    dtype=np.int64,
)


@njit(cache=True, inline="always")
def _occ(occ: np.ndarray, r: int, c: int) -> bool:
    if r < 0 or c < 0 or r >= occ.shape[0] or c >= occ.shape[1]:
        return True
    return occ[r, c]


@njit(cache=True, inline="always")
def _lt(an: int, ad: int, bn: int, bd: int) -> bool:
    """a < b for slopes a = an/ad, b = bn/bd (ad, bd >= 0; 0 means +inf)."""
    return an * bd < bn * ad


@njit(cache=True, inline="always")
def _floordiv(a: int, b: int) -> int:
    return a // b


@njit(cache=True, inline="always")
def _ceildiv(a: int, b: int) -> int:
    return -((-a) // b)


@njit(cache=True)
def _pixel(ux: int, uy: int, o: np.ndarray, k: int, t: int) -> tuple[int, int]:
    """Global (row, col) of the local pixel (column k, row t) of octant ``o``."""
    ax, ay, bx, by = o[0], o[1], o[2], o[3]
    col = ux + min(ax * (k - 1), ax * k) + min(bx * t, bx * (t + 1))
    row = uy + min(ay * (k - 1), ay * k) + min(by * t, by * (t + 1))
    return row, col


@njit(cache=True)
def _local_occ(occ: np.ndarray, ux: int, uy: int, o: np.ndarray, k: int, t: int) -> bool:
    row, col = _pixel(ux, uy, o, k, t)
    return _occ(occ, row, col)


@njit(cache=True)
def _pinch_local(occ: np.ndarray, ux: int, uy: int, o: np.ndarray, k: int, t: int) -> bool:
    """True when the lattice point (k, t) joins exactly two diagonal occupied pixels."""
    x = ux + o[0] * k + o[2] * t
    y = uy + o[1] * k + o[3] * t
    a = _occ(occ, y - 1, x - 1)
    b = _occ(occ, y - 1, x)
    d = _occ(occ, y, x - 1)
    e = _occ(occ, y, x)
    return (a and e and not b and not d) or (b and d and not a and not e)


@njit(cache=True)
def _grow(buf: np.ndarray, n: int) -> np.ndarray:
    if n < buf.shape[0]:
        return buf
    out = np.empty((buf.shape[0] * 2,) + buf.shape[1:], dtype=buf.dtype)  # noqa: RUF005
    out[:n] = buf[:n]
    return out


@njit(cache=True)
def _gcd(a: int, b: int) -> int:
    while b:
        a, b = b, a % b
    return a


@njit(cache=True)
def _jumps(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """For every cell, the first True cell at or after it along its column (``down``;
    ``H`` when none), the last at or before it (``up``; -1), and the same along its row
    (``right``: ``W`` when none; ``left``: -1)."""
    h, w = mask.shape
    down = np.empty((h, w), dtype=np.int32)
    up = np.empty((h, w), dtype=np.int32)
    right = np.empty((h, w), dtype=np.int32)
    left = np.empty((h, w), dtype=np.int32)
    for c in range(w):
        nxt = h
        for r in range(h - 1, -1, -1):
            if mask[r, c]:
                nxt = r
            down[r, c] = nxt
        prv = -1
        for r in range(h):
            if mask[r, c]:
                prv = r
            up[r, c] = prv
    for r in range(h):
        nxt = w
        for c in range(w - 1, -1, -1):
            if mask[r, c]:
                nxt = c
            right[r, c] = nxt
        prv = -1
        for c in range(w):
            if mask[r, c]:
                prv = c
            left[r, c] = prv
    return down, up, right, left


@njit(cache=True)
def build_tables(occ: np.ndarray, corners: np.ndarray) -> tuple[np.ndarray, ...]:
    """Jump tables: the next occupied pixel and the next corner along every grid line.

    ``pdown[r, c]`` is the first occupied row >= r in column c (H when none), ``pup`` the last
    <= r (-1), ``pright``/``pleft`` the same along rows; ``cdown``/``cup``/``cright``/``cleft``
    do it for corners on the lattice lines, and ``cid`` maps a lattice point to its corner.
    """
    h, w = occ.shape
    pdown, pup, pright, pleft = _jumps(occ)
    cid = np.full((h + 1, w + 1), -1, dtype=np.int32)
    for j in range(corners.shape[0]):
        cid[corners[j, 1], corners[j, 0]] = j
    cdown, cup, cright, cleft = _jumps(cid >= 0)
    # summed-area table of occupied pixels: any rectangle's emptiness in O(1)
    area = np.zeros((h + 1, w + 1), dtype=np.int32)
    for r in range(h):
        run = 0
        for c in range(w):
            run += occ[r, c]
            area[r + 1, c + 1] = area[r, c + 1] + run
    return cid, pdown, pup, pright, pleft, cdown, cup, cright, cleft, area


@njit(cache=True, inline="always")
def _local_empty(
    area: np.ndarray, ux: int, uy: int, o: np.ndarray, k0: int, k1: int, t0: int, t1: int
) -> bool:
    """Whether the local pixels (columns k0..k1, rows t0..t1) are all inside and free."""
    r0, c0 = _pixel(ux, uy, o, k0, t0)
    r1, c1 = _pixel(ux, uy, o, k1, t1)
    if r0 > r1:
        r0, r1 = r1, r0
    if c0 > c1:
        c0, c1 = c1, c0
    if r0 < 0 or c0 < 0 or r1 >= area.shape[0] - 1 or c1 >= area.shape[1] - 1:
        return False
    return area[r1 + 1, c1 + 1] - area[r0, c1 + 1] - area[r1 + 1, c0] + area[r0, c0] == 0


@njit(cache=True, inline="always")
def _next_occ(
    occ: np.ndarray,
    pdown: np.ndarray,
    pup: np.ndarray,
    pright: np.ndarray,
    pleft: np.ndarray,
    ux: int,
    uy: int,
    o: np.ndarray,
    k: int,
    t: int,
) -> int:
    """The first local row >= t of pixel column k that is occupied (outside the map counts)."""
    h, w = occ.shape
    if o[0] != 0:
        col = ux + k - 1 if o[0] == 1 else ux - k
        if col < 0 or col >= w:
            return t
        if o[3] == 1:
            row = uy + t
            if row >= h:
                return t
            return pdown[row, col] - uy
        row = uy - t - 1
        if row < 0:
            return t
        return uy - 1 - pup[row, col]
    row = uy + k - 1 if o[1] == 1 else uy - k
    if row < 0 or row >= h:
        return t
    if o[2] == 1:
        col = ux + t
        if col >= w:
            return t
        return pright[row, col] - ux
    col = ux - t - 1
    if col < 0:
        return t
    return ux - 1 - pleft[row, col]


@njit(cache=True, inline="always")
def _next_corner(
    cdown: np.ndarray,
    cup: np.ndarray,
    cright: np.ndarray,
    cleft: np.ndarray,
    ux: int,
    uy: int,
    o: np.ndarray,
    k: int,
    t: int,
) -> int:
    """The first local t' >= t with a corner on lattice line k (a big number when none)."""
    hp, wp = cdown.shape
    big = 1 << 40
    if o[0] != 0:
        x = ux + o[0] * k
        if x < 0 or x >= wp:
            return big
        if o[3] == 1:
            y = uy + t
            if y >= hp:
                return big
            return cdown[y, x] - uy
        y = uy - t
        if y < 0:
            return big
        y2 = cup[y, x]
        return big if y2 < 0 else uy - y2
    y = uy + o[1] * k
    if y < 0 or y >= hp:
        return big
    if o[2] == 1:
        x = ux + t
        if x >= wp:
            return big
        return cright[y, x] - ux
    x = ux - t
    if x < 0:
        return big
    x2 = cleft[y, x]
    return big if x2 < 0 else ux - x2


@njit(cache=True, inline="always")
def _focal_sum(e: np.ndarray, x: float, y: float) -> float:
    return np.hypot(x - e[0], y - e[1]) + np.hypot(x - e[2], y - e[3])


@njit(cache=True)
def _inside_any(ell: np.ndarray, e_idx: np.ndarray, x: float, y: float) -> bool:
    for m in range(e_idx.shape[0]):
        e = ell[e_idx[m]]
        if _focal_sum(e, x, y) <= e[4]:
            return True
    return False


@njit(cache=True)
def _chord_meets(
    ell: np.ndarray,
    e_idx: np.ndarray,
    ux: int,
    uy: int,
    o: np.ndarray,
    k: int,
    tl: float,
    th: float,
) -> bool:
    """Whether the chord t in [tl, th] of lattice line k meets one of the ellipses.

    The sum of distances to the foci is convex along the chord's line; its minimum on the
    line is where the segment from one focus to the other (reflected across the line when
    both are on one side) crosses it, so the minimum on the chord is at that point clamped.
    """
    px = ux + o[0] * k
    py = uy + o[1] * k
    bx = float(o[2])
    by = float(o[3])
    nx = -by
    ny = bx
    for m in range(e_idx.shape[0]):
        e = ell[e_idx[m]]
        ax_ = e[0] - px
        ay_ = e[1] - py
        cx_ = e[2] - px
        cy_ = e[3] - py
        da = abs(ax_ * nx + ay_ * ny)
        dc = abs(cx_ * nx + cy_ * ny)
        ta = ax_ * bx + ay_ * by
        tc = cx_ * bx + cy_ * by
        tm = ta if da + dc == 0.0 else ta + (tc - ta) * da / (da + dc)
        tm = min(max(tm, tl), th)
        if _focal_sum(e, px + bx * tm, py + by * tm) <= e[4]:
            return True
    return False


@njit(cache=True)
def _sweep_octant(
    occ: np.ndarray,
    tables: tuple[np.ndarray, ...],
    quad: np.ndarray,
    corners: np.ndarray,
    i: int,
    o: np.ndarray,
    skip_diagonal: bool,
    axis_only: bool,
    only_later: bool,
    kmax: int,
    ell: np.ndarray,
    e_idx: np.ndarray,
    out: np.ndarray,
    n_out: int,
    cur: np.ndarray,
    nxt: np.ndarray,
) -> tuple[np.ndarray, int, np.ndarray, np.ndarray]:
    """Append to ``out`` the corners visible from corner i within octant ``o`` (j > i only
    when ``only_later``).

    ``axis_only`` sweeps only the octant's axis ray (slope 0).  When ``e_idx`` is not empty,
    the sweep is clipped to the union of the ellipses ``ell[e_idx]`` (rows: focus a, focus b,
    bound on the sum of distances): an interval dies once its column chord misses them all
    (a ray leaves a convex set once), and only corners inside one of them are returned.
    """
    cid, pdown, pup, pright, pleft, cdown, cup, cright, cleft, area = tables
    ux = corners[i, 0]
    uy = corners[i, 1]
    s = FIXED_SCALE
    clip = e_idx.shape[0] > 0
    # a stack of intervals still to walk: (lo num, lo den, hi num, hi den, next column k)
    stack = cur
    stack[0, 0], stack[0, 1], stack[0, 2], stack[0, 3] = 0, 1, 0 if axis_only else 1, 1
    stack[0, 4] = 1
    n_stack = 1
    while n_stack > 0:
        n_stack -= 1
        ln, ld, hn, hd, k = (
            stack[n_stack, 0],
            stack[n_stack, 1],
            stack[n_stack, 2],
            stack[n_stack, 3],
            stack[n_stack, 4],
        )
        jump = 8
        while k <= kmax:
            if clip and not _chord_meets(ell, e_idx, ux, uy, o, k, ln / ld * k, hn / hd * k):
                break
            # skip columns whose wedge (with a pixel of margin) is empty: nothing there can
            # block a ray, and no lattice point there is a corner
            while jump >= 2 and k + jump - 1 <= kmax:
                ke = k + jump - 1
                ta = (ln * (k - 1)) // ld - 1
                tb = _ceildiv(hn * ke, hd)
                if _local_empty(area, ux, uy, o, k - 1, ke + 1, ta, tb):
                    break
                jump //= 2
            if jump >= 2 and k + jump - 1 <= kmax:
                k += jump
                jump = min(jump * 2, 1024)
                continue
            jump = max(jump, 2)
            n_pieces = 0
            if ln * hd == hn * ld:
                # one exact ray: blocked by a pixel interior, a seam (slope 0) or a pinch point
                blocked = False
                if ln == 0:
                    blocked = _local_occ(occ, ux, uy, o, k, 0) and _local_occ(occ, ux, uy, o, k, -1)
                else:
                    t0 = (ln * (k - 1)) // ld
                    t1 = _ceildiv(ln * k, ld) - 1
                    for t in range(t0, t1 + 1):
                        # the ray meets the open pixel interior iff t < s k and t + 1 > s (k - 1)
                        if t * ld < ln * k and (t + 1) * ld > ln * (k - 1):
                            if _local_occ(occ, ux, uy, o, k, t):
                                blocked = True
                                break
                if not blocked and (ln * k) % ld == 0:
                    if _pinch_local(occ, ux, uy, o, k, (ln * k) // ld):
                        blocked = True
                if not blocked:
                    nxt[0, 0], nxt[0, 1], nxt[0, 2], nxt[0, 3] = ln, ld, hn, hd
                    n_pieces = 1
            else:
                # rows of column k that the wedge [lo, hi] passes through
                t0 = (ln * (k - 1)) // ld
                t1 = _ceildiv(hn * k, hd) - 1
                cl_n, cl_d = ln, ld  # start of the piece still open
                alive = True
                t = t0
                while alive:
                    t = _next_occ(occ, pdown, pup, pright, pleft, ux, uy, o, k, t)
                    if t > t1:
                        break
                    ta = t
                    while t + 1 <= t1 and _local_occ(occ, ux, uy, o, k, t + 1):
                        t += 1
                    tb = t
                    t += 1
                    bl_n, bl_d = ta, k  # the run blocks the open interval (bl, bh)
                    bh_n, bh_d = tb + 1, k - 1
                    if not _lt(bl_n, bl_d, cl_n, cl_d):  # cl <= bl: the piece [cl, min(bl, hi)]
                        if _lt(bl_n, bl_d, hn, hd):
                            en, ed = bl_n, bl_d
                        else:
                            en, ed = hn, hd
                        nxt = _grow(nxt, n_pieces)
                        nxt[n_pieces, 0], nxt[n_pieces, 1] = cl_n, cl_d
                        nxt[n_pieces, 2], nxt[n_pieces, 3] = en, ed
                        n_pieces += 1
                    if _lt(cl_n, cl_d, bh_n, bh_d):
                        cl_n, cl_d = bh_n, bh_d
                    if _lt(hn, hd, cl_n, cl_d):
                        alive = False
                if alive:
                    nxt = _grow(nxt, n_pieces)
                    nxt[n_pieces, 0], nxt[n_pieces, 1] = cl_n, cl_d
                    nxt[n_pieces, 2], nxt[n_pieces, 3] = hn, hd
                    n_pieces += 1
            # candidate corners on lattice line k inside the surviving pieces
            for q in range(n_pieces):
                pl_n, pl_d, ph_n, ph_d = nxt[q, 0], nxt[q, 1], nxt[q, 2], nxt[q, 3]
                ta = _ceildiv(pl_n * k, pl_d)
                tb = (ph_n * k) // ph_d
                if tb > k:
                    tb = k
                if skip_diagonal and tb == k:
                    tb = k - 1
                t = ta
                while True:
                    t = _next_corner(cdown, cup, cright, cleft, ux, uy, o, k, t)
                    if t > tb:
                        break
                    x = ux + o[0] * k + o[2] * t
                    y = uy + o[1] * k + o[3] * t
                    j = cid[y, x]
                    tt = t
                    t += 1
                    if j == i or (only_later and j < i):
                        continue
                    dx = x - ux
                    dy = y - uy
                    if dx * dy * quad[j, 0] * quad[j, 1] > 0:
                        continue  # not taut at j
                    if clip and not _inside_any(ell, e_idx, float(x), float(y)):
                        continue
                    if tt * pl_d == pl_n * k or tt * ph_d == ph_n * k:
                        free = segment_free_fixed(occ, ux * s, uy * s, x * s, y * s)
                    else:
                        # strictly inside an open interval: no occupied interior, no seam on
                        # the way; only a pinch point at a lattice point between can block it
                        g = _gcd(tt, k)
                        sk = k // g
                        st = tt // g
                        free = True
                        for m in range(1, g):
                            if _pinch_local(occ, ux, uy, o, m * sk, m * st):
                                free = False
                                break
                    if free:
                        out = _grow(out, n_out)
                        out[n_out, 0] = i
                        out[n_out, 1] = j
                        n_out += 1
            if n_pieces == 0:
                break
            # walk on with the first piece; the others wait on the stack
            for q in range(1, n_pieces):
                stack = _grow(stack, n_stack)
                stack[n_stack, 0], stack[n_stack, 1] = nxt[q, 0], nxt[q, 1]
                stack[n_stack, 2], stack[n_stack, 3] = nxt[q, 2], nxt[q, 3]
                stack[n_stack, 4] = k + 1
                n_stack += 1
            ln, ld, hn, hd = nxt[0, 0], nxt[0, 1], nxt[0, 2], nxt[0, 3]
            k += 1
    return out, n_out, stack, nxt


@njit(cache=True, nogil=True)
def corner_edges_sweep(
    occ: np.ndarray,
    tables: tuple[np.ndarray, ...],
    corners: np.ndarray,
    quad: np.ndarray,
    order: np.ndarray,
    ell: np.ndarray,
    e_ptr: np.ndarray,
    e_idx: np.ndarray,
) -> np.ndarray:
    """Taut visible edges ``(i, j)``, ``i < j``, from the corners ``order``.

    Corners are indexed in row-major order, so every j > i lies in the lower half-plane of i
    (or to its right on its row): each corner sweeps only that half of its two taut quadrants
    and each edge is found once, from its first corner.  Unclipped (``e_ptr`` all zero), the
    result is exactly the edges that testing every pair gives; clipped to ellipses
    (``e_idx[e_ptr[n]:e_ptr[n + 1]]`` for ``order[n]``), it is those with both ends in one.
    Returns an ``(E, 2)`` int64 array.
    """
    hgt = occ.shape[0] + 1
    wid = occ.shape[1] + 1
    out = np.empty((1024, 2), dtype=np.int64)
    cur = np.empty((16, 5), dtype=np.int64)
    nxt = np.empty((16, 5), dtype=np.int64)
    n_out = 0
    octs = _OCTANTS
    for n in range(order.shape[0]):
        i = order[n]
        mine = e_idx[e_ptr[n] : e_ptr[n + 1]]
        ux = corners[i, 0]
        uy = corners[i, 1]
        sx = quad[i, 0]
        sy = quad[i, 1]
        # the taut quadrant that opens downwards (y+): x sign qx
        qx = sx if sy == -1 else -sx
        for oi in range(8):
            o = octs[oi]
            oqx = o[0] + o[2]
            oqy = o[1] + o[3]
            if oqy == 1 and oqx == qx:
                axis_only = False
            elif qx == -1 and o[0] == 1 and o[3] == -1:
                axis_only = True  # the +x ray lies in the other taut quadrant
            else:
                continue
            skip_diag = o[0] == 0  # the second octant of a quadrant skips the diagonal
            if o[0] == 1:
                kmax = wid - 1 - ux
            elif o[0] == -1:
                kmax = ux
            elif o[1] == 1:
                kmax = hgt - 1 - uy
            else:
                kmax = uy
            out, n_out, cur, nxt = _sweep_octant(
                occ,
                tables,
                quad,
                corners,
                i,
                o,
                skip_diag,
                axis_only,
                True,
                kmax,
                ell,
                mine,
                out,
                n_out,
                cur,
                nxt,
            )
    return out[:n_out].copy()


@njit(cache=True)
def _kmax(o: np.ndarray, ux: int, uy: int, hgt: int, wid: int) -> int:
    if o[0] == 1:
        return wid - 1 - ux
    if o[0] == -1:
        return ux
    if o[1] == 1:
        return hgt - 1 - uy
    return uy


@njit(cache=True)
def corner_successors(
    occ: np.ndarray,
    tables: tuple[np.ndarray, ...],
    corners: np.ndarray,
    quad: np.ndarray,
    i: int,
    ell: np.ndarray,
    e_idx: np.ndarray,
    out: np.ndarray,
    cur: np.ndarray,
    nxt: np.ndarray,
) -> tuple[np.ndarray, int, np.ndarray, np.ndarray]:
    """Every corner j that corner i sees along a taut edge, in both taut quadrants.

    Clipped to the ellipses ``ell[e_idx]`` when ``e_idx`` is not empty.  The corners are
    ``out[:n, 1]`` for the returned ``n``.
    """
    hgt = occ.shape[0] + 1
    wid = occ.shape[1] + 1
    ux = corners[i, 0]
    uy = corners[i, 1]
    sx = quad[i, 0]
    sy = quad[i, 1]
    n_out = 0
    for oi in range(8):
        o = _OCTANTS[oi]
        if (o[0] + o[2]) * (o[1] + o[3]) * sx * sy > 0:
            continue
        out, n_out, cur, nxt = _sweep_octant(
            occ,
            tables,
            quad,
            corners,
            i,
            o,
            o[0] == 0,
            False,
            False,
            _kmax(o, ux, uy, hgt, wid),
            ell,
            e_idx,
            out,
            n_out,
            cur,
            nxt,
        )
    return out, n_out, cur, nxt
