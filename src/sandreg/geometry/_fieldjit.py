"""Kernel of :func:`sandreg.geometry.fields.geodesic_field`: a C function
(``src/csrc/field.c``) called through :mod:`sandreg._native`, which releases the GIL."""

from __future__ import annotations

from typing import Any

import numpy as np

from sandreg._native import I64, INT, PTR, contiguous, fn
from sandreg.geometry.grid import as_grid, buf, check

_field = fn("sr_field_from_sources", INT, PTR, I64, I64, PTR, PTR, I64, PTR, PTR, PTR, I64, I64)


def _written(a: Any, dtype: Any, shape: tuple[int, int], name: str) -> np.ndarray:
    """``a``, an array the kernel writes: a writeable C-contiguous ``dtype`` ``shape`` one."""
    if not (
        isinstance(a, np.ndarray)
        and a.dtype == dtype
        and a.shape == shape
        and a.flags.c_contiguous
        and a.flags.writeable
    ):
        raise TypeError(f"{name} must be a writeable C-contiguous {np.dtype(dtype)} {shape} array")
    return a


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
    one of them wins here too, and then few others pass the test's bound.  ``out`` (float64)
    and ``winner`` (int64) are written in place.
    """
    g = as_grid(occ)
    h, w = g.shape
    fx = contiguous(src_fx, np.int64)
    if fx.ndim != 2 or fx.shape[1] != 2:
        raise ValueError(f"src_fx must be (N, 2), got {fx.shape}")
    d = contiguous(src_d, np.float64)
    if d.ndim != 1 or len(d) < len(fx):
        raise ValueError(f"need a distance per source: {d.shape} for {len(fx)}")
    up = contiguous(upper, np.float64)
    if up.shape != (h, w):
        raise ValueError(f"upper shape {up.shape} differs from the map's {(h, w)}")
    out = _written(out, np.float64, (h, w), "out")
    winner = _written(winner, np.int64, (h, w), "winner")
    r0, r1 = int(r0), int(r1)
    if r1 <= r0:
        return
    if not (0 <= r0 and r1 <= h):
        raise IndexError(f"rows [{r0}, {r1}) outside the map's {h}")
    status = _field(buf(g), h, w, buf(fx), buf(d), len(fx), buf(up), buf(out), buf(winner), r0, r1)
    check(status, "field_from_sources")
