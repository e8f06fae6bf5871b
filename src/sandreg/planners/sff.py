"""Space-filling forest (Janos, Vonasek, Penicka, RA-L 2021), the paper's SFF baseline.

One tree per goal, all growing at once from a frontier of open nodes.  Each iteration
(one sample of the shared budget) takes a random open node and tries a new node at distance
``step_size`` in a random direction; it is accepted when the point and the edge are free and
no existing node of any tree lies closer than ``min_spacing`` (the forest fills space rather
than crowding).  A node that fails ``max_failures`` times is closed; when every node is
closed, the whole frontier is reopened, so the forest keeps growing (into space it had given
up on) until the budget is spent, and the message says how often.  When a new node comes
within ``connect_distance`` of a node of another tree and the segment between them is free,
an edge between the two goals is recorded with its cost, keeping the cheapest per pair.

Pairs never connected directly are routed through other goals' trees (shortest paths over
the recorded goal graph) where possible, else reported as missing.  Then the LKH tour, and
the legs taken from the trees.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sandreg._native import F64, I64, PTR, contiguous, fn, grid_arg
from sandreg.geometry.segments import FIXED_SCALE
from sandreg.maps.occupancy import OccupancyMap
from sandreg.planners.base import Forest, TourResult, assemble_tour, register_planner, stitch
from sandreg.planners.rrt import MAX_SAMPLES, _buf
from sandreg.tsp import RouteEnds, solve_route
from sandreg.tsp.solvers import TOUR_METHODS

_c_sff_grow = fn(
    "sr_sff_grow",
    I64,
    *(PTR, I64, I64),  # occ, h, w
    *(PTR, I64),  # rand, its rows
    *(PTR, PTR, PTR, PTR, PTR, PTR, PTR),  # nodes, tree, parent, cost, fails, open_list, meta
    *(PTR, PTR, PTR, I64),  # edge_cost, edge_a, edge_b, their side
    *(F64, F64, F64, I64, I64),  # step, spacing, connect, max_failures, scale
)


def _sff_grow(
    occ: np.ndarray,
    rand: np.ndarray,
    nodes: np.ndarray,
    tree: np.ndarray,
    parent: np.ndarray,
    cost: np.ndarray,
    fails: np.ndarray,
    open_list: np.ndarray,
    meta: np.ndarray,
    edge_cost: np.ndarray,
    edge_a: np.ndarray,
    edge_b: np.ndarray,
    step: float,
    spacing: float,
    connect: float,
    max_failures: int,
    scale: int,
) -> int:
    """meta = [n_nodes, n_open, reopenings]; returns samples used.

    When every node is closed the frontier is reopened (all nodes, failure counts reset), so
    the forest keeps trying to grow until the budget is spent.
    """
    _g, gp, h, w = grid_arg(occ)
    rand = contiguous(rand, np.float64).reshape(-1, 2)
    m = len(edge_cost)
    forest = (nodes, tree, parent, cost, fails, open_list)
    # the C loop indexes unchecked: every sample may add a node
    if min(len(a) for a in forest) < int(meta[0]) + len(rand) or len(meta) < 3:
        raise ValueError("the forest arrays are too small for the samples")
    if not edge_cost.shape == edge_a.shape == edge_b.shape == (m, m):
        raise ValueError("edge_cost, edge_a and edge_b must all be (m, m)")
    return int(
        _c_sff_grow(
            gp,
            h,
            w,
            rand.ctypes.data,
            len(rand),
            _buf(nodes, np.float64, 2),
            _buf(tree, np.int64),
            _buf(parent, np.int64),
            _buf(cost, np.float64),
            _buf(fails, np.int64),
            _buf(open_list, np.int64),
            _buf(meta, np.int64),
            _buf(edge_cost, np.float64, 2, m),
            _buf(edge_a, np.int64, 2, m),
            _buf(edge_b, np.int64, 2, m),
            m,
            float(step),
            float(spacing),
            float(connect),
            int(max_failures),
            int(scale),
        )
    )


def _root_path(
    nodes: NDArray[np.float64], parent: NDArray[np.int64], k: int
) -> NDArray[np.float64]:
    chain = [k]
    while parent[chain[-1]] >= 0:
        chain.append(int(parent[chain[-1]]))
    return nodes[chain]  # from node k up to its goal


@register_planner("sff")
class SpaceFillingForest:
    """Args: max_samples (shared by all trees, 2000 in the paper), step_size (12 px),
    min_spacing (default step / 2), connect_distance (default 2 * step), max_failures (3, as
    in Janos et al.), tour_method.

    The defaults were chosen on the bundled scenarios: with step 8 px, or a spacing of 0.9 x
    step, the frontier died out (every open node closed) long before 2000 samples, which is
    why it is now reopened when that happens.
    """

    name = "sff"

    def __init__(
        self,
        max_samples: int = 2000,
        step_size: float = 12.0,
        min_spacing: float | None = None,
        connect_distance: float | None = None,
        max_failures: int = 3,
        tour_method: str = "lkh",
    ) -> None:
        if not 1 <= max_samples <= MAX_SAMPLES:
            raise ValueError(f"max_samples must be in [1, {MAX_SAMPLES:,}], got {max_samples}")
        for name, v in (
            ("step_size", step_size),
            ("min_spacing", min_spacing),
            ("connect_distance", connect_distance),
        ):
            if v is not None and not (v > 0 and math.isfinite(v)):
                raise ValueError(f"{name} must be a positive number, got {v}")
        if max_failures < 1:
            raise ValueError(f"max_failures must be >= 1, got {max_failures}")
        TOUR_METHODS.get(tour_method)
        self.max_samples = int(max_samples)
        self.step = float(step_size)
        self.spacing = float(min_spacing if min_spacing is not None else 0.5 * step_size)
        self.connect = float(connect_distance if connect_distance is not None else 2.0 * step_size)
        self.max_failures = int(max_failures)
        self.tour_method = tour_method

    def plan(
        self,
        occupancy: OccupancyMap,
        goals: NDArray[np.float64],
        *,
        rng: np.random.Generator,
        route: RouteEnds | None = None,
    ) -> TourResult:
        t0 = time.perf_counter()
        grown = self._grow(occupancy, goals, rng)
        weights, legs = _routes(grown)  # inf where no route through the forest exists
        t1 = time.perf_counter()
        tour = solve_route(weights, self.tour_method, route)
        t2 = time.perf_counter()
        timings = {"distances": t1 - t0, "tour": t2 - t1, "paths": 0.0}
        m = len(goals)
        direct = int(np.isfinite(grown.edge_cost[np.triu_indices(m, 1)]).sum())
        note = (
            f"{direct} of {m * (m - 1) // 2} pairs connected directly, {len(grown.nodes)} "
            f"nodes; stopped: budget of {self.max_samples} samples spent"
            + (
                f" (the frontier died and was reopened {grown.reopenings} times)"
                if grown.reopenings
                else ""
            )
        )
        res = assemble_tour(
            self.name, goals, weights, tour.order, legs, timings, samples=grown.samples, note=note
        )
        return res.replace(forest=Forest(grown.nodes, grown.parents))

    def _grow(
        self, occupancy: OccupancyMap, goals: NDArray[np.float64], rng: np.random.Generator
    ) -> _Grown:
        """One tree per goal, grown over the whole budget of samples."""
        m = len(goals)
        cap = m + self.max_samples
        nodes = np.zeros((cap, 2))
        nodes[:m] = np.round(goals * FIXED_SCALE) / FIXED_SCALE
        tree = np.full(cap, -1, dtype=np.int64)
        tree[:m] = np.arange(m)
        parent = np.full(cap, -1, dtype=np.int64)
        open_list = np.zeros(cap, dtype=np.int64)
        open_list[:m] = np.arange(m)
        meta = np.array([m, m, 0], dtype=np.int64)
        edge_cost, edge_a, edge_b = self._visible_pairs(occupancy, goals)
        used = _sff_grow(
            occupancy.occupied,
            rng.random((self.max_samples, 2)),
            nodes,
            tree,
            parent,
            np.zeros(cap),  # cost
            np.zeros(cap, dtype=np.int64),  # fails
            open_list,
            meta,
            edge_cost,
            edge_a,
            edge_b,
            self.step,
            self.spacing,
            self.connect,
            self.max_failures,
            FIXED_SCALE,
        )
        n = int(meta[0])
        return _Grown(nodes[:n], parent[:n], edge_cost, edge_a, edge_b, int(used), int(meta[2]))

    def _visible_pairs(
        self, occupancy: OccupancyMap, goals: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]:
        """The edges between goals that see each other within ``connect_distance``: they are
        connected from the start.  ``(M, M)`` costs (inf: none) and the nodes they join."""
        m = len(goals)
        edge_cost = np.full((m, m), np.inf)
        edge_a = np.full((m, m), -1, dtype=np.int64)
        edge_b = np.full((m, m), -1, dtype=np.int64)
        for i, j in itertools.combinations(range(m), 2):
            d = math.dist(goals[i], goals[j])
            if d <= self.connect and occupancy.segment_free(goals[i], goals[j]):
                edge_cost[i, j] = edge_cost[j, i] = d
                edge_a[i, j], edge_b[i, j], edge_a[j, i], edge_b[j, i] = i, j, j, i
        return edge_cost, edge_a, edge_b


@dataclass(frozen=True)
class _Grown:
    """A grown forest: ``nodes`` ``(N, 2)`` and ``parents`` ``(N,)`` (-1 at the goals), and
    per goal pair ``(M, M)`` the cheapest direct connection: ``edge_cost`` (inf where none)
    and the nodes it joins, ``edge_a`` in the first goal's tree and ``edge_b`` in the
    second's; ``samples`` used and how often the frontier was ``reopenings``."""

    nodes: NDArray[np.float64]
    parents: NDArray[np.int64]
    edge_cost: NDArray[np.float64]
    edge_a: NDArray[np.int64]
    edge_b: NDArray[np.int64]
    samples: int
    reopenings: int

    def direct_leg(self, a: int, b: int) -> NDArray[np.float64]:
        """Goal ``a`` to goal ``b`` through their trees and the edge that joins them."""
        u, v = int(self.edge_a[a, b]), int(self.edge_b[a, b])
        up = _root_path(self.nodes, self.parents, u)[::-1]
        return np.vstack([up, _root_path(self.nodes, self.parents, v)])


def _routes(
    grown: _Grown,
) -> tuple[NDArray[np.float64], dict[tuple[int, int], NDArray[np.float64]]]:
    """Pairs without a direct edge routed through other goals (Floyd-Warshall over the
    direct edges): the ``(M, M)`` route lengths (inf where none: reported, not filled) and
    the legs by goal pair ``(a, b)``, ``a < b``."""
    m = len(grown.edge_cost)
    dist = grown.edge_cost.copy()
    np.fill_diagonal(dist, 0.0)
    nxt = np.where(np.isfinite(dist), np.arange(m)[None, :], -1)
    for k in range(m):
        via = dist[:, k : k + 1] + dist[k : k + 1, :]
        better = via < dist
        dist = np.where(better, via, dist)
        nxt = np.where(better, nxt[:, k : k + 1], nxt)
    legs: dict[tuple[int, int], NDArray[np.float64]] = {}
    for a, b in itertools.combinations(range(m), 2):
        if not np.isfinite(dist[a, b]):
            continue
        hops, cur = [], a
        while cur != b:
            step = int(nxt[cur, b])
            hops.append(grown.direct_leg(cur, step))
            cur = step
        legs[(a, b)] = stitch(hops)
    return dist, legs
