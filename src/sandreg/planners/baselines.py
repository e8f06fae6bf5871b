"""The paper's multi-goal baselines (Sec. IV): all-pairs RRT*, Euclidean-order RRT*.

Both return the :class:`~sandreg.planners.base.TourResult` of every multi-goal planner.
"""

from __future__ import annotations

import itertools
import time

import numpy as np
from numpy.typing import NDArray

from sandreg.geometry.segments import path_length
from sandreg.maps.occupancy import OccupancyMap
from sandreg.planners.base import TourResult, failed_result, register_planner, stitch
from sandreg.planners.rrt import Budget, RRTStar
from sandreg.tsp import solve_tour


def failed_pair_cost(occupancy: OccupancyMap, m: int) -> float:
    """A large finite weight for a pair no path was found for (longer than any tour)."""
    return 10.0 * occupancy.diagonal * m


def finish_tour(
    name: str,
    goals: NDArray[np.float64],
    weights: NDArray[np.float64],
    legs_by_pair: dict[tuple[int, int], NDArray[np.float64]],
    order: list[int],
    timings: dict[str, float],
    samples: int,
    missing: list[tuple[int, int]],
) -> TourResult:
    """Assemble a TourResult from the legs along ``order`` (reversing where needed)."""
    legs, absent = [], []
    for a, b in itertools.pairwise(order):
        if (a, b) in legs_by_pair:
            legs.append(legs_by_pair[(a, b)])
        elif (b, a) in legs_by_pair:
            legs.append(legs_by_pair[(b, a)][::-1].copy())
        else:
            absent.append((min(a, b), max(a, b)))
    timings["total"] = sum(v for k, v in timings.items() if k != "total")
    note = ""
    if missing:
        note = "no path found for pairs " + ", ".join(f"{a}-{b}" for a, b in missing)
    if absent:
        msg = "the tour needs legs that were not found: " + ", ".join(f"{a}-{b}" for a, b in absent)
        return failed_result(
            name,
            goals,
            weights,
            timings,
            msg,
            order=order,
            missing_pairs=sorted(set(missing) | set(absent)),
            samples=samples,
        )
    path = stitch(legs)
    return TourResult(
        planner=name,
        success=True,
        goals=goals,
        order=order,
        legs=legs,
        path=path,
        cost=path_length(path),
        weights=weights,
        timings=timings,
        samples=samples,
        message=note,
        missing_pairs=missing,
    )


class _RRTStarBaseline:
    """Shared configuration of the RRT*-based baselines."""

    def __init__(
        self, max_samples: int = 2000, step_size: float = 8.0, tour_method: str = "lkh"
    ) -> None:
        self.budget = Budget(max_samples)
        self.rrt = RRTStar(step_size=step_size)
        self.tour_method = tour_method


@register_planner("rrt-star")
class AllPairsRRTStar(_RRTStarBaseline):
    """RRT* for every one of the M(M-1)/2 pairs; the LKH tour on their costs; their paths.

    Args:
        max_samples: samples per pair (2000 in the paper).
        step_size: RRT* extension length (pixels).
        tour_method: tour solver.
    """

    name = "rrt-star"

    def plan(
        self, occupancy: OccupancyMap, goals: NDArray[np.float64], *, rng: np.random.Generator
    ) -> TourResult:
        m = len(goals)
        t0 = time.perf_counter()
        weights = np.zeros((m, m))
        legs: dict[tuple[int, int], NDArray[np.float64]] = {}
        missing, samples = [], 0
        big = failed_pair_cost(occupancy, m)
        for i, j in itertools.combinations(range(m), 2):
            r = self.rrt.plan(occupancy, goals[i], goals[j], rng=rng, budget=self.budget)
            samples += r.samples
            if r.success:
                weights[i, j] = weights[j, i] = r.cost
                legs[(i, j)] = r.path
            else:
                weights[i, j] = weights[j, i] = big
                missing.append((i, j))
        t1 = time.perf_counter()
        tour = solve_tour(weights, self.tour_method)
        t2 = time.perf_counter()
        timings = {"distances": t1 - t0, "tour": t2 - t1, "paths": 0.0}
        return finish_tour(self.name, goals, weights, legs, tour.order, timings, samples, missing)


@register_planner("euclidean-rrt-star")
class EuclideanRRTStar(_RRTStarBaseline):
    """The tour from straight-line distances, then M RRT* runs along it."""

    name = "euclidean-rrt-star"

    def plan(
        self, occupancy: OccupancyMap, goals: NDArray[np.float64], *, rng: np.random.Generator
    ) -> TourResult:
        t0 = time.perf_counter()
        weights = np.hypot(*(goals[:, None] - goals[None]).transpose(2, 0, 1))
        t1 = time.perf_counter()
        tour = solve_tour(weights, self.tour_method)
        t2 = time.perf_counter()
        legs: dict[tuple[int, int], NDArray[np.float64]] = {}
        missing, samples = [], 0
        for a, b in itertools.pairwise(tour.order):
            r = self.rrt.plan(occupancy, goals[a], goals[b], rng=rng, budget=self.budget)
            samples += r.samples
            if r.success:
                legs[(a, b)] = r.path
            else:
                missing.append((min(a, b), max(a, b)))
        t3 = time.perf_counter()
        timings = {"distances": t1 - t0, "tour": t2 - t1, "paths": t3 - t2}
        res = finish_tour(self.name, goals, weights, legs, tour.order, timings, samples, missing)
        return res


__all__ = ["AllPairsRRTStar", "EuclideanRRTStar", "failed_pair_cost", "finish_tour"]
