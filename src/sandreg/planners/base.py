"""The multi-goal planner interface, its result record, and the planner registry."""

from __future__ import annotations

import dataclasses
import inspect
import itertools
import os
import types
import typing
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from sandreg.errors import OptionError
from sandreg.geometry.segments import path_length
from sandreg.maps.occupancy import OccupancyMap
from sandreg.registry import Registry
from sandreg.tsp.solvers import RouteEnds

DEFAULT_PLANNER = "sreg"
"""The planner of :func:`sandreg.plan_tour` and ``sandreg plan`` when none is named."""

TIMING_STAGES = ("distances", "tour", "paths")
SCHEMA = "sandreg.tour/3"


@dataclass(frozen=True)
class LegRecord:
    """How one leg of the tour (``start`` -> ``end``, goal indices) was made.

    Attributes:
        start, end: goal indices, in the tour's direction.
        cost: length of the leg's polyline as used in the tour (pixels; ``inf`` if missing).
        raw_cost: its length before refinement (equal to ``cost`` when not refined).
        samples: samples the leg consumed (0 for planners that do not sample per leg).
        sampler: the sampler that produced the leg ("" when none: exact or tree legs).
        fallback: "" when the leg came from the planner's first attempt, else the fallback
            stage that produced it (for example ``"widened-region"`` or ``"uniform"``).
        attempts: how many attempts the leg took (1 when it did not fall back).
        time_s: seconds spent on the leg.
    """

    start: int
    end: int
    cost: float
    raw_cost: float
    samples: int = 0
    sampler: str = ""
    fallback: str = ""
    attempts: int = 1
    time_s: float = 0.0

    @property
    def pair(self) -> tuple[int, int]:
        """The unordered goal pair ``(min, max)``."""
        return (min(self.start, self.end), max(self.start, self.end))

    def reversed(self) -> LegRecord:
        return dataclasses.replace(self, start=self.end, end=self.start)

    def to_dict(self) -> dict[str, Any]:
        return {
            "from": int(self.start),
            "to": int(self.end),
            "cost": _finite_or_none(self.cost),
            "raw_cost": _finite_or_none(self.raw_cost),
            "samples": int(self.samples),
            "sampler": self.sampler,
            "fallback": self.fallback or None,
            "attempts": int(self.attempts),
            "time_s": float(self.time_s),
        }


def _finite_or_none(v: float) -> float | None:
    return float(v) if np.isfinite(v) else None


@dataclass(frozen=True)
class LearnedInfo:
    """What a learned planner (``sreg``, ``sreg-field``) predicted and used.

    Attributes:
        model: the kind of network (``sreg``, ``field``).
        runtime: what ran it (``openvino``, ``onnx``, ``torch``, or a predictor's name).
        lengths: the length strategy the first tour was solved on (``region``,
            ``regression``; :mod:`sandreg.planners.lengths`).
        predicted: ``(M, M)`` those lengths (pixels).
        measured_pairs: how many of them are real paths' lengths (not the network's).
        leg_regions: ``(a, b, region)`` per leg of the tour: the ``(H, W)`` bool mask its
            samples were drawn in.
    """

    model: str
    runtime: str
    lengths: str
    predicted: NDArray[np.float64]
    measured_pairs: int = 0
    leg_regions: list[tuple[int, int, NDArray[np.bool_]]] = field(default_factory=list)


