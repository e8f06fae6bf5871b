"""The S&Reg planner (paper Sec. III, Fig. 3): learned lengths order the goals, learned
regions guide the legs.  One planner, as named stages, on any pair predictor:

1. **predict.**  For every one of the M(M-1)/2 goal pairs, the network (any
   :class:`~sandreg.prediction.PairPredictor`: the S&Reg network, ``sreg``; a distance-field
   network, ``sreg-field``) predicts the shortest-path length and the promising region, on
   maps of any size (the predictor works through the network frame; planning stays at full
   resolution).
2. **lengths.**  The lengths the tour is solved on (:mod:`sandreg.planners.lengths`): by
   default (``lengths="region"``) a real path kept to each pair's region, whose path is kept;
   ``lengths="regression"`` is the network's own (the paper's regression head).  Each is at
   least the straight-line distance, a bound every path obeys.
3. **tour.**  The symmetric matrix of lengths is solved as a TSP (LKH by default).
4. **legs.**  Each leg of the tour is an RRT that stops at its first feasible path (step
   8 px, at most ``max_samples`` = 2000 samples), sampling with the hybrid sampler of Eq. 12
   (k = 0.1): uniformly over the pair's region (probability >= ``threshold``, plus the two
   goal discs) with probability 1 - k, else goal-biased uniform.  A region that does not
   join its goals is first joined (``connect_regions``).  The fallback ladder: a leg that
   fails within its budget is retried with the region widened (``widen_px``, twice the
   budget), then with goal-biased uniform sampling (``fallback_samples``), and finally on
   the grid (:func:`sandreg.geometry.paths.grid_path`, complete).  Every leg that needed
   one is flagged in its :class:`~sandreg.planners.base.LegRecord`.
5. **refine** (default; ``refine=False`` gives the paper's raw RRT legs and tour): the
   shorter of the shortened raw leg and the real path through the leg's region, which
   finds the region's best way round obstacles the raw leg may have passed on the wrong
   side.  That region path is the one the lengths stage measured when it did (it is not
   searched again), else it is searched here, once.
6. **repair** (with ``refine``): the refined legs' costs replace their lengths in the
   weight matrix, the tour is solved again, the legs a new tour needs are planned the same
   way, and the cheapest fully planned tour is kept (at most ``repair_rounds`` rounds).  A
   pair the network got badly wrong is thus measured once and then avoided.

Timings: ``load`` (the network, only when this call loaded it; not part of ``total``), the
predictor's stages (``render``, ``inference``, a field predictor's ``regions``),
``lengths``, ``tour``, ``paths``, ``refine``, ``connect`` and ``total``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import math
import os
import threading
import time
from collections import defaultdict
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sandreg.geometry.discs import GOAL_RADIUS_PX, disc_window
from sandreg.geometry.paths import grid_path, shorten_path
from sandreg.geometry.regions import RegionPaths, connect_region
from sandreg.geometry.segments import path_length
from sandreg.maps.occupancy import OccupancyMap
from sandreg.planners.base import LearnedInfo, LegRecord, TourResult, assemble_tour
from sandreg.planners.lengths import LENGTHS, PairLengths, length_strategy
from sandreg.planners.rrt import RRT, Budget, PlanResult
from sandreg.planners.sampling import GoalBiasedSampler, Sampler, UniformSampler, hybrid_sampler
from sandreg.prediction import PairPrediction, PairPredictor
from sandreg.tsp import RouteEnds, solve_route
from sandreg.tsp.solvers import TOUR_METHODS, Tour


class StageClock:
    """Seconds spent per named stage: ``with clock("tour"): ...`` adds to ``clock["tour"]``."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)

    @contextlib.contextmanager
    def __call__(self, stage: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[stage] += time.perf_counter() - t0

    def __getitem__(self, stage: str) -> float:
        return self.seconds.get(stage, 0.0)


@dataclass(frozen=True)
class PairIndex:
    """The M(M-1)/2 goal pairs ``(i, j)``, ``i < j``, in a fixed order, and their points."""

    goals: NDArray[np.float64]
    pairs: list[tuple[int, int]] = field(init=False)
    index: dict[tuple[int, int], int] = field(init=False)

    def __post_init__(self) -> None:
        pairs = list(itertools.combinations(range(len(self.goals)), 2))
        object.__setattr__(self, "pairs", pairs)
        object.__setattr__(self, "index", {p: k for k, p in enumerate(pairs)})

    def of(self, a: int, b: int) -> int:
        """The index of the unordered pair ``{a, b}``."""
        return self.index[(min(a, b), max(a, b))]

    def points(self) -> NDArray[np.float64]:
        """``(K, 2, 2)``: pair k from ``goals[i]`` to ``goals[j]``."""
        g = self.goals
        return np.stack([g[[i for i, _ in self.pairs]], g[[j for _, j in self.pairs]]], axis=1)

    def matrix(self, values: NDArray[np.float64]) -> NDArray[np.float64]:
        """The symmetric ``(M, M)`` matrix of per-pair ``values`` (0 on the diagonal)."""
        m = len(self.goals)
        out = np.zeros((m, m))
        for (i, j), v in zip(self.pairs, values):
            out[i, j] = out[j, i] = v
        return out


@dataclass(frozen=True)
class _Leg:
    path: NDArray[np.float64]
    record: LegRecord
    region: NDArray[np.bool_]


class SRegPlanner:
    """S&Reg: the network's lengths for the tour, its regions for the legs (module docstring).

    Args:
        weights: the network's weights, ``.onnx`` or ``.pt`` (default: the shipped ones).
        device: ``cpu`` or ``cuda`` (``cuda`` runs PyTorch).
        runtime: ``auto``, ``openvino``, ``onnx`` or ``torch`` (:mod:`sandreg.models.runtime`).
        batch_size: inputs per forward pass (default: the runtime's).
        threads: inference threads (default: the cores this process may use).
        lengths: ``region`` (default) or ``regression`` (:mod:`sandreg.planners.lengths`).
        predictor: a ready pair predictor; overrides the five options above and the field
            network's (reuse one loaded model across plans, or plug in another network).
        band_rel, band_px, join_bands: a field network's band slack and whether a band the
            fields cut is raised until it joins its goals (``sreg-field`` only; default:
            :mod:`sandreg.models.field_pairs`'s).
        k: Eq. 12's share of goal-biased samples (0.1 in the paper).
        max_samples: samples per leg (2000 in the paper).
        step_size: RRT extension length (pixels).
        goal_bias: goal probability of the goal-biased samples.
        threshold: region probability from which a pixel is sampled.
        refine: shorten the raw legs (default); False gives the paper's raw RRT paths.
        widen_px: dilation of a region at the first fallback (map pixels; default 8% of
            the map's diagonal).
        fallback_samples: samples of the uniform fallback.
        repair_rounds: with ``refine``, rounds of tour repair (module docstring).
        connect_regions: when a leg's thresholded region does not join its goals, add the
            grid shortest path weighted by 1 - p (:func:`sandreg.geometry.regions.
            connect_region`) before sampling, so the leg needs no fallback.
        tour_method: tour solver.
    """

    name = "sreg"
    model = "sreg"
    """The kind of network (:mod:`sandreg.models.kinds`) this planner loads."""

    def __init__(
        self,
        weights: str | os.PathLike[str] | None = None,
        device: str = "cpu",
        runtime: str = "auto",
        batch_size: int | None = None,
        threads: int | None = None,
        lengths: str = "region",
        predictor: PairPredictor | None = None,
        band_rel: float | None = None,
        band_px: float | None = None,
        join_bands: bool | None = None,
        k: float = 0.1,
        max_samples: int = 2000,
        step_size: float = 8.0,
        goal_bias: float = 0.05,
        threshold: float = 0.5,
        refine: bool = True,
        widen_px: float | None = None,
        fallback_samples: int = 20000,
        repair_rounds: int = 5,
        connect_regions: bool = True,
        tour_method: str = "lkh",
    ) -> None:
        if lengths not in LENGTHS:
            raise ValueError(
                f"lengths must be one of {', '.join(LENGTHS.names())}, got {lengths!r}"
            )
        _check_numbers(k, threshold, widen_px, batch_size, threads, fallback_samples, repair_rounds)
        TOUR_METHODS.get(tour_method)
        self.network_options = self._network_options(band_rel, band_px, join_bands)
        self.budget = Budget(int(max_samples))
        self.fallback_budget = Budget(int(fallback_samples))
        self.rrt = RRT(step_size=step_size, goal_bias=goal_bias)
        self.k, self.goal_bias, self.threshold = float(k), float(goal_bias), float(threshold)
        self.refine = bool(refine)
        self.repair_rounds = int(repair_rounds)
        self.connect_regions = bool(connect_regions)
        self.widen_px = widen_px
        self.tour_method = tour_method
        self.weights, self.device, self.runtime = weights, device, runtime
        self.batch_size, self.threads = batch_size, threads
        self.lengths = length_strategy(lengths)
        if predictor is None:
            from sandreg.models.runtime import resolve_runtime

            resolve_runtime(runtime, device, weights, self.model)  # a bad choice fails now
        elif not isinstance(predictor, PairPredictor):
            raise ValueError(f"predictor must be a PairPredictor, got {type(predictor).__name__}")
        self.predictor = predictor
        self._lock = threading.Lock()

    def _network_options(
        self, band_rel: float | None, band_px: float | None, join_bands: bool | None
    ) -> dict[str, Any]:
        """The options given for the network's pair predictor (the kind's own defaults hold
        for the rest); one the kind's predictor does not take is refused now."""
        from sandreg.models.kinds import get_kind

        kind = get_kind(self.model)
        given = {"band_rel": band_rel, "band_px": band_px, "join": join_bands}
        given = {k: v for k, v in given.items() if v is not None}
        for name in given:
            if name not in kind.predictor_options:
                shown = {"join": "join_bands"}.get(name, name)
                raise ValueError(f"{shown} is not an option of the {kind.title} network")
        for name in ("band_rel", "band_px"):
            v = given.get(name)
            if v is not None and not (v >= 0 and math.isfinite(v)):
                raise ValueError(f"{name} must be a number >= 0, got {v}")
        return given

    @property
    def variant(self) -> str:
        return "refined" if self.refine else "raw"

    def load(self) -> float:
        """Load the network now (once, also when called from several threads); returns the
        seconds it took (0 when it was loaded already)."""
        with self._lock:
            if self.predictor is not None:
                return 0.0
            from sandreg.models.runtime import load_predictor

            t0 = time.perf_counter()
            self.predictor = load_predictor(
                self.model,
                self.runtime,
                self.weights,
                device=self.device,
                batch_size=self.batch_size,
                threads=self.threads,
                **self.network_options,
            )
            return time.perf_counter() - t0

    # ------------------------------------------------------------------------------------
    def plan(
        self,
        occupancy: OccupancyMap,
        goals: NDArray[np.float64],
        *,
        rng: np.random.Generator,
        route: RouteEnds | None = None,
    ) -> TourResult:
        load_s = self.load()
        assert self.predictor is not None
        clock = StageClock()
        pairs = PairIndex(np.asarray(goals, dtype=np.float64))
        points = pairs.points()
        pred = self.predictor.predict_pairs(occupancy, points)  # stage 1: predict
        with clock("lengths"):  # stage 2
            found = self.lengths.lengths(occupancy, points, pred)
        predicted = pairs.matrix(found.lengths)
        with clock("tour"):  # stage 3
            tour = solve_route(predicted, self.tour_method, route)
        legs = _Legs(self, occupancy, pairs, pred, found, predicted, rng, clock)
        legs.plan(tour.order)  # stages 4 and 5
        solved_on = predicted
        if self.refine:  # stage 6
            tour, solved_on = self._repair(tour, predicted, legs, clock, route)
        return self._result(pairs, pred, found, predicted, solved_on, tour, legs, clock, load_s)

    def _repair(
        self,
        tour: Tour,
        predicted: NDArray[np.float64],
        legs: _Legs,
        clock: StageClock,
        route: RouteEnds | None,
    ) -> tuple[Tour, NDArray[np.float64]]:
        """Tour repair: the tour's legs now carry measured costs; re-solve, plan the legs a
        new tour needs, keep the cheapest fully planned tour."""
        solved_on = predicted
        for _ in range(self.repair_rounds):
            with clock("tour"):
                matrix = legs.measured.copy()
                candidate = solve_route(matrix, self.tour_method, route)
            fresh = any(not legs.has(a, b) for a, b in itertools.pairwise(candidate.order))
            legs.plan(candidate.order)
            if legs.cost(candidate.order) < legs.cost(tour.order) - 1e-9:
                tour, solved_on = candidate, matrix
            if not fresh:
                break
        return tour, solved_on

    def _result(
        self,
        pairs: PairIndex,
        pred: PairPrediction,
        found: PairLengths,
        predicted: NDArray[np.float64],
        solved_on: NDArray[np.float64],
        tour: Tour,
        legs: _Legs,
        clock: StageClock,
        load_s: float,
    ) -> TourResult:
        timings = {
            "render": pred.timings.get("render", 0.0),
            "inference": pred.timings.get("inference", 0.0),
            **{k: v for k, v in pred.timings.items() if k not in ("render", "inference")},
        }
        if found.measured is not None:
            timings["lengths"] = clock["lengths"]
        timings.update(tour=clock["tour"], paths=clock["paths"], refine=clock["refine"])
        if self.connect_regions:
            timings["connect"] = clock["connect"]
        timings["total"] = sum(timings.values())
        if load_s:
            timings["load"] = load_s
        m = len(pairs.goals)
        fallbacks = [r for r in legs.tour_records(tour.order) if r.fallback]
        note = f"{legs.joined} regions joined by repair" if legs.joined else ""
        if fallbacks:
            note = (
                (note + "; " if note else "")
                + f"{len(fallbacks)} of {m} legs needed a fallback: "
                + ", ".join(f"{r.start}-{r.end} ({r.fallback})" for r in fallbacks)
            )
        res = assemble_tour(
            self.name,
            pairs.goals,
            solved_on,
            tour.order,
            legs.paths,
            timings,
            records=legs.records,
            samples=legs.samples,
            variant=self.variant,
            note=note,
        )
        learned = LearnedInfo(
            model=str(getattr(self.predictor, "kind", self.model)),
            runtime=str(getattr(self.predictor, "name", type(self.predictor).__name__)),
            lengths=self.lengths.name,
            predicted=predicted,
            measured_pairs=int(found.measured.sum()) if found.measured is not None else 0,
            leg_regions=legs.tour_regions(tour.order),
        )
        return res.replace(learned=learned)

    # ------------------------------------------------------------------------------------
    def sample_leg(
        self,
        occupancy: OccupancyMap,
        start: NDArray[np.float64],
        goal: NDArray[np.float64],
        a: int,
        b: int,
        mask: NDArray[np.bool_],
        widen_px: float,
        rng: np.random.Generator,
    ) -> _Leg:
        """One leg a -> b sampled in ``mask``: region-guided RRT, then the fallback ladder."""
        t0 = time.perf_counter()
        samples = tried = 0
        for stage, sampler, budget in self._stages(occupancy, goal, mask, widen_px):
            tried += 1
            r: PlanResult = self.rrt.plan(
                occupancy, start, goal, rng=rng, budget=budget, sampler=sampler
            )
            samples += r.samples
            if r.success:
                # a region sampler with nothing to sample drew uniformly: that is a fallback
                fallback = stage or ("uniform" if r.fell_back else "")
                rec = LegRecord(
                    a, b, cost=r.cost, raw_cost=r.cost, samples=samples, sampler=r.sampler,
                    fallback=fallback, attempts=tried, time_s=time.perf_counter() - t0,
                )  # fmt: skip
                return _Leg(r.path, rec, mask)
        path = grid_path(occupancy.occupied, start, goal)
        tried += 1
        if path is None:  # different components: validate_goals refuses these up front
            rec = LegRecord(a, b, math.inf, math.inf, samples, "", "none", tried)
            return _Leg(np.empty((0, 2)), rec, mask)
        c = path_length(path)
        rec = LegRecord(a, b, c, c, samples, "grid", "grid", tried, time.perf_counter() - t0)
        return _Leg(path, rec, mask)

    def _stages(
        self,
        occupancy: OccupancyMap,
        goal: NDArray[np.float64],
        mask: NDArray[np.bool_],
        widen_px: float,
    ) -> Iterator[tuple[str, Sampler, Budget]]:
        """(fallback name, sampler, budget) of each sampling attempt, built only when tried."""
        yield "", self._hybrid(occupancy, goal, mask), self.budget
        wide = _dilate(mask, widen_px)
        yield (
            "widened-region",
            self._hybrid(occupancy, goal, wide),
            Budget(2 * self.budget.max_samples),
        )
        uniform = GoalBiasedSampler(UniformSampler(occupancy), goal, self.goal_bias)
        yield "uniform", uniform, self.fallback_budget

    def _hybrid(
        self, occupancy: OccupancyMap, goal: NDArray[np.float64], mask: NDArray[np.bool_]
    ) -> Sampler:
        return hybrid_sampler(occupancy, goal, mask, k=self.k, goal_bias=self.goal_bias)


class SRegFieldPlanner(SRegPlanner):
    """``sreg`` on a distance-field network (:mod:`sandreg.models.field_pairs`): M network
    passes instead of M(M-1)/2; the options, stages, legs and repair are ``sreg``'s."""

    name = "sreg-field"
    model = "field"


class _Legs:
    """The legs of one plan: made on demand (stages 4 and 5), each once, with their records,
    the regions they sampled in, and the measured costs that replace the lengths."""

    def __init__(
        self,
        planner: SRegPlanner,
        occupancy: OccupancyMap,
        pairs: PairIndex,
        pred: PairPrediction,
        found: PairLengths,
        predicted: NDArray[np.float64],
        rng: np.random.Generator,
        clock: StageClock,
    ) -> None:
        self.planner, self.occupancy, self.pairs = planner, occupancy, pairs
        self.pred, self.found, self.rng, self.clock = pred, found, rng, clock
        self.measured = predicted.copy()  # lengths, replaced by measured costs as legs are made
        self.paths: dict[tuple[int, int], NDArray[np.float64]] = {}
        self.records: dict[tuple[int, int], LegRecord] = {}
        self.regions: dict[tuple[int, int], NDArray[np.bool_]] = {}
        self.samples = 0
        self.joined = 0
        # the goal discs drawn on the network's input, in map pixels
        size = getattr(planner.predictor, "input_size", 256)
        self.disc_px = GOAL_RADIUS_PX * max(occupancy.shape) / size
        self.widen = planner.widen_px if planner.widen_px is not None else 0.08 * occupancy.diagonal
        self._search: RegionPaths | None = None

    def has(self, a: int, b: int) -> bool:
        return (a, b) in self.records or (b, a) in self.records

    def cost(self, order: list[int]) -> float:
        return float(sum(self.measured[a, b] for a, b in itertools.pairwise(order)))

    def plan(self, order: list[int]) -> None:
        """Make every leg of ``order`` not made yet."""
        for a, b in itertools.pairwise(order):
            if not self.has(a, b):
                self._make(a, b)

    def _make(self, a: int, b: int) -> None:
        p, occ, goals = self.planner, self.occupancy, self.pairs.goals
        k = self.pairs.of(a, b)
        region = self.pred.regions[k]
        if p.connect_regions:
            with self.clock("connect"):
                region, fixed = connect_region(
                    occ.occupied, region, goals[a], goals[b], threshold=p.threshold,
                    radius=self.disc_px, width=max(2, round(2 * self.disc_px)),
                )  # fmt: skip
            self.joined += fixed
        mask = region >= p.threshold
        for centre in (goals[a], goals[b]):
            rs, cs, disc = disc_window(occ.shape, centre, max(self.disc_px, 1.0))
            mask[rs, cs] |= disc
        with self.clock("paths"):
            leg = p.sample_leg(occ, goals[a], goals[b], a, b, mask, self.widen, self.rng)
        self.samples += leg.record.samples
        self.regions[(a, b)] = leg.region
        self.records[(a, b)] = leg.record
        if not len(leg.path):  # no leg at all: reported by assemble_tour
            return
        path = leg.path
        if p.refine:
            raw = path.copy()
            raw[0], raw[-1] = goals[a], goals[b]  # exactly, not through the fixed-point grid
            with self.clock("refine"):
                path = self._refine(a, b, k, raw, leg.region)
            self.records[(a, b)] = dataclasses.replace(
                leg.record, cost=path_length(path), raw_cost=path_length(raw)
            )
        self.paths[(a, b)] = path
        self.measured[a, b] = self.measured[b, a] = self.records[(a, b)].cost

    def _refine(
        self, a: int, b: int, k: int, raw: NDArray[np.float64], region: NDArray[np.bool_]
    ) -> NDArray[np.float64]:
        """The shorter of the shortened raw leg and the real path through the leg's region:
        the lengths stage's when it measured one, else searched here (once)."""
        start, goal = self.pairs.goals[a], self.pairs.goals[b]
        best = shorten_path(self.occupancy.occupied, raw)
        best[0], best[-1] = start, goal  # exactly, not through the fixed-point round trip
        if path_length(best) > path_length(raw):  # (only by the round trip: a straight leg)
            best = raw
        alt = self.found.paths.get(k)
        if alt is not None:
            alt = alt if self.pairs.pairs[k] == (a, b) else alt[::-1].copy()
        else:
            if self._search is None:
                self._search = RegionPaths(self.occupancy.occupied)
            alt = self._search.path(region, start, goal, exact_heuristic=True)
        if alt is not None:
            alt = alt.copy()
            alt[0], alt[-1] = start, goal
            if path_length(alt) < path_length(best):
                best = alt
        return best

    def tour_records(self, order: list[int]) -> list[LegRecord]:
        """The records of the legs of ``order``, in its direction."""
        out = []
        for a, b in itertools.pairwise(order):
            if (a, b) in self.records:
                out.append(self.records[(a, b)])
            elif (b, a) in self.records:
                out.append(self.records[(b, a)].reversed())
        return out

    def tour_regions(self, order: list[int]) -> list[tuple[int, int, NDArray[np.bool_]]]:
        """The region each leg of ``order`` was sampled in."""
        keys = [(a, b) if (a, b) in self.regions else (b, a) for a, b in itertools.pairwise(order)]
        return [(a, b, self.regions[(a, b)]) for a, b in keys if (a, b) in self.regions]


def _check_numbers(
    k: float,
    threshold: float,
    widen_px: float | None,
    batch_size: int | None,
    threads: int | None,
    fallback_samples: int,
    repair_rounds: int,
) -> None:
    if not 0 <= k <= 1:
        raise ValueError(f"k must be in [0, 1], got {k}")
    if not 0 < threshold < 1:
        raise ValueError(f"threshold must be in (0, 1), got {threshold}")
    if widen_px is not None and not (widen_px > 0 and math.isfinite(widen_px)):
        raise ValueError(f"widen_px must be a positive number, got {widen_px}")
    if batch_size is not None and batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    if threads is not None and threads < 1:
        raise ValueError(f"threads must be >= 1, got {threads}")
    if fallback_samples < 1:
        raise ValueError(f"fallback_samples must be >= 1, got {fallback_samples}")
    if repair_rounds < 0:
        raise ValueError(f"repair_rounds must be >= 0, got {repair_rounds}")


def _dilate(mask: NDArray[np.bool_], radius: float) -> NDArray[np.bool_]:
    """Pixels within ``radius`` of the mask (Euclidean)."""
    from scipy import ndimage

    if not mask.any():
        return mask
    return ndimage.distance_transform_edt(~mask) <= radius
