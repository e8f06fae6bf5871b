"""The one-call entry point :func:`plan_tour`."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sandreg.errors import OptionError
from sandreg.goals import validate_route
from sandreg.maps.occupancy import OccupancyMap
from sandreg.planners.base import DEFAULT_PLANNER, TourResult, get_planner
from sandreg.tsp.solvers import RouteEnds


def plan_tour(
    occupancy: OccupancyMap,
    goals: ArrayLike,
    planner: str = DEFAULT_PLANNER,
    *,
    seed: int | None = 0,
    rng: np.random.Generator | None = None,
    start: ArrayLike | None = None,
    end: ArrayLike | None = None,
    closed: bool = True,
    **options: Any,
) -> TourResult:
    """Validate ``goals`` on ``occupancy`` and plan a closed tour through them, or a route
    with fixed ends, with a registered planner.

    Without ``start``: a closed tour through the goals (the paper's problem).  With
    ``start``: a route from there through every goal and back (a depot tour); with ``end``
    too, ending there instead (it may be the start); with ``closed=False`` and no end,
    ending at the last goal.  The start and end are points of the route, not goals to be
    reordered; the result's ``goals`` holds the goals, then the start and the end, and its
    ``ends`` says which (:class:`~sandreg.tsp.RouteEnds`).

    Args:
        occupancy: the map.
        goals: ``(M, 2)`` points ``(x, y)`` in pixels, M >= 2.
        start, end: ``(x, y)`` in pixels, or None.
        closed: with ``start`` and no ``end``: return to the start (default) or not.
        planner: a name from :func:`sandreg.planners.list_planners`; by default
            :data:`~sandreg.planners.DEFAULT_PLANNER` (``"sreg"``, as for ``sandreg plan``;
            it needs the ``learned`` extra, whereas ``"oracle"`` needs only the core).
        seed: seeds a fresh ``numpy.random.Generator`` when ``rng`` is not given.
        rng: the generator to use (overrides ``seed``).
        **options: passed to the planner's constructor.

    Raises:
        GoalError: invalid goals (see :func:`sandreg.goals.validate_goals`), checked before
            the planner is made.
        RegistryError: an unknown planner name.
        OptionError: an option the planner does not take, or a bad value for one.
    """
    g, s, e = validate_route(occupancy, goals, start, end)
    points, ends = route_points(g, s, e, closed)
    p = get_planner(planner, **options)
    generator = rng if rng is not None else np.random.default_rng(seed)
    # (a planner written before routes takes no route: it is asked for one only with ends)
    kwargs = {} if ends is None else {"route": ends}
    result = p.plan(occupancy, points, rng=generator, **kwargs)
    return result.replace(seed=seed if rng is None else None, ends=ends)


def route_points(
    goals: NDArray[np.float64],
    start: NDArray[np.float64] | None,
    end: NDArray[np.float64] | None,
    closed: bool,
) -> tuple[NDArray[np.float64], RouteEnds | None]:
    """The points a planner plans through (the goals, then the start, then a distinct end)
    and the route's ends among them (None: a closed tour through the goals)."""
    if start is None:
        if not closed:
            raise OptionError("an open route needs its start (give start too)")
        return goals, None
    m = len(goals)
    if end is None or np.array_equal(end, start):
        if end is not None and not closed:
            raise OptionError("an open route cannot end at its start (drop end or closed)")
        return np.vstack([goals, start]), RouteEnds(m, None, closed=closed)
    if closed and end is not None:
        closed = False  # a route that ends elsewhere is open
    return np.vstack([goals, start, end]), RouteEnds(m, m + 1, closed=False)
