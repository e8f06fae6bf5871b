"""Several robots from one depot: the goals split between K routes that each start and end
at the depot, by a routing library, then each route planned as a depot tour.

1. **Lengths.**  The planner plans one depot tour through every goal; its weight matrix
   (the exact lengths for ``oracle``, the predicted and measured ones for the learned
   planners, the sampled ones for the baselines) is the routing problem's.
2. **Split.**  OR-Tools' routing solver assigns and orders the goals over K vehicles from the
   depot: with ``objective="makespan"`` (default) the longest route is made as short as
   possible (a global span cost on the route lengths, what a fleet wants), with ``"total"``
   the sum of the routes; guided local search within ``time_limit_s``.
3. **Routes.**  Each robot's goals are planned by the same planner as a depot tour (its own
   order, legs and records); a robot given no goal stays at the depot.

OR-Tools is the ``fleet`` extra (``pip install "sandreg[fleet]"``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sandreg._extras import require
from sandreg.errors import OptionError
from sandreg.goals import validate_route
from sandreg.maps.occupancy import OccupancyMap
from sandreg.planners.base import DEFAULT_PLANNER, SCHEMA, TourResult, get_planner
from sandreg.tsp.solvers import RouteEnds

OBJECTIVES = ("makespan", "total")
SCALE = 1000
"""Routing-library units per pixel (it takes integer lengths)."""


@dataclass(frozen=True)
class FleetResult:
    """What :func:`plan_routes` returns.

    Attributes:
        planner: the planner's name.
        objective: ``makespan`` or ``total``.
        goals: ``(M, 2)`` the goals.
        depot: ``(2,)`` where every route starts and ends.
        routes: one depot tour per robot (:class:`~sandreg.planners.base.TourResult`, its
            ``goals`` the robot's goals then the depot); None for a robot given no goal.
        visits: per robot, the goal indices (into ``goals``) in visiting order.
        weights: ``(M + 1, M + 1)`` the lengths the split was solved on (the depot last).
        timings: seconds: ``lengths``, ``split``, ``routes``, ``total``.
        message: why it failed, or notes.
    """

    planner: str
    objective: str
    goals: NDArray[np.float64]
    depot: NDArray[np.float64]
    routes: list[TourResult | None]
    visits: list[list[int]]
    weights: NDArray[np.float64]
    timings: dict[str, float] = field(default_factory=dict)
    message: str = ""

    @property
    def success(self) -> bool:
        """Every robot's route was planned (a robot without goals counts as planned)."""
        return all(r is None or r.success for r in self.routes)

    def cost(self, k: int) -> float:
        """The length of robot ``k``'s route (0 for one that stays at the depot)."""
        r = self.routes[k]
        return 0.0 if r is None else float(r.cost)

    @property
    def makespan(self) -> float:
        """The longest route's length (pixels)."""
        return max((self.cost(k) for k in range(len(self.routes))), default=0.0)

    @property
    def total_cost(self) -> float:
        """The routes' lengths summed (pixels)."""
        return float(sum(self.cost(k) for k in range(len(self.routes))))

    def to_dict(self) -> dict[str, Any]:
        """The JSON document of ``sandreg plan --robots K`` (docs/JSON.md)."""

        def finite(v: float) -> float | None:
            return float(v) if np.isfinite(v) else None

        routes = []
        for k, r in enumerate(self.routes):
            doc: dict[str, Any] = {"robot": k, "visits": self.visits[k]}
            if r is None:
                doc.update(success=True, cost=0.0, path=[self.depot.tolist()], leg_records=[])
            else:
                doc.update(
                    success=bool(r.success),
                    cost=finite(r.cost),
                    path=r.path.tolist(),
                    timings={n: float(v) for n, v in r.timings.items()},
                    leg_records=[x.to_dict() for x in r.leg_records],
                    message=r.message,
                )
            routes.append(doc)
        return {
            "schema": SCHEMA,
            "planner": self.planner,
            "success": self.success,
            "objective": self.objective,
            "robots": len(self.routes),
            "goals": self.goals.tolist(),
            "depot": self.depot.tolist(),
            "makespan": finite(self.makespan) if self.success else None,
            "total_cost": finite(self.total_cost) if self.success else None,
            "routes": routes,
            "weights": [[finite(v) for v in row] for row in self.weights],
            "timings": {n: float(v) for n, v in self.timings.items()},
            "message": self.message,
        }


def plan_routes(
    occupancy: OccupancyMap,
    goals: ArrayLike,
    planner: str = DEFAULT_PLANNER,
    *,
    depot: ArrayLike,
    robots: int,
    objective: str = "makespan",
    time_limit_s: float = 2.0,
    seed: int | None = 0,
    rng: np.random.Generator | None = None,
    **options: Any,
) -> FleetResult:
    """Split ``goals`` between ``robots`` depot tours and plan each (module docstring).

    Raises:
        GoalError: invalid goals or depot (as :func:`sandreg.plan_tour`'s).
        OptionError: fewer than one robot, an unknown objective, a bad time limit.
        MissingExtra: OR-Tools is not installed.
    """
    if not (isinstance(robots, int) and robots >= 1):
        raise OptionError(f"robots must be an integer >= 1, got {robots!r}")
    if objective not in OBJECTIVES:
        raise OptionError(f"objective must be one of {', '.join(OBJECTIVES)}, got {objective!r}")
    if not time_limit_s > 0:
        raise OptionError(f"the routing time limit must be > 0 s, got {time_limit_s}")
    g, d, _ = validate_route(occupancy, goals, depot)
    assert d is not None
    require("ortools", "several robots (--robots)")
    p = get_planner(planner, **options)
    generator = rng if rng is not None else np.random.default_rng(seed)
    m = len(g)
    t0 = time.perf_counter()
    whole = p.plan(occupancy, np.vstack([g, d]), rng=generator, route=RouteEnds(m))
    weights = whole.weights
    t1 = time.perf_counter()
    if not np.isfinite(weights).all():
        missing = ", ".join(f"{a}-{b}" for a, b in whole.missing_pairs)
        raise OptionError(f"planner {planner!r} could not connect every pair ({missing})")
    visits = split_goals(weights, robots, objective, time_limit_s)
    t2 = time.perf_counter()
    routes: list[TourResult | None] = []
    for mine in visits:
        if not mine:
            routes.append(None)
            continue
        points = np.vstack([g[mine], d])
        r = p.plan(occupancy, points, rng=generator, route=RouteEnds(len(mine)))
        routes.append(r.replace(ends=RouteEnds(len(mine))))
    t3 = time.perf_counter()
    # each robot's visiting order as its route took it (its planner may reorder them)
    visits = [
        [] if r is None else [mine[i] for i in r.order[1:-1]] for mine, r in zip(visits, routes)
    ]
    timings = {"lengths": t1 - t0, "split": t2 - t1, "routes": t3 - t2, "total": t3 - t0}
    return FleetResult(p.name, objective, g, d, routes, visits, weights, timings)


def split_goals(
    weights: NDArray[np.float64], robots: int, objective: str, time_limit_s: float
) -> list[list[int]]:
    """Goals ``0..M-1`` split between ``robots`` routes from the depot (node M), each in
    visiting order, by OR-Tools' routing solver (module docstring)."""
    routing_enums = require("ortools.constraint_solver.routing_enums_pb2", "several robots")
    cp = require("ortools.constraint_solver.pywrapcp", "several robots")
    n = len(weights)
    depot = n - 1
    dist = np.rint(np.asarray(weights, dtype=np.float64) * SCALE).astype(np.int64)
    manager = cp.RoutingIndexManager(n, robots, depot)
    model = cp.RoutingModel(manager)

    def length(i: int, j: int) -> int:
        return int(dist[manager.IndexToNode(i), manager.IndexToNode(j)])

    transit = model.RegisterTransitCallback(length)
    model.SetArcCostEvaluatorOfAllVehicles(transit)
    if objective == "makespan":
        model.AddDimension(transit, 0, int(dist.sum()) + 1, True, "length")
        model.GetDimensionOrDie("length").SetGlobalSpanCostCoefficient(100)
    params = cp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = routing_enums.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    params.time_limit.FromMilliseconds(max(1, int(time_limit_s * 1000)))
    solution = model.SolveWithParameters(params)
    if solution is None:  # pragma: no cover - a complete graph always has a solution
        raise OptionError("the routing solver found no split of the goals")
    out = []
    for v in range(robots):
        i = model.Start(v)
        mine = []
        while not model.IsEnd(i):
            node = manager.IndexToNode(i)
            if node != depot:
                mine.append(int(node))
            i = solution.Value(model.NextVar(i))
        out.append(mine)
    return out
