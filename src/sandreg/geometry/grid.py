"""Grid search over free pixel centres: the one place of the move rule, the connectivity of
free pixels, the cost of a move, and the searches built on them.

**Moves.** A grid path steps from a free pixel to a free one of its 8 neighbours, a
diagonal step only where both pixels beside it are free too (no corner cutting); a step
of length 1 or sqrt 2.  :data:`MOVES` and :func:`moves` state the rule on whole arrays,
the C kernels (``src/csrc/grid.c``, ``move_ok``) per pixel; the tests hold them equal.
:func:`moves` with ``neighbours=4`` gives its straight steps alone.

**Connectivity.** A diagonal step's two side pixels join its ends 4-connected, so the
pixels a grid path joins are the 4-connected components of the free pixels
(:func:`components`), with either neighbourhood.

**Costs.** A step costs its length times the mean of its two pixels' costs
(:func:`move_cost`); without costs, its length.

**Searches.** :func:`masked_astar` (costs 1 inside a mask and a penalty outside) and
:func:`grid_distances` (lengths from one pixel to all) are C kernels called through
:mod:`sandreg._native`, which releases the GIL for each call.  :func:`shortest_cells`
is SciPy's Dijkstra on :func:`sparse_graph`, for the callers whose paths have always been
SciPy's (:func:`sandreg.geometry.paths.grid_path`,
:func:`sandreg.geometry.regions.connect_region`): among equally cheap grid paths (they
abound) the two heaps pick different ones, and those paths are part of the planners'
outputs.  The costs and the lengths are the same.

**Bands.** :func:`band_level`, :func:`pair_band_levels` and :func:`draw_bands` are the
kernels of :class:`sandreg.geometry.regions.BandLevels`: 4-connected flood fills, the same
components.

The kernels' arrays are made C-contiguous of their dtypes (a copy only when they are not);
the arrays a kernel writes (``out``) must already be so.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Iterable
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sandreg import _native
from sandreg._native import F64, I64, INT, PTR, contiguous, fn, take

if TYPE_CHECKING:
    from scipy.sparse import csr_matrix

SQRT2 = math.sqrt(2.0)
"""The length of a diagonal step (the C kernels' ``SQRT2``, the same double)."""

MOVES: tuple[tuple[int, int, float], ...] = (
    (0, 1, 1.0),
    (1, 0, 1.0),
    (1, 1, SQRT2),
    (1, -1, SQRT2),
)
"""The steps ``(dr, dc, length)`` of a grid path, one of each opposite pair (a step joins
its two pixels both ways): the first two are the 4-connected ones."""


class Move(NamedTuple):
    """One step ``(dr, dc)`` of ``length``, and the ``(H, W)`` mask ``ok`` of the pixels
    that may take it (to the pixel ``(r + dr, c + dc)``)."""

    dr: int
    dc: int
    length: float
    ok: NDArray[np.bool_]


def moves(free: NDArray[np.bool_], neighbours: int = 8) -> list[Move]:
    """The steps of :data:`MOVES` (its first two for ``neighbours=4``) with the pixels of
    the ``(H, W)`` grid ``free`` that may take them: both pixels free and, for a diagonal
    step, both pixels beside it free."""
    if neighbours not in (4, 8):
        raise ValueError(f"neighbours must be 4 or 8, got {neighbours}")
    free = np.asarray(free, dtype=bool)
    h, w = free.shape
    out = []
    for dr, dc, length in MOVES[: neighbours // 2]:
        r1, c0, c1 = h - dr, max(0, -dc), w - max(0, dc)
        ok = np.zeros((h, w), dtype=bool)
        a = ok[:r1, c0:c1]
        np.logical_and(free[:r1, c0:c1], free[dr:, c0 + dc : c1 + dc], out=a)
        if dr and dc:  # no corner cutting
            a &= free[dr:, c0:c1] & free[:r1, c0 + dc : c1 + dc]
        out.append(Move(dr, dc, length, ok))
    return out


def components(free: NDArray[np.bool_]) -> NDArray[np.int64]:
    """``(H, W)`` labels of the components of the free pixels that grid paths join
    (4-connected; the module docstring says why that is the 8-neighbour rule's too), -1
    elsewhere."""
    return _native.free_components(np.ascontiguousarray(~np.asarray(free, dtype=bool)))


def cells_at(free: NDArray[np.bool_], point: ArrayLike) -> list[int]:
    """The free pixels (flat indices) whose closed square holds the point ``(x, y)``, by
    row then column: the pixel it lies in, or on a pixel edge or corner each free one
    there.  Empty when there is none (a grid path cannot start there)."""
    free = np.asarray(free, dtype=bool)
    h, w = free.shape
    p = np.asarray(point, dtype=np.float64)
    x, y = float(p[0]), float(p[1])
    cols = {math.floor(x)} | ({int(x) - 1} if x == int(x) else set())
    rows = {math.floor(y)} | ({int(y) - 1} if y == int(y) else set())
    return [
        r * w + c
        for r in sorted(rows)
        for c in sorted(cols)
        if 0 <= r < h and 0 <= c < w and free[r, c]
    ]


def move_cost(length: float, cost_u: Any, cost_v: Any) -> Any:
    """The cost of a step of ``length`` between pixels of costs ``cost_u`` and ``cost_v``
    (numbers or arrays, in their dtype): the length times their mean, evaluated as
    :func:`masked_astar` does (``length * 0.5 * (cost_u + cost_v)``)."""
    return length * 0.5 * (cost_u + cost_v)


def sparse_graph(
    shape: tuple[int, int], steps: Iterable[Move], cost: ArrayLike | None = None
) -> csr_matrix:
    """The grid as a SciPy sparse graph of ``H * W`` nodes: an edge from each pixel ``u``
    that may take a step to ``u + dr * W + dc``, weighted by the step's length, or with
    ``cost`` (one per pixel, ``(H, W)`` or flat) by :func:`move_cost`.  Each step appears
    once, so search it undirected (``dijkstra(graph, directed=False)``).

    ``steps`` are :func:`moves`' or a caller's own rule's, in the same form."""
    from scipy.sparse import coo_matrix

    h, w = shape
    c = None if cost is None else np.asarray(cost).reshape(-1)
    src, dst, weights = [], [], []
    for step in steps:
        rows, cols = np.nonzero(step.ok)
        u = rows * w + cols
        v = u + step.dr * w + step.dc
        src.append(u)
        dst.append(v)
        weights.append(
            np.full(len(u), step.length) if c is None else move_cost(step.length, c[u], c[v])
        )
    n = h * w
    return coo_matrix(
        (np.concatenate(weights), (np.concatenate(src), np.concatenate(dst))), shape=(n, n)
    ).tocsr()


def shortest_cells(
    free: NDArray[np.bool_],
    source: int,
    target: int,
    *,
    neighbours: int = 8,
    cost: ArrayLike | None = None,
) -> NDArray[np.int64] | None:
    """A cheapest grid path from pixel ``source`` to pixel ``target`` (flat indices of
    ``free`` ``(H, W)``, both ends included), or None when they are not joined: SciPy's
    Dijkstra on :func:`sparse_graph` of :func:`moves` (``cost`` as there)."""
    from scipy.sparse.csgraph import dijkstra

    free = np.asarray(free, dtype=bool)
    n = free.size
    source, target = _index(source, n, "source"), _index(target, n, "target")
    graph = sparse_graph(free.shape, moves(free, neighbours), cost)
    dist, pred = dijkstra(graph, directed=False, indices=source, return_predecessors=True)
    if not np.isfinite(dist[target]):
        return None
    chain = [target]
    while chain[-1] != source:
        chain.append(int(pred[chain[-1]]))
    return np.array(chain[::-1], dtype=np.int64)


# --- the C kernels -------------------------------------------------------------------------

MAX_BUCKETS = 1 << 20
"""Scores of this many steps or more count as +inf in the bands' search: no real distance
comes near (2^20 half pixels is 500,000 px), and each level costs a bucket's memory."""

_masked_astar = fn(
    "sr_masked_astar", INT, PTR, PTR, I64, I64, F64, I64, I64, F64, PTR, PTR, PTR, PTR, I64,
    PTR, PTR,
)  # fmt: skip
_grid_distances = fn("sr_grid_distances", INT, PTR, I64, I64, I64, PTR)
_band_level = fn(
    "sr_band_level", INT, PTR, I64, I64, PTR, PTR, I64, I64, PTR, I64, PTR, I64, PTR, I64,
    PTR, I64, F64, F64, PTR, PTR, I64, PTR,
)  # fmt: skip
_pair_band_levels = fn(
    "sr_pair_band_levels", INT, PTR, I64, I64, PTR, I64, I64, I64, PTR, PTR, I64, PTR, PTR,
    I64, PTR, PTR, PTR, I64, PTR, I64, F64, PTR, PTR, PTR, I64, I64, PTR, PTR, I64,
)  # fmt: skip
_draw_bands = fn("sr_draw_bands", INT, PTR, I64, I64, I64, PTR, PTR, PTR, PTR, I64, I64)

_view = (ctypes.c_char * 0).from_buffer


def buf(a: Any) -> Any:
    """A ctypes argument that passes the buffer of ``a`` (C-contiguous): a view of a
    writeable one, several times cheaper than ``a.ctypes.data``, which read-only ones take."""
    try:
        return _view(a)
    except (TypeError, ValueError, BufferError):
        return a.ctypes.data


def as_grid(a: Any) -> NDArray[np.bool_]:
    """``a`` as a C-contiguous 2-D bool grid (:func:`sandreg._native.grid_arg`'s checks,
    without its pointer, which :func:`buf` passes for less)."""
    g = contiguous(a, np.bool_)
    if g.ndim != 2:
        raise ValueError(f"occupancy must be 2-D, got shape {g.shape}")
    return g


def check(status: int, what: str) -> None:
    """Raise for a kernel's status: -1 out of memory, -2 an index out of range."""
    if status == -1:
        raise MemoryError(f"{what} ran out of memory")
    if status == -2:
        raise IndexError(f"{what}: an index is out of range")
    if status != 0:
        raise RuntimeError(f"{what} failed ({status})")


def _written(a: Any, dtype: Any, name: str) -> NDArray[Any]:
    """``a``, an array the kernel writes: it must be C-contiguous and writeable, of ``dtype``."""
    if not (
        isinstance(a, np.ndarray)
        and a.dtype == dtype
        and a.flags.c_contiguous
        and a.flags.writeable
    ):
        raise TypeError(f"{name} must be a writeable C-contiguous {np.dtype(dtype)} array")
    return a


def _index(i: int, n: int, name: str) -> int:
    i = int(i)
    if not 0 <= i < n:
        raise IndexError(f"{name} {i} out of range [0, {n})")
    return i


def _sized(a: Any, dtype: Any, size: int, name: str, scratch: bool = False) -> NDArray[Any]:
    """``a`` as C-contiguous ``dtype`` of ``size`` items; a ``scratch`` one (the kernel
    writes it, and leaves it as it found it) copied when it is read-only."""
    a = contiguous(a, dtype)
    if a.size != size:
        raise ValueError(f"{name} must hold {size} items, got {a.size}")
    return a.copy() if scratch and not a.flags.writeable else a


def _work(work: Any, n: int) -> NDArray[np.int64]:
    work = contiguous(work, np.int64)
    if work.ndim != 2 or work.shape[0] != 3 or work.shape[1] < n:
        raise ValueError(f"work must be (3, >= {n}) int64, got {work.shape}")
    return work if work.flags.writeable else work.copy()


def _field_covers(shape: tuple[int, ...], factor: int, h: int, w: int) -> None:
    """A field of ``shape`` gives each cell of an ``(h, w)`` grid a value at ``factor``."""
    rows, cols = shape
    if factor < 1 or not (
        rows * cols >= h * w
        if factor == 1
        else (-(-h // factor) <= rows and -(-w // factor) <= cols)
    ):
        raise ValueError(f"a field {shape} at factor {factor} does not cover the grid {(h, w)}")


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

    The moves are the module's (a diagonal move needs both pixels beside it free); a move
    costs :func:`move_cost` of its two pixels' factors: 1 inside ``inside``, ``penalty``
    (>= 1) outside.
    The heuristic is ``greed`` times the octile distance to ``goal``, or, when ``heuristic``
    is not empty, ``greed`` times ``heuristic[v]``: the free-space grid distance from each
    pixel to ``goal`` (:func:`grid_distances`), which no path that pays factors >= 1 beats,
    and which prunes every pixel that cannot reach the goal (inf).  With ``greed`` 1 either
    is admissible and consistent, so the path is a cheapest one; the exact distances make
    the search expand little more than the path when the region holds the free-space
    shortest path.  The binary heap breaks ties the same way on every run.

    ``g`` (``H * W`` float64, all inf), ``closed`` (``H * W`` bool, all False) and ``parent``
    (``H * W`` int64, any values: read only where ``g`` was set) are scratch buffers, reused
    across calls on one map: the pixels a search touched are reset on return, so a call
    costs what it explores, not the map's size.
    """
    fr = as_grid(free)
    h, w = fr.shape
    inside = contiguous(inside, np.bool_)
    if inside.shape != fr.shape:
        raise ValueError(f"inside shape {inside.shape} differs from free's {fr.shape}")
    n = h * w
    start, goal = _index(start, n, "start"), _index(goal, n, "goal")
    g = _sized(g, np.float64, n, "g", scratch=True)
    closed = _sized(closed, np.bool_, n, "closed", scratch=True)
    parent = _sized(parent, np.int64, n, "parent", scratch=True)
    heuristic = contiguous(heuristic, np.float64)
    if heuristic.size not in (0, n):
        raise ValueError(f"heuristic must be empty or hold {n} values, got {heuristic.size}")
    ptr, count = PTR(), I64()
    status = _masked_astar(
        buf(fr), buf(inside), h, w, float(penalty), start, goal, float(greed), buf(g),
        buf(closed), buf(parent), buf(heuristic), heuristic.size, ctypes.byref(ptr),
        ctypes.byref(count),
    )  # fmt: skip
    check(status, "masked_astar")
    return take(ptr, count.value, np.int64, (count.value,))


def grid_distances(free: np.ndarray, source: int) -> np.ndarray:
    """Shortest distances from ``source`` over free pixel centres (8 neighbours, no corner
    cutting, a move costs its length): ``(H * W,)``, inf where unreachable.

    Dijkstra with buckets of width 1 (Dial's algorithm): every move costs at least the
    bucket width, so a pixel settled from bucket ``k`` only ever improves pixels of buckets
    ``k + 1`` and ``k + 2``, and the order within a bucket does not matter: the distances are
    exact, without a heap's log factor.  The moves are the module's, as :func:`masked_astar`'s.
    """
    fr = as_grid(free)
    h, w = fr.shape
    source = _index(source, h * w, "source")
    dist = np.empty(h * w, dtype=np.float64)
    check(_grid_distances(buf(fr), h, w, source, buf(dist)), "grid_distances")
    return dist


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
    (aiming at ``aims[b]``), the floor ``floors[p]``.  Inf for a goal with no source.

    ``fields`` ``(G, R, C)`` float32 (each value covering ``factor`` x ``factor`` cells of
    ``free``), ``targets`` ``(G, H, W)`` bool, ``out`` float64 (written in place); the
    scratch ``mark`` and ``work`` as :func:`band_level`'s."""
    fr = as_grid(free)
    h, w = fr.shape
    n = h * w
    factor, lo, hi = int(factor), int(lo), int(hi)
    fields = contiguous(fields, np.float32)
    if fields.ndim != 3:
        raise ValueError(f"fields must be (G, R, C), got {fields.shape}")
    _field_covers(fields.shape[1:], factor, h, w)
    targets = contiguous(targets, np.bool_)
    if targets.ndim != 3 or targets.shape[1:] != (h, w):
        raise ValueError(f"targets must be (G, {h}, {w}), got {targets.shape}")
    ia, ib = contiguous(ia, np.int64), contiguous(ib, np.int64)
    thr_ptr, thr = contiguous(thr_ptr, np.int64), contiguous(thr, np.int64)
    src_ptr, src = contiguous(src_ptr, np.int64), contiguous(src, np.int64)
    aims, floors = contiguous(aims, np.int64), contiguous(floors, np.float64)
    out = _written(out, np.float64, "out")
    which = contiguous(which, np.int64)
    mark = _sized(mark, np.int8, n, "mark", scratch=True)
    work = _work(work, n)
    if hi <= lo:
        return
    if not (0 <= lo and hi <= len(which)):
        raise IndexError(f"[{lo}, {hi}) is not a range of which ({len(which)})")
    n_pairs = min(len(ia), len(ib), len(floors), len(out))
    n_goals = min(len(fields), len(targets), len(aims), len(thr_ptr) - 1, len(src_ptr) - 1)
    status = _pair_band_levels(
        buf(fr), h, w, buf(fields), fields.shape[1], fields.shape[2], factor, buf(ia), buf(ib),
        n_pairs, buf(thr_ptr), buf(thr), thr.size, buf(targets), buf(src_ptr), buf(src),
        src.size, buf(aims), n_goals, float(step), buf(floors), buf(out), buf(which), lo, hi,
        buf(mark), buf(work), work.shape[1],
    )  # fmt: skip
    check(status, "pair_band_levels")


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
    ``levels[p]``, else 0, for ``lo <= p < hi``; ``out`` ``(K, R, C)`` uint8, written in
    place."""
    fields = contiguous(fields, np.float32)
    if fields.ndim != 3:
        raise ValueError(f"fields must be (G, R, C), got {fields.shape}")
    out = _written(out, np.uint8, "out")
    if out.ndim != 3 or out.shape[1:] != fields.shape[1:]:
        raise ValueError(f"out must be (K, {fields.shape[1]}, {fields.shape[2]}), got {out.shape}")
    lo, hi = int(lo), int(hi)
    if hi <= lo:
        return
    ia, ib = contiguous(ia, np.int64), contiguous(ib, np.int64)
    levels = contiguous(levels, np.float64)
    if not (0 <= lo and hi <= min(len(ia), len(ib), len(levels), len(out))):
        raise IndexError(f"[{lo}, {hi}) is not a range of the pairs")
    status = _draw_bands(
        buf(fields), fields.shape[0], fields.shape[1], fields.shape[2], buf(ia), buf(ib),
        buf(levels), buf(out), lo, hi,
    )  # fmt: skip
    check(status, "draw_bands")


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
    fr = as_grid(free)
    h, w = fr.shape
    n = h * w
    factor = int(factor)
    fa, fb = contiguous(fa, np.float32), contiguous(fb, np.float32)
    if fa.ndim != 2 or fb.shape != fa.shape:
        raise ValueError(f"need two (R, C) fields of one shape, got {fa.shape}, {fb.shape}")
    _field_covers(fa.shape, factor, h, w)
    ta, tb = contiguous(through_a, np.int64), contiguous(through_b, np.int64)
    sources = contiguous(sources, np.int64)
    targets = _sized(targets, np.bool_, n, "targets")
    mark = _sized(mark, np.int8, n, "mark", scratch=True)
    work = _work(work, n)
    res = F64()
    status = _band_level(
        buf(fr), h, w, buf(fa), buf(fb), fa.shape[1], factor, buf(ta), ta.size, buf(tb),
        tb.size, buf(sources), sources.size, buf(targets), int(aim), float(step), float(floor),
        buf(mark), buf(work), work.shape[1], ctypes.byref(res),
    )  # fmt: skip
    check(status, "band_level")
    return float(res.value)
