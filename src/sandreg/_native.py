"""The compiled kernels of the exact geometry and the planners, called through ctypes.

They are C functions (``src/csrc``) built into the extension ``sandreg._lib``
(``SANDREG_NATIVE_LIB`` may name another build of it, for development).  Each
wrapper here takes NumPy arrays, makes them C-contiguous of the kernel's dtype (a copy only
when they are not), passes their buffers and shapes, and turns variable-length outputs into
arrays.  ctypes releases the GIL for the length of every call, so kernels run in parallel
on threads.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import importlib.util
import os
from collections.abc import Iterator
from typing import Any

import numpy as np
from numpy.typing import NDArray

I64 = ctypes.c_int64
F64 = ctypes.c_double
PTR = ctypes.c_void_p
INT = ctypes.c_int


def _load() -> ctypes.CDLL:
    path = os.environ.get("SANDREG_NATIVE_LIB")
    if not path:
        spec = importlib.util.find_spec("sandreg._lib")
        if spec is None or spec.origin is None:
            raise ImportError(
                "sandreg's native kernels (sandreg._lib) are not built: reinstall sandreg "
                "(pip install . builds them; it needs a C compiler)"
            )
        path = spec.origin
    return ctypes.CDLL(path)


_LIB = _load()


class _Fn:
    """A kernel of the library, its C signature declared, resolved at its first call."""

    def __init__(self, name: str, restype: Any, argtypes: tuple[Any, ...]) -> None:
        self.name, self.restype, self.argtypes = name, restype, argtypes
        self._f: Any = None

    def __call__(self, *args: Any) -> Any:
        f = self._f
        if f is None:
            f = getattr(_LIB, self.name)
            f.restype, f.argtypes = self.restype, self.argtypes
            self._f = f
        return f(*args)


def fn(name: str, restype: Any, *argtypes: Any) -> _Fn:
    return _Fn(name, restype, argtypes)


def grid_arg(occ: NDArray[np.bool_]) -> tuple[NDArray[np.bool_], int, int, int]:
    """``(grid, pointer, h, w)``: a C-contiguous bool copy of ``occ`` only when needed; keep
    ``grid`` alive for the length of the call."""
    g = np.ascontiguousarray(occ, dtype=np.bool_)
    if g.ndim != 2:
        raise ValueError(f"occupancy must be 2-D, got shape {g.shape}")
    return g, g.ctypes.data, g.shape[0], g.shape[1]


def contiguous(a: Any, dtype: Any) -> NDArray[Any]:
    """``a`` as a C-contiguous array of ``dtype`` (a copy only when it is not one)."""
    return np.ascontiguousarray(a, dtype=dtype)


def take(ptr: ctypes.c_void_p, n: int, dtype: Any, shape: tuple[int, ...]) -> NDArray[Any]:
    """Copy ``n`` items at ``ptr`` (malloc'd by a kernel) into an array and free them."""
    if not ptr.value:
        return np.empty(shape, dtype=dtype)
    try:
        buf = (ctypes.c_char * (n * np.dtype(dtype).itemsize)).from_address(ptr.value)
        return np.frombuffer(buf, dtype=dtype, count=n).reshape(shape).copy()
    finally:
        _sr_free(ptr)


_sr_free = fn("sr_free", None, PTR)

# --- segments ------------------------------------------------------------------------------
_point_free = fn("sr_point_free_fixed", INT, PTR, I64, I64, I64, I64)
_segment_free = fn("sr_segment_free_fixed", INT, PTR, I64, I64, I64, I64, I64, I64)
_segments_free = fn("sr_segments_free_fixed", None, PTR, I64, I64, PTR, PTR, I64, PTR)
_points_free = fn("sr_points_free_fixed", None, PTR, I64, I64, PTR, I64, PTR)


def point_free_fixed(occ: NDArray[np.bool_], x: int, y: int) -> bool:
    _g, p, h, w = grid_arg(occ)
    return bool(_point_free(p, h, w, int(x), int(y)))


def segment_free_fixed(occ: NDArray[np.bool_], x0: int, y0: int, x1: int, y1: int) -> bool:
    _g, p, h, w = grid_arg(occ)
    return bool(_segment_free(p, h, w, int(x0), int(y0), int(x1), int(y1)))


def segments_free_fixed(
    occ: NDArray[np.bool_], p: NDArray[np.int64], q: NDArray[np.int64]
) -> NDArray[np.bool_]:
    _g, gp, h, w = grid_arg(occ)
    p, q = contiguous(p, np.int64).reshape(-1, 2), contiguous(q, np.int64).reshape(-1, 2)
    out = np.empty(len(p), dtype=np.bool_)
    _segments_free(gp, h, w, p.ctypes.data, q.ctypes.data, len(p), out.ctypes.data)
    return out


def points_free_fixed(occ: NDArray[np.bool_], p: NDArray[np.int64]) -> NDArray[np.bool_]:
    _g, gp, h, w = grid_arg(occ)
    p = contiguous(p, np.int64).reshape(-1, 2)
    out = np.empty(len(p), dtype=np.bool_)
    _points_free(gp, h, w, p.ctypes.data, len(p), out.ctypes.data)
    return out


# --- the exact oracle: tables, sweep, searches ---------------------------------------------
_build_tables = fn("sr_build_tables", INT, PTR, I64, I64, PTR, I64, PTR)
_corner_edges_sweep = fn(
    "sr_corner_edges_sweep", I64, PTR, I64, I64, PTR, PTR, PTR, PTR, I64, PTR, PTR, PTR, PTR
)
_query_edges = fn("sr_query_edges", I64, PTR, I64, I64, PTR, PTR, PTR, PTR, I64, PTR)
_dijkstra = fn("sr_dijkstra", INT, PTR, I64, PTR, PTR, I64, PTR, I64, PTR, PTR)
_astar = fn("sr_astar", I64, PTR, I64, I64, PTR, PTR, I64, PTR, PTR, PTR, PTR, I64, PTR, PTR, PTR)
_free_components = fn("sr_free_components", INT, PTR, I64, I64, PTR)

Tables = tuple[NDArray[np.int32], ...]
"""The 10 jump tables of :func:`build_tables`."""


def _tables_arg(tables: Tables) -> Any:
    if len(tables) != 10 or any(t.dtype != np.int32 or not t.flags.c_contiguous for t in tables):
        raise ValueError("tables must be the 10 int32 arrays of build_tables")
    return (PTR * 10)(*(t.ctypes.data for t in tables))


def _nomem(what: str) -> MemoryError:
    return MemoryError(f"out of memory in the native {what}")


def build_tables(occ: NDArray[np.bool_], corners: NDArray[np.int64]) -> Tables:
    """Jump tables: the next occupied pixel and the next corner along every grid line.

    ``pdown[r, c]`` is the first occupied row >= r in column c (H when none), ``pup`` the last
    <= r (-1), ``pright``/``pleft`` the same along rows; ``cdown``/``cup``/``cright``/``cleft``
    do it for corners on the lattice lines, ``cid`` maps a lattice point to its corner, and
    ``area`` is the summed-area table of occupied pixels.  Returns ``(cid, pdown, pup,
    pright, pleft, cdown, cup, cright, cleft, area)``.
    """
    _g, gp, h, w = grid_arg(occ)
    c = contiguous(corners, np.int64).reshape(-1, 2)
    lattice = (h + 1, w + 1)
    shapes = [lattice, *[(h, w)] * 4, *[lattice] * 4, lattice]
    tables = tuple(np.empty(s, dtype=np.int32) for s in shapes)
    if not _build_tables(gp, h, w, c.ctypes.data, len(c), _tables_arg(tables)):
        raise _nomem("jump tables")
    return tables


def corner_edges_sweep(
    occ: NDArray[np.bool_],
    tables: Tables,
    corners: NDArray[np.int64],
    quad: NDArray[np.int64],
    order: NDArray[np.int64],
    ell: NDArray[np.float64],
    e_ptr: NDArray[np.int64],
    e_idx: NDArray[np.int64],
) -> NDArray[np.int64]:
    """Taut visible edges ``(i, j)``, ``i < j``, from the corners ``order`` (the octant sweep
    of :mod:`sandreg.geometry.sweep`), clipped to the ellipses ``ell[e_idx[e_ptr[n]:e_ptr[n +
    1]]]`` for ``order[n]``; unclipped where ``e_ptr`` is all zero.  ``(E, 2)`` int64."""
    _g, gp, h, w = grid_arg(occ)
    c = contiguous(corners, np.int64)
    q = contiguous(quad, np.int64)
    o = contiguous(order, np.int64)
    el = contiguous(ell, np.float64)
    ep = contiguous(e_ptr, np.int64)
    ei = contiguous(e_idx, np.int64)
    if len(ep) != len(o) + 1:
        raise ValueError("e_ptr must have one more entry than order")
    out = PTR()
    n = _corner_edges_sweep(
        gp, h, w, _tables_arg(tables), c.ctypes.data, q.ctypes.data, o.ctypes.data, len(o),
        el.ctypes.data, ep.ctypes.data, ei.ctypes.data, ctypes.byref(out),
    )  # fmt: skip
    if n < 0:
        raise _nomem("visibility sweep")
    return take(out, 2 * n, np.int64, (n, 2))


def query_edges(
    occ: NDArray[np.bool_],
    corners: NDArray[np.int64],
    quad: NDArray[np.int64],
    pt: NDArray[np.int64],
    cand: NDArray[np.int64],
) -> NDArray[np.int64]:
    """The corners of ``cand`` that the fixed-point point ``pt`` sees (taut at the corner)."""
    _g, gp, h, w = grid_arg(occ)
    c = contiguous(corners, np.int64)
    q = contiguous(quad, np.int64)
    p = contiguous(pt, np.int64)
    cd = contiguous(cand, np.int64)
    out = np.empty(len(cd), dtype=np.int64)
    n = _query_edges(
        gp, h, w, c.ctypes.data, q.ctypes.data, p.ctypes.data, cd.ctypes.data, len(cd),
        out.ctypes.data,
    )  # fmt: skip
    return out[:n].copy()


def dijkstra(
    indptr: NDArray[np.int64],
    indices: NDArray[np.int64],
    weights: NDArray[np.float64],
    source: int,
    targets: NDArray[np.int64],
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Dijkstra from ``source`` over a CSR graph with a binary heap; stops once every target
    is settled.  Returns ``(dist, pred)``."""
    ip = contiguous(indptr, np.int64)
    ix = contiguous(indices, np.int64)
    wt = contiguous(weights, np.float64)
    tg = contiguous(targets, np.int64)
    n = len(ip) - 1
    dist = np.empty(n, dtype=np.float64)
    pred = np.empty(n, dtype=np.int64)
    ok = _dijkstra(
        ip.ctypes.data, n, ix.ctypes.data, wt.ctypes.data, int(source), tg.ctypes.data,
        len(tg), dist.ctypes.data, pred.ctypes.data,
    )  # fmt: skip
    if not ok:
        raise _nomem("Dijkstra")
    return dist, pred


def astar(
    occ: NDArray[np.bool_],
    tables: Tables,
    corners: NDArray[np.int64],
    quad: NDArray[np.int64],
    a_fx: NDArray[np.int64],
    b_fx: NDArray[np.int64],
    ell: NDArray[np.float64],
    max_expansions: int,
) -> tuple[float, NDArray[np.int64], int]:
    """A* from point a to point b over the corners inside the ellipse ``ell[0]``.

    Returns the length (``inf`` when b is not reached inside the ellipse, ``nan`` when
    ``max_expansions`` ran out first), the path as node ids (corners; -1 for a, -2 for b)
    and the expansions.
    """
    _g, gp, h, w = grid_arg(occ)
    c = contiguous(corners, np.int64)
    q = contiguous(quad, np.int64)
    a = contiguous(a_fx, np.int64)
    b = contiguous(b_fx, np.int64)
    el = contiguous(ell, np.float64)
    length = ctypes.c_double()
    expanded = ctypes.c_int64()
    path = PTR()
    n = _astar(
        gp, h, w, _tables_arg(tables), c.ctypes.data, len(c), q.ctypes.data, a.ctypes.data,
        b.ctypes.data, el.ctypes.data, int(max_expansions), ctypes.byref(length),
        ctypes.byref(path), ctypes.byref(expanded),
    )  # fmt: skip
    if n < 0:
        raise _nomem("A*")
    return length.value, take(path, n, np.int64, (n,)), expanded.value


_lattice_corners = fn("sr_lattice_corners", I64, PTR, I64, I64, PTR, PTR, PTR, I64, I64, PTR)
_graph_csr = fn("sr_graph_csr", INT, PTR, I64, PTR, I64, PTR, PTR, PTR)
_ws_new = fn("sr_ws_new", PTR, I64)
_ws_free = fn("sr_ws_free", None, PTR)
_graph_search = fn(
    "sr_graph_search", I64, PTR, PTR, PTR, PTR, PTR, PTR, PTR, I64, PTR, PTR, PTR, PTR, I64, PTR,
    I64, PTR, PTR, PTR, PTR, PTR,
)  # fmt: skip


def lattice_corners(
    occ: NDArray[np.bool_],
    tables: Tables,
    corners: NDArray[np.int64],
    quad: NDArray[np.int64],
    x: int,
    y: int,
) -> NDArray[np.int64]:
    """The corners that the lattice point ``(x, y)`` (integer grid point) sees, taut at the
    corner, each once: an octant sweep from the point (the edges of :func:`query_edges` over
    every corner, as a set)."""
    _g, gp, h, w = grid_arg(occ)
    c = contiguous(corners, np.int64)
    q = contiguous(quad, np.int64)
    out = PTR()
    n = _lattice_corners(
        gp, h, w, _tables_arg(tables), c.ctypes.data, q.ctypes.data, int(x), int(y),
        ctypes.byref(out),
    )  # fmt: skip
    if n < 0:
        raise _nomem("point sweep")
    return take(out, n, np.int64, (n,))


def graph_csr(
    corners: NDArray[np.int64], edges: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
    """``(indptr, indices, weights)``: the undirected CSR adjacency of the corners from the
    ``(E, 2)`` edges, weighted by Euclidean length."""
    c = contiguous(corners, np.int64)
    e = contiguous(edges, np.int64).reshape(-1, 2)
    v = len(c)
    indptr = np.empty(v + 1, dtype=np.int64)
    indices = np.empty(2 * len(e), dtype=np.int64)
    weights = np.empty(2 * len(e), dtype=np.float64)
    ok = _graph_csr(
        c.ctypes.data, v, e.ctypes.data, len(e), indptr.ctypes.data, indices.ctypes.data,
        weights.ctypes.data,
    )  # fmt: skip
    if not ok:
        raise _nomem("graph adjacency")
    return indptr, indices, weights


class SearchWorkspace:
    """The node arrays of one thread's searches on a graph of ``n`` corners (kept between
    searches; a search costs what it visits, not the graph's size)."""

    def __init__(self, n: int) -> None:
        self._ptr = _ws_new(int(n))
        if not self._ptr:
            raise _nomem("search workspace")

    def __del__(self) -> None:
        ptr, self._ptr = getattr(self, "_ptr", None), None
        if ptr:
            _ws_free(ptr)


def graph_search(
    ws: SearchWorkspace,
    csr: tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]],
    corners: NDArray[np.int64],
    source: tuple[NDArray[np.int64], NDArray[np.float64]],
    t_ptr: NDArray[np.int64],
    t_ids: NDArray[np.int64],
    t_d: NDArray[np.float64],
    direct: NDArray[np.float64],
    goal_xy: NDArray[np.float64] | None,
    max_relax: int,
) -> tuple[NDArray[np.float64], NDArray[np.int64], list[NDArray[np.int64]], int, bool]:
    """Shortest paths from a point to ``len(direct)`` target points over the corner graph:
    A* toward ``goal_xy`` for one target, else Dijkstra.

    The source sees the corners ``source[0]`` at distances ``source[1]``; target ``t`` sees
    ``t_ids[t_ptr[t]:t_ptr[t + 1]]`` at ``t_d``; ``direct[t]`` is the straight distance when
    the segment is free (else inf).  Returns the lengths (inf: unreachable), the last corner
    of each path (-1: straight), each path's corners, the edge relaxations, and whether the
    search finished within ``max_relax`` relaxations (when not, nothing else is valid).
    """
    indptr, indices, weights = csr
    s_ids, s_d = source
    nt = len(direct)
    lengths = np.empty(nt, dtype=np.float64)
    last = np.empty(nt, dtype=np.int64)
    path = PTR()
    path_len = I64()
    done = INT()
    gxy = None if goal_xy is None else contiguous(goal_xy, np.float64)
    relax = _graph_search(
        ws._ptr, indptr.ctypes.data, indices.ctypes.data, weights.ctypes.data,
        corners.ctypes.data, s_ids.ctypes.data, s_d.ctypes.data, len(s_ids), t_ptr.ctypes.data,
        t_ids.ctypes.data, t_d.ctypes.data, direct.ctypes.data, nt,
        None if gxy is None else gxy.ctypes.data, int(max_relax), lengths.ctypes.data,
        last.ctypes.data, ctypes.byref(path), ctypes.byref(path_len), ctypes.byref(done),
    )  # fmt: skip
    if relax < 0:
        raise _nomem("graph search")
    if not done.value:
        return lengths, last, [], int(relax), False
    flat = take(path, int(path_len.value), np.int64, (int(path_len.value),))
    paths = []
    pos = 0
    for _ in range(nt):
        cnt = int(flat[pos])
        paths.append(flat[pos + 1 : pos + 1 + cnt])
        pos += cnt + 1
    return lengths, last, paths, int(relax), True


