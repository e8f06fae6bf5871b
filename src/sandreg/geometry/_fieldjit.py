"""Numba kernel of :func:`sandreg.geometry.fields.geodesic_field`."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sandreg.geometry._segjit import segment_free_fixed

_S = 65536  # sandreg.geometry.segments.FIXED_SCALE


@njit(cache=True, nogil=True)
def field_from_sources(
    occ: np.ndarray,
    src_fx: np.ndarray,
    src_d: np.ndarray,
    upper: np.ndarray,
    out: np.ndarray,
    winner: np.ndarray,
    r0: int,
    r1: int,
) -> None:
    """Rows ``r0:r1`` of ``out`` ``(H, W)``: for each free pixel centre x, min over the
    sources s that see x of ``src_d[s] + |x - s|`` (``winner``: that source's index); inf
    (-1) for occupied pixels and where no source sees x.  Row bands are independent, so
    threads may fill different bands of the same arrays (the GIL is released).

    ``src_fx`` ``(N, 2)`` fixed-point source points sorted by ``src_d`` (ascending, finite);
    ``upper`` ``(H, W)`` an upper bound on each pixel's value (a real path's length), which
    prunes the sight tests: a source is tested only when it would beat both the best value
    found and the bound.  The scan stops at the first source whose ``src_d`` alone reaches
    the best value, so the result is the minimum over every source that sees x.  The
    sources that won at the pixel's already computed neighbours are tried first: usually
    one of them wins here too, and then few others pass the test's bound.
    """
    w = occ.shape[1]
    n = src_fx.shape[0]
    sx = src_fx[:, 0].astype(np.float64) / _S
    sy = src_fx[:, 1].astype(np.float64) / _S
    hints = np.empty(4, dtype=np.int64)
    for r in range(r0, r1):
        for c in range(w):
            out[r, c] = np.inf
            winner[r, c] = -1
            if occ[r, c] or not math.isfinite(upper[r, c]):
                continue
            x, y = c + 0.5, r + 0.5
            xf, yf = c * _S + _S // 2, r * _S + _S // 2
            best = upper[r, c] * (1.0 + 1e-12) + 1e-9
            found = np.inf
            won = -1
            hints[0] = winner[r, c - 1] if c > 0 else -1
            hints[1] = winner[r - 1, c] if r > r0 else -1
            hints[2] = winner[r - 1, c - 1] if r > r0 and c > 0 else -1
            hints[3] = winner[r - 1, c + 1] if r > r0 and c + 1 < w else -1
            for j in range(4):
                h = hints[j]
                if h < 0:
                    continue
                val = src_d[h] + math.hypot(x - sx[h], y - sy[h])
                if val < best and segment_free_fixed(occ, src_fx[h, 0], src_fx[h, 1], xf, yf):
                    best = val
                    found = val
                    won = h
            for k in range(n):
                d = src_d[k]
                if d >= best:
                    break
                val = d + math.hypot(x - sx[k], y - sy[k])
                if val < best and segment_free_fixed(occ, src_fx[k, 0], src_fx[k, 1], xf, yf):
                    best = val
                    found = val
                    won = k
            out[r, c] = found
            winner[r, c] = won
