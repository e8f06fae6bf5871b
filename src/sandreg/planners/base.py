"""The multi-goal planner interface, its result record, and the planner registry."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from sandreg.errors import RegistryError
from sandreg.maps.occupancy import OccupancyMap

TIMING_STAGES = ("distances", "tour", "paths")


@dataclass(frozen=True)
class TourResult:
    """What every multi-goal planner returns.

    Attributes:
        planner: the registered name of the planner.
        success: True when ``path`` is a closed collision-free tour through every goal.
        goals: ``(M, 2)`` goal points ``(x, y)`` in pixels.
        order: closed visiting order, ``order[0] == order[-1] == 0``.
        legs: one ``(N_k, 2)`` polyline per consecutive pair of ``order``.
        path: ``(N, 2)`` the stitched closed path (``path[0] == path[-1] == goals[0]``).
        cost: the length of ``path`` in pixels (``inf`` when unsuccessful).
        weights: ``(M, M)`` the matrix the tour was solved on (pixels; ``inf`` = missing).
        timings: seconds per stage: ``distances``, ``tour``, ``paths`` and ``total``.
        samples: samples drawn by a sampling-based planner (None for the others).
        seed: the seed the caller gave, if any.
        message: why it failed, or notes.
        missing_pairs: goal pairs ``(i, j)`` the planner could not connect.
        extras: planner-specific data (for example predicted regions) for pictures.
    """

    planner: str
    success: bool
    goals: NDArray[np.float64]
    order: list[int]
    legs: list[NDArray[np.float64]]
    path: NDArray[np.float64]
    cost: float
    weights: NDArray[np.float64]
    timings: dict[str, float]
    samples: int | None = None
    seed: int | None = None
    message: str = ""
    missing_pairs: list[tuple[int, int]] = field(default_factory=list)
    extras: dict[str, Any] = field(default_factory=dict, repr=False)

    def replace(self, **changes: Any) -> TourResult:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The JSON document written by ``sandreg plan --json`` (see docs/JSON.md)."""

        def num(v: float) -> float | None:
            return float(v) if np.isfinite(v) else None

        return {
            "schema": "sandreg.tour/1",
            "planner": self.planner,
            "seed": self.seed,
            "success": bool(self.success),
            "goals": self.goals.tolist(),
            "order": [int(v) for v in self.order],
            "path": self.path.tolist(),
            "cost": num(self.cost),
            "weights": [[num(v) for v in row] for row in self.weights],
            "timings": {k: float(v) for k, v in self.timings.items()},
            "samples": self.samples,
            "message": self.message,
            "missing_pairs": [[int(a), int(b)] for a, b in self.missing_pairs],
            "legs": [leg.tolist() for leg in self.legs],
        }


@runtime_checkable
class MultiGoalPlanner(Protocol):
    """A multi-goal planner: configured at construction, queried by :meth:`plan`."""

    name: str

    def plan(
        self, occupancy: OccupancyMap, goals: NDArray[np.float64], *, rng: np.random.Generator
    ) -> TourResult: ...


PlannerFactory = Callable[..., MultiGoalPlanner]
_PLANNERS: dict[str, PlannerFactory] = {}


def register_planner(name: str) -> Callable[[PlannerFactory], PlannerFactory]:
    """Class decorator registering a multi-goal planner factory under ``name``."""

    def deco(factory: PlannerFactory) -> PlannerFactory:
        if name in _PLANNERS:
            raise ValueError(f"planner {name!r} is registered twice")
        _PLANNERS[name] = factory
        return factory

    return deco


def list_planners() -> list[str]:
    """Names of the registered multi-goal planners."""
    return sorted(_PLANNERS)


def get_planner(name: str, **options: Any) -> MultiGoalPlanner:
    """A fresh planner instance by name, configured with ``options``."""
    try:
        factory = _PLANNERS[name]
    except KeyError:
        raise RegistryError(
            f"unknown planner {name!r}; choose from: {', '.join(list_planners())}"
        ) from None
    return factory(**options)


def stitch(legs: list[NDArray[np.float64]]) -> NDArray[np.float64]:
    """Join consecutive legs into one polyline, dropping the repeated joints."""
    if not legs:
        return np.empty((0, 2))
    parts = [legs[0]] + [leg[1:] for leg in legs[1:]]
    return np.vstack(parts)


def failed_result(
    planner: str,
    goals: NDArray[np.float64],
    weights: NDArray[np.float64],
    timings: dict[str, float],
    message: str,
    *,
    order: list[int] | None = None,
    missing_pairs: list[tuple[int, int]] | None = None,
    samples: int | None = None,
) -> TourResult:
    return TourResult(
        planner=planner,
        success=False,
        goals=goals,
        order=order or [],
        legs=[],
        path=np.empty((0, 2)),
        cost=float("inf"),
        weights=weights,
        timings=timings,
        samples=samples,
        message=message,
        missing_pairs=missing_pairs or [],
    )
