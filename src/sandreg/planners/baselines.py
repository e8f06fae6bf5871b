"""The paper's multi-goal baselines (Sec. IV): all-pairs RRT*, Euclidean-order RRT*.

Both return the :class:`~sandreg.planners.base.TourResult` of every multi-goal planner.
"""

from __future__ import annotations

import itertools
import time

import numpy as np
from numpy.typing import NDArray

from sandreg.maps.occupancy import OccupancyMap
from sandreg.planners.base import LegRecord, TourResult, assemble_tour, register_planner
from sandreg.planners.rrt import Budget, PlanResult, RRTStar
from sandreg.tsp import RouteEnds, solve_route
from sandreg.tsp.solvers import TOUR_METHODS


class _RRTStarBaseline:
    """Shared configuration of the RRT*-based baselines."""

    def __init__(
        self,
        max_samples: int = 2000,
        step_size: float = 8.0,
        time_limit_s: float | None = None,
        tour_method: str = "lkh",
    ) -> None:
        self.budget = Budget(int(max_samples), time_limit_s)
        self.rrt = RRTStar(step_size=step_size)
        TOUR_METHODS.get(tour_method)  # an unknown name fails here, before any work
        self.tour_method = tour_method

    def _record(self, a: int, b: int, r: PlanResult) -> LegRecord:
        return LegRecord(
            a,
            b,
            cost=r.cost,
            raw_cost=r.cost,
            samples=r.samples,
            sampler=r.sampler,
            time_s=r.time_s,
        )


@register_planner("all-pairs-rrt-star")
class AllPairsRRTStar(_RRTStarBaseline):
    """RRT* for every one of the M(M-1)/2 pairs; the LKH tour on their costs; their paths.

    A pair RRT* did not connect has no weight (``inf``): the tour avoids it where it can,
    and the result says so (``complete_weights=False``, ``missing_pairs``).

    Args:
        max_samples: samples per pair (2000 in the paper).
        step_size: RRT* extension length (pixels).
        time_limit_s: optional time limit per pair.
        tour_method: tour solver.
    """

    name = "all-pairs-rrt-star"

    def plan(
        self,
        occupancy: OccupancyMap,
        goals: NDArray[np.float64],
        *,
        rng: np.random.Generator,
        route: RouteEnds | None = None,
    ) -> TourResult:
        m = len(goals)
        t0 = time.perf_counter()
        weights = np.full((m, m), np.inf)
        np.fill_diagonal(weights, 0.0)
        legs: dict[tuple[int, int], NDArray[np.float64]] = {}
        records: dict[tuple[int, int], LegRecord] = {}
        samples = 0
        for i, j in itertools.combinations(range(m), 2):
            r = self.rrt.plan(occupancy, goals[i], goals[j], rng=rng, budget=self.budget)
            samples += r.samples
            records[(i, j)] = self._record(i, j, r)  # kept for failed pairs too (cost inf)
            if r.success:
                weights[i, j] = weights[j, i] = r.cost
                legs[(i, j)] = r.path
        t1 = time.perf_counter()
        tour = solve_route(weights, self.tour_method, route)
        t2 = time.perf_counter()
        timings = {"distances": t1 - t0, "tour": t2 - t1, "paths": 0.0}
        return assemble_tour(
            self.name, goals, weights, tour.order, legs, timings, records=records, samples=samples
        )


@register_planner("euclidean-rrt-star")
class EuclideanRRTStar(_RRTStarBaseline):
    """The tour from straight-line distances, then M RRT* runs along it."""

    name = "euclidean-rrt-star"

    def plan(
        self,
        occupancy: OccupancyMap,
        goals: NDArray[np.float64],
        *,
        rng: np.random.Generator,
        route: RouteEnds | None = None,
    ) -> TourResult:
        t0 = time.perf_counter()
        weights = np.hypot(*(goals[:, None] - goals[None]).transpose(2, 0, 1))
        t1 = time.perf_counter()
        tour = solve_route(weights, self.tour_method, route)
        t2 = time.perf_counter()
        legs: dict[tuple[int, int], NDArray[np.float64]] = {}
        records: dict[tuple[int, int], LegRecord] = {}
        samples = 0
        for a, b in itertools.pairwise(tour.order):
            r = self.rrt.plan(occupancy, goals[a], goals[b], rng=rng, budget=self.budget)
            samples += r.samples
            records[(a, b)] = self._record(a, b, r)  # kept for failed legs too (cost inf)
            if r.success:
                legs[(a, b)] = r.path
        t3 = time.perf_counter()
        timings = {"distances": t1 - t0, "tour": t2 - t1, "paths": t3 - t2}
        return assemble_tour(
            self.name, goals, weights, tour.order, legs, timings, records=records, samples=samples
        )


__all__ = ["AllPairsRRTStar", "EuclideanRRTStar"]
