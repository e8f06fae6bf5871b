"""Tour solvers (LKH, exact Held-Karp, fast-tsp) behind :func:`solve_tour`."""

from sandreg.tsp.solvers import (
    MAX_EXACT_GOALS,
    Tour,
    list_tour_methods,
    register_tour_method,
    solve_tour,
    tour_cost,
)

__all__ = [
    "MAX_EXACT_GOALS",
    "Tour",
    "list_tour_methods",
    "register_tour_method",
    "solve_tour",
    "tour_cost",
]
