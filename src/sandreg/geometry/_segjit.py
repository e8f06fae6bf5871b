"""The numba kernels of :mod:`sandreg.geometry.segments` (fixed-point, exact).

Import them through :mod:`sandreg.geometry.segments` or :func:`sandreg._kernels.kernels`:
this module imports numba, which the ahead-of-time build lets small jobs skip.
"""

from __future__ import annotations

import numpy as np
from numba import njit

FIXED_SCALE = 65536
_S = FIXED_SCALE


@njit(cache=True)
def _occ(occ: np.ndarray, r: int, c: int) -> bool:
    if r < 0 or c < 0 or r >= occ.shape[0] or c >= occ.shape[1]:
        return True
    return occ[r, c]


@njit(cache=True)
def _ceildiv(a: int, b: int) -> int:
    return -((-a) // b)


@njit(cache=True)
def _pinch(occ: np.ndarray, r: int, c: int) -> bool:
    """True when lattice point (x=c, y=r) joins exactly two diagonal occupied pixels."""
    a = _occ(occ, r - 1, c - 1)
    b = _occ(occ, r - 1, c)
    d = _occ(occ, r, c - 1)
    e = _occ(occ, r, c)
    return (a and e and not b and not d) or (b and d and not a and not e)


@njit(cache=True)
def point_free_fixed(occ: np.ndarray, x: int, y: int) -> bool:
    """Exact point test on fixed-point coordinates."""
    on_x = x % _S == 0
    on_y = y % _S == 0
    c = x // _S
    r = y // _S
    if not on_x and not on_y:
        return not _occ(occ, r, c)
    if on_x and not on_y:
        return not (_occ(occ, r, c - 1) and _occ(occ, r, c))
    if on_y and not on_x:
        return not (_occ(occ, r - 1, c) and _occ(occ, r, c))
    a = _occ(occ, r - 1, c - 1)
    b = _occ(occ, r - 1, c)
    d = _occ(occ, r, c - 1)
    e = _occ(occ, r, c)
    if a and b and d and e:
        return False
    return not ((a and e and not b and not d) or (b and d and not a and not e))


@njit(cache=True)
def segment_free_fixed(occ: np.ndarray, x0: int, y0: int, x1: int, y1: int) -> bool:
    """Exact segment test on fixed-point coordinates (see the module docstring)."""
    if not point_free_fixed(occ, x0, y0) or not point_free_fixed(occ, x1, y1):
        return False
    if x0 == x1 and y0 == y1:
        return True
    if x0 > x1:
        x0, y0, x1, y1 = x1, y1, x0, y0
    dx = x1 - x0
    dy = y1 - y0
    if dx == 0:
        ylo = min(y0, y1)
        yhi = max(y0, y1)
        c = x0 // _S
        r0 = ylo // _S
        r1 = _ceildiv(yhi, _S) - 1
        if x0 % _S != 0:
            for r in range(r0, r1 + 1):
                if _occ(occ, r, c):
                    return False
        else:
            for r in range(r0, r1 + 1):
                if _occ(occ, r, c - 1) and _occ(occ, r, c):
                    return False
            for k in range(_ceildiv(ylo, _S), yhi // _S + 1):
                if _pinch(occ, k, c):
                    return False
        return True
    den = dx * _S
    base = y0 * dx
    c0 = x0 // _S
    c1 = _ceildiv(x1, _S) - 1
    for c in range(c0, c1 + 1):
        xa = max(c * _S, x0)
        xb = min((c + 1) * _S, x1)
        if dy == 0:
            if y0 % _S != 0:
                if _occ(occ, y0 // _S, c):
                    return False
            elif _occ(occ, y0 // _S - 1, c) and _occ(occ, y0 // _S, c):
                return False
        else:
            na = base + (xa - x0) * dy
            nb = base + (xb - x0) * dy
            lo = min(na, nb)
            hi = max(na, nb)
            for r in range(lo // den, _ceildiv(hi, den)):
                if _occ(occ, r, c):
                    return False
    # Lattice points on the closed segment lie on column boundaries x = k * S.
    for k in range(_ceildiv(x0, _S), x1 // _S + 1):
        n = base + (k * _S - x0) * dy
        if n % den == 0 and _pinch(occ, n // den, k):
            return False
    return True


@njit(cache=True)
def segments_free_fixed(occ: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Batch version: ``p``, ``q`` are ``(N, 2)`` int64 fixed-point arrays."""
    n = p.shape[0]
    out = np.empty(n, dtype=np.bool_)
    for i in range(n):
        out[i] = segment_free_fixed(occ, p[i, 0], p[i, 1], q[i, 0], q[i, 1])
    return out


@njit(cache=True)
def points_free_fixed(occ: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Batch point test: ``p`` is ``(N, 2)`` int64 fixed point."""
    n = p.shape[0]
    out = np.empty(n, dtype=np.bool_)
    for i in range(n):
        out[i] = point_free_fixed(occ, p[i, 0], p[i, 1])
    return out
