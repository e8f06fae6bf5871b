"""Tour solvers (LKH, exact Held-Karp, fast-tsp) behind :func:`solve_tour`, and routes with
fixed ends on them (:func:`solve_route`)."""

from sandreg.tsp.solvers import (
    MAX_EXACT_GOALS,
    RouteEnds,
    Tour,
    list_tour_methods,
    register_tour_method,
    solve_route,
    solve_tour,
    tour_cost,
)

__all__ = [
    "MAX_EXACT_GOALS",
    "RouteEnds",
    "Tour",
    "list_tour_methods",
    "register_tour_method",
    "solve_route",
    "solve_tour",
    "tour_cost",
]
