"""The ``oracle`` planner: exact distances, the tour on them, and the exact legs."""

from __future__ import annotations

import itertools
import time

import numpy as np
from numpy.typing import NDArray

from sandreg.geometry.segments import path_length
from sandreg.maps.occupancy import OccupancyMap
from sandreg.planners.base import TourResult, failed_result, register_planner, stitch
from sandreg.tsp import solve_tour


@register_planner("oracle")
class OraclePlanner:
    """Ground truth: the optimal tour (for ``tour_method='exact'``, or LKH's) on exact lengths.

    Args:
        tour_method: a method of :func:`sandreg.tsp.solve_tour`.
    """

    name = "oracle"

    def __init__(self, tour_method: str = "lkh") -> None:
        self.tour_method = tour_method

    def plan(
        self, occupancy: OccupancyMap, goals: NDArray[np.float64], *, rng: np.random.Generator
    ) -> TourResult:
        del rng  # deterministic
        t0 = time.perf_counter()
        sp = occupancy.visibility_graph().shortest_paths(goals)
        weights = sp.lengths
        t1 = time.perf_counter()
        m = len(goals)
        missing = [
            (i, j) for i, j in itertools.combinations(range(m), 2) if not np.isfinite(weights[i, j])
        ]
        if missing:
            return failed_result(
                self.name,
                goals,
                weights,
                {"distances": t1 - t0, "total": t1 - t0},
                "unreachable goal pairs",
                missing_pairs=missing,
            )
        tour = solve_tour(weights, self.tour_method)
        t2 = time.perf_counter()
        legs = [sp.path(a, b) for a, b in itertools.pairwise(tour.order)]
        path = stitch(legs)
        t3 = time.perf_counter()
        return TourResult(
            planner=self.name,
            success=True,
            goals=goals,
            order=tour.order,
            legs=legs,
            path=path,
            cost=path_length(path),
            weights=weights,
            timings={"distances": t1 - t0, "tour": t2 - t1, "paths": t3 - t2, "total": t3 - t0},
        )