@dataclass(frozen=True)
class Forest:
    """A space-filling forest's trees: ``nodes`` ``(N, 2)`` points and ``parents`` ``(N,)``
    (-1 at the roots, the goals)."""

    nodes: NDArray[np.float64]
    parents: NDArray[np.int64]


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
        weights: ``(M, M)`` the matrix the tour was solved on (pixels; ``inf`` = a pair the
            planner has no number for; never a stand-in).
        timings: seconds per stage (planner-specific stages, and ``total``).
        samples: samples drawn by a sampling-based planner (None for the others).
        seed: the seed the caller gave, if any.
        message: why it failed, or notes.
        missing_pairs: goal pairs ``(i, j)`` the planner could not connect.
        complete_weights: False when some pairs had no weight, so that the tour was solved
            without them (it avoids missing pairs where it can; see ``missing_pairs``).
        leg_records: one :class:`LegRecord` per leg of ``order`` that the planner built.
        variant: the planner's variant (for example ``"refined"`` or ``"raw"``), or "".
        ends: a route's fixed ends (:class:`~sandreg.tsp.RouteEnds`, indices into ``goals``,
            whose last one or two rows are then the start and the end), else None: a closed
            tour through the goals.
        learned: what a learned planner predicted and used (:class:`LearnedInfo`), else None.
        forest: a space-filling forest's trees (:class:`Forest`), else None.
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
    complete_weights: bool = True
    leg_records: list[LegRecord] = field(default_factory=list)
    variant: str = ""
    ends: RouteEnds | None = None
    learned: LearnedInfo | None = field(default=None, repr=False)
    forest: Forest | None = field(default=None, repr=False)

    def replace(self, **changes: Any) -> TourResult:
        return dataclasses.replace(self, **changes)

    @property
    def n_goals(self) -> int:
        """How many of ``goals`` are goals (the rest: the route's start and end)."""
        return len(self.goals) if self.ends is None else int(self.ends.start)

    def route_points(self) -> tuple[NDArray[np.float64] | None, NDArray[np.float64] | None]:
        """The route's start and end points (the end is the start for a closed route; None
        for an open route's free end); ``(None, None)`` for a tour."""
        if self.ends is None:
            return None, None
        start = self.goals[self.ends.start]
        if self.ends.closed:
            return start, start
        return start, None if self.ends.end is None else self.goals[self.ends.end]

    @property
    def fallback_legs(self) -> list[LegRecord]:
        """The legs that needed a fallback."""
        return [r for r in self.leg_records if r.fallback]

    def to_dict(self) -> dict[str, Any]:
        """The JSON document written by ``sandreg plan --json`` (see docs/JSON.md)."""
        return {
            "schema": SCHEMA,
            "planner": self.planner,
            "variant": self.variant or None,
            "seed": self.seed,
            "success": bool(self.success),
            "complete_weights": bool(self.complete_weights),
            "goals": self.goals[: self.n_goals].tolist(),
            **self._route_fields(),
            "order": [int(v) for v in self.order],
            "path": self.path.tolist(),
            "cost": _finite_or_none(self.cost),
            "weights": [[_finite_or_none(v) for v in row] for row in self.weights],
            "timings": {k: float(v) for k, v in self.timings.items()},
            "samples": self.samples,
            "message": self.message,
            "missing_pairs": [[int(a), int(b)] for a, b in self.missing_pairs],
            "legs": [leg.tolist() for leg in self.legs],
            "leg_records": [r.to_dict() for r in self.leg_records],
        }

    def _route_fields(self) -> dict[str, Any]:
        start, end = self.route_points()
        return {
            "start": None if start is None else start.tolist(),
            "end": None if end is None else end.tolist(),
            "closed": self.ends is None or self.ends.closed,
            "stops": self.goals.tolist(),
        }


@runtime_checkable
class MultiGoalPlanner(Protocol):
    """A multi-goal planner: configured at construction, queried by :meth:`plan`."""

    name: str

    def plan(
        self,
        occupancy: OccupancyMap,
        goals: NDArray[np.float64],
        *,
        rng: np.random.Generator,
        route: RouteEnds | None = None,
    ) -> TourResult:
        """A closed tour through ``goals`` or, with ``route``, a route through them with
        fixed ends (indices into ``goals``; :func:`sandreg.tsp.solve_route`)."""
        ...


PlannerFactory = Callable[..., MultiGoalPlanner]
PLANNERS: Registry[PlannerFactory] = Registry("planner")
register_planner = PLANNERS.register
list_planners = PLANNERS.names


def get_planner(name: str, **options: Any) -> MultiGoalPlanner:
    """A fresh planner instance by name, configured with ``options``.

    Raises:
        RegistryError: an unknown name (the message lists the valid ones).
        OptionError: an option the planner does not take, or a bad value for one.
    """
    factory = PLANNERS.get(name)
    options = check_options(factory, options, what=f"planner {name!r}")
    try:
        return factory(**options)
    except (TypeError, ValueError) as exc:
        raise OptionError(f"planner {name!r}: {exc}") from None


def planner_options(factory: Callable[..., Any]) -> dict[str, Any]:
    """The keyword options a planner factory takes, with their defaults."""
    sig = inspect.signature(factory)
    return {
        k: (None if p.default is inspect.Parameter.empty else p.default)
        for k, p in sig.parameters.items()
        if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)
    }


def check_options(
    factory: Callable[..., Any], options: dict[str, Any], *, what: str
) -> dict[str, Any]:
    """``options`` checked against the factory's signature: every name must exist, and every
    value must have the annotated kind (bool, int, float, or text: ``str`` or
    ``os.PathLike``; a whole float such as 2000.0 is taken as an int, a bool is not an int),
    and may be None only where the annotation allows it.  Options of other annotated types
    are passed on unchecked.  Returns the options with such ints converted.

    Raises:
        OptionError: an unknown name, or a value of the wrong kind.
    """
    known = planner_options(factory)
    unknown = sorted(set(options) - set(known))
    if unknown:
        raise OptionError(
            f"{what} has no option {unknown[0]!r}; its options are: {', '.join(known)}"
        )
    try:
        params = inspect.signature(factory, eval_str=True).parameters
    except NameError as exc:  # a planner's bug, not the user's: say so
        raise TypeError(f"{what}: cannot resolve the annotations of its options: {exc}") from exc
    return {
        k: _check_kind(what, k, v, _kinds(params[k].annotation) if k in params else set())
        for k, v in options.items()
    }


def _kinds(annotation: Any) -> set[Any]:
    """The members of an annotation: ``{int, NoneType}`` for ``int | None``, ``{os.PathLike}``
    for ``os.PathLike[str]``; empty for a parameter without one."""
    if annotation is inspect.Parameter.empty:
        return set()
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        return set().union(*(_kinds(a) for a in typing.get_args(annotation)))
    return {typing.get_origin(annotation) or annotation}


