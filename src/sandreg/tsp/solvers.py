"""Closed tours over a weight matrix, behind one function: :func:`solve_tour`.

Methods (see :func:`list_tour_methods`):

* ``lkh`` — Lin-Kernighan-Helsgaun through ``elkai`` (the paper's solver, the default).
  LKH is free for academic and non-commercial use only.
* ``exact`` — Held-Karp dynamic programming, optimal, for at most 13 goals.
* ``fast-tsp`` — the MIT-licensed ``fast-tsp`` local search (exact up to 20 nodes; it takes
  16-bit weights, so lengths are resolved to about 1/4 of 65535 of the longest edge).

All return a closed tour that starts and ends at goal 0.  The matrix is symmetrised
(``(W + W.T) / 2``) first: the paper's problem is a symmetric TSP, and ``elkai`` would
otherwise silently switch to its far slower asymmetric solver.  ``inf`` (or NaN) marks a
missing edge; tours avoid missing edges whenever they can.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sandreg.errors import OptionError
from sandreg.registry import Registry

MAX_EXACT_GOALS = 13
# LKH multiplies every weight by its PRECISION (100) into a C int: keep entries near 1e7.
_LKH_MAX_ENTRY = 10_000_000


@dataclass(frozen=True)
class Tour:
    """A closed tour: ``order[0] == order[-1] == 0``; ``cost`` from the original weights."""

    order: list[int]
    cost: float
    method: str


TourSolver = Callable[[NDArray[np.float64]], list[int]]
TOUR_METHODS: Registry[TourSolver] = Registry("tour method")
register_tour_method = TOUR_METHODS.register
list_tour_methods = TOUR_METHODS.names


def _prepare(weights: ArrayLike) -> NDArray[np.float64]:
    w = np.array(weights, dtype=np.float64)
    if w.ndim != 2 or w.shape[0] != w.shape[1]:
        raise ValueError(f"weights must be a square (M, M) matrix, got shape {w.shape}")
    if w.shape[0] < 2:
        raise ValueError(f"a tour needs at least 2 goals, got {w.shape[0]}")
    w = np.where(np.isnan(w), np.inf, w)
    if np.any(w < 0):
        raise ValueError("weights must be non-negative")
    w = 0.5 * (w + w.T)
    np.fill_diagonal(w, 0.0)
    return w


def _integer_matrix(
    w: NDArray[np.float64], *, max_entry: int | None = None, max_scale: float = 1000.0
) -> NDArray[np.int64]:
    """Scale to integers (about 1000 units per pixel) for the integer solvers.

    By default a missing edge costs more than any tour of finite edges, and no entry exceeds
    ``_LKH_MAX_ENTRY`` (LKH scales weights by 100 internally; larger ones overflow).
    With ``max_entry`` (fast-tsp takes 16-bit weights) a missing edge costs
    ``max_entry`` and the longest finite edge a quarter of it.
    """
    m = len(w)
    finite = np.isfinite(w)
    max_finite = max(float(w[finite].max()) if finite.any() else 1.0, 1e-9)
    if max_entry is None:
        missing = _LKH_MAX_ENTRY
        scale = min(max_scale, (missing - 1) / ((m + 1) * max_finite))
    else:
        missing = max_entry
        scale = min(max_scale, (max_entry // 4) / max_finite)
    out = np.where(finite, np.rint(w * scale), missing).astype(np.int64)
    np.fill_diagonal(out, 0)
    return out


def tour_cost(weights: ArrayLike, order: list[int]) -> float:
    """Sum of ``weights[order[k], order[k+1]]`` along a closed order (symmetrised weights)."""
    w = _prepare(weights)
    return float(sum(w[a, b] for a, b in itertools.pairwise(order)))


def _canonical(cycle: list[int]) -> list[int]:
    """Rotate a cycle to start at 0, close it, and orient it so that order[1] < order[-2]."""
    cyc = [int(v) for v in cycle]
    if len(cyc) > 1 and cyc[0] == cyc[-1]:
        cyc = cyc[:-1]
    k = cyc.index(0)
    cyc = cyc[k:] + cyc[:k]
    if len(cyc) > 2 and cyc[1] > cyc[-1]:
        cyc = [0, *cyc[1:][::-1]]
    return [*cyc, 0]


@register_tour_method("lkh")
def _solve_lkh(w: NDArray[np.float64]) -> list[int]:
    import elkai

    m = len(w)
    if m <= 3:
        return list(range(m))
    # elkai accepts only Python ints/floats, rounds to integers, and needs n >= 3.
    matrix = _integer_matrix(w).tolist()
    return list(elkai.DistanceMatrix(matrix).solve_tsp(runs=10))


@register_tour_method("fast-tsp")
def _solve_fast_tsp(w: NDArray[np.float64]) -> list[int]:
    import fast_tsp

    m = len(w)
    if m <= 3:
        return list(range(m))
    matrix = _integer_matrix(w, max_entry=65535).tolist()
    return list(fast_tsp.find_tour(matrix, duration_seconds=0.2, stop_when_converged=True))


@register_tour_method("exact")
def _solve_exact(w: NDArray[np.float64]) -> list[int]:
    """Held-Karp over subsets of goals 1..M-1 (vectorised over subsets)."""
    m = len(w)
    if m > MAX_EXACT_GOALS:
        raise OptionError(
            f"tour method 'exact' handles at most {MAX_EXACT_GOALS} goals, got {m} "
            "(use lkh or fast-tsp)"
        )
    if m <= 3:
        return list(range(m))
    n = m - 1  # cities 1..m-1 are bits 0..n-1
    big = np.where(np.isfinite(w), w, 1e18)
    full = 1 << n
    cost = np.full((full, n), np.inf)
    parent = np.full((full, n), -1, dtype=np.int64)
    for j in range(n):
        cost[1 << j, j] = big[0, j + 1]
    masks = np.arange(full)
    popcount = np.array([bin(s).count("1") for s in range(full)])
    for size in range(2, n + 1):
        subset = masks[popcount == size]
        for j in range(n):
            has_j = subset[(subset >> j) & 1 == 1]
            prev = has_j ^ (1 << j)
            # cost[prev, k] + big[k+1, j+1] for every k in prev
            cand = cost[prev] + big[1:, j + 1][None, :]
            cand[:, j] = np.inf
            best = np.argmin(cand, axis=1)
            cost[has_j, j] = cand[np.arange(len(has_j)), best]
            parent[has_j, j] = best
    final = cost[full - 1] + big[1:, 0]
    j = int(np.argmin(final))
    order = []
    s = full - 1
    while j >= 0:
        order.append(j + 1)
        pj = int(parent[s, j])
        s ^= 1 << j
        j = pj
    return [0, *order[::-1]]


def solve_tour(weights: ArrayLike, method: str = "lkh") -> Tour:
    """Solve the closed tour over an ``(M, M)`` weight matrix, starting at goal 0.

    Args:
        weights: non-negative weights; ``inf`` marks a missing edge.  Symmetrised first.
        method: one of :func:`list_tour_methods`.

    Returns:
        A :class:`Tour` whose ``order`` starts and ends at 0 and visits every goal once.

    Example:
        >>> solve_tour([[0, 1, 2], [1, 0, 1], [2, 1, 0]]).order
        [0, 1, 2, 0]
    """
    solver = TOUR_METHODS.get(method)
    w = _prepare(weights)
    order = _canonical(solver(w))
    if sorted(order[:-1]) != list(range(len(w))):  # pragma: no cover - solver contract
        raise RuntimeError(f"tour solver {method!r} returned an invalid tour {order}")
    return Tour(
        order=order, cost=float(sum(w[a, b] for a, b in itertools.pairwise(order))), method=method
    )


@dataclass(frozen=True)
class RouteEnds:
    """Where a route over the nodes of a weight matrix begins and ends.

    Attributes:
        start: the node it starts at.
        end: the node it ends at (it may be ``start``); None: any node (an open route).
        closed: return to ``start`` (a depot tour; ``end`` must then be None or ``start``).
    """

    start: int
    end: int | None = None
    closed: bool = True

    def __post_init__(self) -> None:
        if self.closed and self.end not in (None, self.start):
            raise ValueError("a closed route ends where it starts")


def solve_route(weights: ArrayLike, method: str = "lkh", ends: RouteEnds | None = None) -> Tour:
    """The shortest route through every node with fixed ends, by ``method``.

    Without ``ends``: :func:`solve_tour`.  A closed route (a depot tour) is the closed tour
    read from ``ends.start``.  An open route from ``start`` to ``end`` (or to any node) is
    solved as a closed tour over one more node ``d``, joined by zero-cost edges to
    ``start`` and ``end`` (to ``start`` only, and by equal-cost edges to every other node,
    when the end is free), which every tour passes through between them: the usual
    fixed-node transformation.  ``exact`` solves fixed ends directly (Held-Karp over paths),
    so it stays optimal.

    Returns:
        A :class:`Tour` whose ``order`` starts at ``ends.start``; it ends there when closed,
        else at ``ends.end`` (or wherever the shortest route ends); ``cost`` is the route's
        (no return leg for an open route).
    """
    if ends is None:
        return solve_tour(weights, method)
    solver = TOUR_METHODS.get(method)
    w = _prepare(weights)
    m = len(w)
    s, e = ends.start, ends.end
    for v in (s, e):
        if v is not None and not 0 <= v < m:
            raise ValueError(f"route end {v} is not a node of the {m} x {m} matrix")
    if ends.closed or e == s:
        order = _canonical(solver(w))
        cyc = order[:-1]
        k = cyc.index(s)
        order = [*cyc[k:], *cyc[:k], s]
    elif method == "exact":
        order = _exact_path(w, s, e)
    else:
        order = _open_by_dummy(solver, w, s, e)
    if sorted(set(order)) != list(range(m)):  # pragma: no cover - solver contract
        raise RuntimeError(f"route solver {method!r} returned an invalid route {order}")
    cost = float(sum(w[a, b] for a, b in itertools.pairwise(order)))
    return Tour(order=order, cost=cost, method=method)


def _open_by_dummy(solver: TourSolver, w: NDArray[np.float64], s: int, e: int | None) -> list[int]:
    """An open route from ``s`` (to ``e``, or anywhere) through a dummy node (module doc)."""
    m = len(w)
    big = np.full((m + 1, m + 1), np.inf)
    big[:m, :m] = w
    d = m
    big[d, d] = 0.0
    if e is not None:
        big[d, s] = big[s, d] = big[d, e] = big[e, d] = 0.0
    else:
        # every tour leaves d by one edge to s (free) and one to its last node: the latter
        # costs the same for every node, and a tour avoiding s at d would pay it twice
        finite = w[np.isfinite(w)]
        level = float(finite.sum()) + 1.0 if len(finite) else 1.0
        big[d, :m] = big[:m, d] = level
        big[d, s] = big[s, d] = 0.0
    cyc = _canonical(solver(big))[:-1]
    k = cyc.index(d)
    cyc = cyc[k + 1 :] + cyc[:k]  # the route, d removed, one of its two directions
    if cyc[0] != s:
        cyc = cyc[::-1]
    if cyc[0] != s or (e is not None and cyc[-1] != e):  # d did not sit between the ends
        raise ValueError("no route joins the fixed ends through every node")
    return cyc


def _exact_path(w: NDArray[np.float64], s: int, e: int | None) -> list[int]:
    """Held-Karp over Hamiltonian paths from ``s`` (to ``e``, or to any node)."""
    m = len(w)
    if m > MAX_EXACT_GOALS + 1:
        raise OptionError(
            f"tour method 'exact' handles at most {MAX_EXACT_GOALS} goals, got {m} "
            "(use lkh or fast-tsp)"
        )
    others = [v for v in range(m) if v != s]
    n = len(others)
    big = np.where(np.isfinite(w), w, 1e18)
    full = 1 << n
    cost = np.full((full, n), np.inf)
    parent = np.full((full, n), -1, dtype=np.int64)
    idx = np.array(others)
    for j in range(n):
        cost[1 << j, j] = big[s, others[j]]
    masks = np.arange(full)
    popcount = np.array([bin(x).count("1") for x in range(full)])
    sub = big[np.ix_(idx, idx)]
    for size in range(2, n + 1):
        subset = masks[popcount == size]
        for j in range(n):
            has_j = subset[(subset >> j) & 1 == 1]
            prev = has_j ^ (1 << j)
            cand = cost[prev] + sub[:, j][None, :]
            cand[:, j] = np.inf
            best = np.argmin(cand, axis=1)
            cost[has_j, j] = cand[np.arange(len(has_j)), best]
            parent[has_j, j] = best
    if n == 0:
        return [s]
    if e is not None:
        j = others.index(e)
    else:
        j = int(np.argmin(cost[full - 1]))
    order = []
    mask = full - 1
    while j >= 0:
        order.append(others[j])
        pj = int(parent[mask, j])
        mask ^= 1 << j
        j = pj
    return [s, *order[::-1]]
