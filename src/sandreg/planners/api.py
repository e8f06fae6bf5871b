"""The one-call entry point :func:`plan_tour`."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from sandreg.goals import validate_goals
from sandreg.maps.occupancy import OccupancyMap
from sandreg.planners.base import DEFAULT_PLANNER, TourResult, get_planner


def plan_tour(
    occupancy: OccupancyMap,
    goals: ArrayLike,
    planner: str = DEFAULT_PLANNER,
    *,
    seed: int | None = 0,
    rng: np.random.Generator | None = None,
    **options: Any,
) -> TourResult:
    """Validate ``goals`` on ``occupancy`` and plan a closed tour with a registered planner.

    Args:
        occupancy: the map.
        goals: ``(M, 2)`` points ``(x, y)`` in pixels, M >= 2.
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
    g = validate_goals(occupancy, goals)
    p = get_planner(planner, **options)
    generator = rng if rng is not None else np.random.default_rng(seed)
    result = p.plan(occupancy, g, rng=generator)
    return result.replace(seed=seed if rng is None else None)