def _check_kind(what: str, name: str, value: Any, kinds: set[Any]) -> Any:
    if value is None:
        if type(None) in kinds:
            return value
        raise OptionError(f"{what}: option {name!r} cannot be none")
    if bool in kinds:
        if isinstance(value, bool):
            return value
        raise OptionError(f"{what}: option {name!r} must be true or false, got {value!r}")
    if int in kinds:
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise OptionError(f"{what}: option {name!r} must be an integer, got {value!r}")
    if float in kinds:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return value
        raise OptionError(f"{what}: option {name!r} must be a number, got {value!r}")
    if kinds & {str, os.PathLike}:
        if isinstance(value, (str, os.PathLike)):
            return value
        raise OptionError(f"{what}: option {name!r} must be text, got {value!r}")
    return value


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
    leg_records: list[LegRecord] | None = None,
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
        complete_weights=not missing_pairs,
        leg_records=leg_records or [],
    )


def _pair_names(pairs: Iterable[tuple[int, int]]) -> str:
    return ", ".join(f"{a}-{b}" for a, b in pairs)


def _tour_legs(
    order: list[int],
    legs: Mapping[tuple[int, int], NDArray[np.float64]],
    records: Mapping[tuple[int, int], LegRecord],
) -> tuple[list[NDArray[np.float64]], list[LegRecord], list[tuple[int, int]]]:
    """The legs of ``order`` in its direction (a leg found as ``(b, a)`` walked backwards),
    their records (made from the polyline where none was given; kept for a leg that was
    tried and failed), and the pairs whose legs are absent."""
    leg_list, recs, absent = [], [], []
    for a, b in itertools.pairwise(order):
        rec = None
        if (a, b) in legs:
            leg = legs[(a, b)]
            rec = records.get((a, b))
        elif (b, a) in legs:
            leg = legs[(b, a)][::-1].copy()
            rec = records.get((b, a))
            rec = rec.reversed() if rec is not None else None
        else:
            absent.append((min(a, b), max(a, b)))
            if (a, b) in records:  # a leg that was tried and failed
                recs.append(records[(a, b)])
            elif (b, a) in records:
                recs.append(records[(b, a)].reversed())
            continue
        leg_list.append(leg)
        c = path_length(leg)
        recs.append(rec if rec is not None else LegRecord(a, b, cost=c, raw_cost=c))
    return leg_list, recs, absent


def assemble_tour(
    name: str,
    goals: NDArray[np.float64],
    weights: NDArray[np.float64],
    order: list[int],
    legs: Mapping[tuple[int, int], NDArray[np.float64]],
    timings: dict[str, float],
    *,
    records: Mapping[tuple[int, int], LegRecord] | None = None,
    samples: int | None = None,
    variant: str = "",
    note: str = "",
) -> TourResult:
    """The one place where a tour is put together from its legs.

    Args:
        name: the planner's name.
        goals: ``(M, 2)``.
        weights: ``(M, M)`` the matrix the tour was solved on; ``inf`` marks a pair without a
            number (it is reported in ``missing_pairs`` and ``complete_weights`` is False).
        order: the closed tour.
        legs: polylines by ordered goal pair; a leg found as ``(b, a)`` is walked backwards.
        timings: seconds per stage; ``total`` is added as their sum when absent.
        records: per-leg records by the same keys (default: one made from the polyline).
        samples: samples drawn in all.
        variant: the planner's variant name.
        note: a message to keep (joined with what this function adds).

    Returns:
        A successful result when every leg of ``order`` exists, else a failed one whose
        message names the legs that the tour needed and did not have.
    """
    m = len(goals)
    finite = np.isfinite(weights)
    missing = [(i, j) for i, j in itertools.combinations(range(m), 2) if not finite[i, j]]
    timings = dict(timings)
    timings.setdefault("total", sum(timings.values()))
    leg_list, recs, absent = _tour_legs(order, legs, records or {})
    notes = [note] if note else []
    if missing:
        notes.append(
            f"{len(missing)} of {m * (m - 1) // 2} pairs have no weight "
            f"(tour solved without them): {_pair_names(missing)}"
        )
    if absent:
        msg = "the tour needs legs that were not found: " + _pair_names(absent)
        res = failed_result(
            name,
            goals,
            weights,
            timings,
            "; ".join([msg, *notes]),
            order=order,
            missing_pairs=sorted(set(missing) | set(absent)),
            samples=samples,
            leg_records=recs,
        )
        return res.replace(variant=variant, complete_weights=not missing)
    path = stitch(leg_list)
    return TourResult(
        planner=name,
        success=True,
        goals=goals,
        order=order,
        legs=leg_list,
        path=path,
        cost=path_length(path),
        weights=weights,
        timings=timings,
        samples=samples,
        message="; ".join(notes),
        missing_pairs=missing,
        complete_weights=not missing,
        leg_records=recs,
        variant=variant,
    )
