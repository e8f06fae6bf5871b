"""The ``oracle`` planner: exact distances, the tour on them, and the exact legs."""

from __future__ import annotations

import itertools
import logging
import time

import numpy as np
from numpy.typing import NDArray

from sandreg.geometry.oracle import OracleTimeLimit
from sandreg.maps.occupancy import OccupancyMap
from sandreg.planners.base import TourResult, assemble_tour, failed_result, register_planner
from sandreg.tsp import RouteEnds, solve_route
from sandreg.tsp.solvers import TOUR_METHODS

_PROGRESS = logging.getLogger("sandreg.progress")


@register_planner("oracle")
class OraclePlanner:
    """Ground truth: the optimal tour (for ``tour_method='exact'``, or LKH's) on exact lengths.

    Long searches (large cluttered maps) log a progress line every few seconds to the
    ``sandreg.progress`` logger, which the command line prints on stderr.

    Args:
        tour_method: a method of :func:`sandreg.tsp.solve_tour`.
        time_limit_s: optional limit in seconds for the exact distances; past it the result
            is a failure that says so (the oracle never returns an inexact answer).
    """

    name = "oracle"

    def __init__(self, tour_method: str = "lkh", time_limit_s: float | None = None) -> None:
        TOUR_METHODS.get(tour_method)  # an unknown name fails here, before any work
        if time_limit_s is not None and not time_limit_s > 0:
            raise ValueError(f"time_limit_s must be > 0, got {time_limit_s}")
        self.tour_method = tour_method
        self.time_limit_s = time_limit_s

    def plan(
        self,
        occupancy: OccupancyMap,
        goals: NDArray[np.float64],
        *,
        rng: np.random.Generator,
        route: RouteEnds | None = None,
    ) -> TourResult:
        del rng  # deterministic
        t0 = time.perf_counter()
        try:
            sp = occupancy.visibility_graph().shortest_paths(
                goals, progress=_PROGRESS.info, time_limit=self.time_limit_s
            )
        except OracleTimeLimit as exc:
            t1 = time.perf_counter()
            unknown = np.full((len(goals), len(goals)), np.inf)
            np.fill_diagonal(unknown, 0.0)
            timings = {"distances": t1 - t0, "total": t1 - t0}
            return failed_result(self.name, goals, unknown, timings, str(exc))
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
        tour = solve_route(weights, self.tour_method, route)
        t2 = time.perf_counter()
        legs = {(a, b): sp.path(a, b) for a, b in itertools.pairwise(tour.order)}
        t3 = time.perf_counter()
        timings = {"distances": t1 - t0, "tour": t2 - t1, "paths": t3 - t2, "total": t3 - t0}
        return assemble_tour(self.name, goals, weights, tour.order, legs, timings)