def free_components(occ: NDArray[np.bool_]) -> NDArray[np.int64]:
    """4-connected labels of the free pixels (-1 on obstacles), ``(H, W)`` int64."""
    _g, gp, h, w = grid_arg(occ)
    label = np.empty((h, w), dtype=np.int64)
    if not _free_components(gp, h, w, label.ctypes.data):
        raise _nomem("component labelling")
    return label


# --- signals ----------------------------------------------------------------------------------
class _StackT(ctypes.Structure):
    _fields_ = [
        ("ss_sp", ctypes.c_void_p),
        ("ss_flags", ctypes.c_int),
        ("ss_size", ctypes.c_size_t),
    ]


@contextlib.contextmanager
def keep_signal_stack() -> Iterator[None]:
    """Put back the calling thread's alternate signal stack as it was before the block.

    Some libraries (OpenVINO's CPU plugin, while it compiles a graph) install an alternate
    signal stack on the calling thread and free its memory later; the next signal handled
    on that thread (Ctrl-C, SIGTERM) then runs on freed memory and the process dies of
    SIGSEGV instead of stopping cleanly.
    """
    libc = _libc()
    if libc is None:
        yield
        return
    saved = _StackT()
    have = libc.sigaltstack(None, ctypes.byref(saved)) == 0
    try:
        yield
    finally:
        if have:
            saved.ss_flags &= ~1  # SS_ONSTACK is reported, never set
            libc.sigaltstack(ctypes.byref(saved), None)


@functools.cache
def _libc() -> Any:
    if os.name != "posix":
        return None
    try:
        libc = ctypes.CDLL(None)
        libc.sigaltstack.argtypes = (ctypes.c_void_p, ctypes.c_void_p)
        libc.sigaltstack.restype = ctypes.c_int
        return libc
    except (OSError, AttributeError):
        return None
