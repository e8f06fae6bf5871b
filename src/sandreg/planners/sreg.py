"""The S&Reg planner (paper Sec. III, Fig. 3): learned lengths order the goals, learned
regions guide the legs.

1. **Predict.**  For every one of the M(M-1)/2 goal pairs, the network (any
   :class:`~sandreg.prediction.PairPredictor`) predicts the shortest-path length and
   the promising region, on maps of any size (the predictor works through the network frame;
   planning stays at full resolution).  By default (``lengths="region"``) a pair's length is
   that of a real path kept to its predicted region (:mod:`sandreg.models.pairs`);
   ``lengths="regression"`` is the paper's regression head.
2. **Tour.**  The symmetric matrix of predicted lengths (each raised to at least the
   straight-line distance, a bound every path obeys) is solved as a TSP (LKH by default).
3. **Legs.**  Each leg of the tour is an RRT that stops at its first feasible path
   (step 8 px, at most ``max_samples`` = 2000 samples), sampling with the hybrid sampler of
   Eq. 12 (k = 0.1): uniformly over the pair's region (probability >= ``threshold``, plus the
   two goal discs) with probability 1 - k, else goal-biased uniform.
4. **Fallback.**  A leg that fails within its budget is retried with the region widened
   (``widen_px``, twice the budget), then with goal-biased uniform sampling
   (``fallback_samples``), and finally on the grid (:func:`sandreg.geometry.paths.grid_path`,
   complete).  Every leg that needed one is flagged in its :class:`LegRecord`.
5. **Refine** (default; ``refine=False`` gives the paper's raw RRT legs and tour): each raw
   leg is shortened by :func:`sandreg.geometry.paths.shorten_path`, and so is the grid
   geodesic through the leg's region; the shorter wins (collision-free by the exact checker;
   the raw cost stays in the leg's record).  Then **tour repair**: the refined legs' costs
   replace their predictions in the weight matrix, the tour is solved again, the legs a new
   tour needs are planned the same way, and the cheapest fully planned tour is kept (at most
   ``repair_rounds`` rounds).  A pair the network got badly wrong (a region through a wall,
   a length far too short) is thus measured once and then avoided.

Timings: ``load`` (the network, only when this call loaded it; not part of ``total``),
``render``, ``inference``, ``regions`` (a field predictor's bands, ``sreg-field``),
``lengths`` (region lengths, when the predictor measures them), ``tour``, ``paths``,
``refine``, ``connect`` and ``total``.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import os
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sandreg.geometry.discs import GOAL_RADIUS_PX
from sandreg.geometry.paths import grid_path, shorten_path
from sandreg.geometry.regions import connect_region
from sandreg.geometry.segments import path_length
from sandreg.maps.occupancy import OccupancyMap
from sandreg.models.field_pairs import BAND_PX, BAND_REL
from sandreg.planners.base import LegRecord, TourResult, assemble_tour
from sandreg.planners.rrt import RRT, Budget, PlanResult
from sandreg.planners.sampling import (
    GoalBiasedSampler,
    Sampler,
    UniformSampler,
    hybrid_sampler,
)
from sandreg.prediction import PairPredictor
from sandreg.tsp import solve_tour
from sandreg.tsp.solvers import TOUR_METHODS


@dataclass(frozen=True)
class _Leg:
    path: NDArray[np.float64]
    record: LegRecord
    region: NDArray[np.bool_]


class SRegPlanner:
    """S&Reg: the network's lengths for the tour, its regions for the legs.

    Args:
        weights: the network's weights, ``.onnx`` or ``.pt`` (default: the shipped ones).
        device: ``cpu`` or ``cuda`` (``cuda`` runs PyTorch).
        runtime: ``auto``, ``onnx`` or ``torch`` (see :mod:`sandreg.models.runtime`).
        batch_size: pairs per forward pass (default: the runtime's).
        threads: inference threads (default: the cores this process may use).
        lengths: ``region`` (default) or ``regression``: where the shipped network's lengths
            come from (:mod:`sandreg.models.pairs`).
        predictor: a ready pair predictor; overrides the six options above (reuse one
            loaded model across plans, or plug in another network).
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

    def __init__(
        self,
        weights: str | os.PathLike[str] | None = None,
        device: str = "cpu",
        runtime: str = "auto",
        batch_size: int | None = None,
        threads: int | None = None,
        lengths: str = "region",
        predictor: PairPredictor | None = None,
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
        from sandreg.models.pairs import check_lengths
        from sandreg.models.runtime import resolve_runtime

        check_lengths(lengths)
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
        TOUR_METHODS.get(tour_method)
        self.budget = Budget(int(max_samples))
        self.fallback_budget = Budget(int(fallback_samples))
        self.rrt = RRT(step_size=step_size, goal_bias=goal_bias)
        self.k, self.goal_bias, self.threshold = float(k), float(goal_bias), float(threshold)
        self.refine = bool(refine)
        if repair_rounds < 0:
            raise ValueError(f"repair_rounds must be >= 0, got {repair_rounds}")
        self.repair_rounds = int(repair_rounds)
        self.connect_regions = bool(connect_regions)
        self.widen_px = widen_px
        self.tour_method = tour_method
        self.weights, self.device, self.runtime = weights, device, runtime
        self.batch_size, self.threads, self.lengths = batch_size, threads, lengths
        if predictor is None:
            resolve_runtime(runtime, device, weights)  # a bad choice fails now, not later
        elif not isinstance(predictor, PairPredictor):
            raise ValueError(f"predictor must be a PairPredictor, got {type(predictor).__name__}")
        self.predictor = predictor
        self._lock = threading.Lock()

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
                self.weights,
                device=self.device,
                runtime=self.runtime,
                batch_size=self.batch_size,
                threads=self.threads,
                lengths=self.lengths,
            )
            return time.perf_counter() - t0

    # ------------------------------------------------------------------------------------
    def plan(
        self, occupancy: OccupancyMap, goals: NDArray[np.float64], *, rng: np.random.Generator
    ) -> TourResult:
        load_s = self.load()
        assert self.predictor is not None
        goals = np.asarray(goals, dtype=np.float64)
        m = len(goals)
        pairs = list(itertools.combinations(range(m), 2))
        pair_index = {p: k for k, p in enumerate(pairs)}
        pts = np.stack([goals[[i for i, _ in pairs]], goals[[j for _, j in pairs]]], axis=1)
        pred = self.predictor.predict_pairs(occupancy, pts)
        t_tour = time.perf_counter()
        predicted = np.zeros((m, m))
        straight = np.hypot(*(pts[:, 1] - pts[:, 0]).T)
        lengths = np.maximum(np.asarray(pred.lengths, dtype=np.float64), straight)
        for (i, j), d in zip(pairs, lengths):
            predicted[i, j] = predicted[j, i] = d
        tour = solve_tour(predicted, self.tour_method)
        solved_on = predicted  # the matrix the kept tour was solved on (reported)
        t_paths = time.perf_counter()
        tour_s, repair_s = t_paths - t_tour, 0.0
        legs: dict[tuple[int, int], NDArray[np.float64]] = {}
        records: dict[tuple[int, int], LegRecord] = {}
        regions: dict[tuple[int, int], NDArray[np.bool_]] = {}
        samples, refine_s = 0, 0.0
        input_size = getattr(self.predictor, "input_size", 256)
        disc_px = GOAL_RADIUS_PX * max(occupancy.shape) / input_size
        widen = self.widen_px if self.widen_px is not None else 0.08 * occupancy.diagonal

        connect_s, connected_legs = 0.0, 0

        def plan_legs(order: list[int]) -> None:
            nonlocal samples, refine_s, connect_s, connected_legs
            for a, b in itertools.pairwise(order):
                if (a, b) in records or (b, a) in records:
                    continue
                region = pred.regions[pair_index[(min(a, b), max(a, b))]]
                if self.connect_regions:
                    t0 = time.perf_counter()
                    region, fixed = connect_region(
                        occupancy.occupied,
                        region,
                        goals[a],
                        goals[b],
                        threshold=self.threshold,
                        radius=disc_px,
                        width=max(2, round(2 * disc_px)),
                    )
                    connect_s += time.perf_counter() - t0
                    connected_legs += fixed
                leg = self._leg(occupancy, goals, a, b, region, disc_px, widen, rng)
                samples += leg.record.samples
                regions[(a, b)] = leg.region
                records[(a, b)] = leg.record
                if not len(leg.path):  # no leg at all: reported by assemble_tour
                    continue
                path = leg.path
                if self.refine:
                    t0 = time.perf_counter()
                    path = self._refine(occupancy, path, leg.region)
                    refine_s += time.perf_counter() - t0
                    records[(a, b)] = dataclasses.replace(leg.record, cost=path_length(path))
                legs[(a, b)] = path
                measured[a, b] = measured[b, a] = records[(a, b)].cost

        def cost(order: list[int]) -> float:
            return float(sum(measured[a, b] for a, b in itertools.pairwise(order)))

        measured = predicted.copy()  # predictions, replaced by measured costs as legs are made
        plan_legs(tour.order)
        if self.refine:
            # tour repair: the tour's legs now carry measured costs; re-solve, plan the legs
            # a new tour needs, keep the cheapest fully planned tour
            for _ in range(self.repair_rounds):
                t0 = time.perf_counter()
                matrix = measured.copy()
                candidate = solve_tour(matrix, self.tour_method)
                repair_s += time.perf_counter() - t0
                fresh = any(
                    (a, b) not in records and (b, a) not in records
                    for a, b in itertools.pairwise(candidate.order)
                )
                plan_legs(candidate.order)
                if cost(candidate.order) < cost(tour.order) - 1e-9:
                    tour, solved_on = candidate, matrix
                if not fresh:
                    break
        t_end = time.perf_counter()
        timings = {
            "render": pred.timings.get("render", 0.0),
            "inference": pred.timings.get("inference", 0.0),
            # the predictor's other stages (a field predictor's "regions"; "lengths")
            **{k: v for k, v in pred.timings.items() if k not in ("render", "inference")},
            "tour": tour_s + repair_s,
            "paths": t_end - t_paths - refine_s - repair_s - connect_s,
            "refine": refine_s,
        }
        if self.connect_regions:
            timings["connect"] = connect_s
        timings["total"] = sum(timings.values())
        if load_s:
            timings["load"] = load_s
        fallbacks = [r for r in _tour_records(records, tour.order) if r.fallback]
        note = f"{connected_legs} regions joined by repair" if connected_legs else ""
        if fallbacks:
            note = (
                (note + "; " if note else "")
                + f"{len(fallbacks)} of {m} legs needed a fallback: "
                + ", ".join(f"{r.start}-{r.end} ({r.fallback})" for r in fallbacks)
            )
        res = assemble_tour(
            self.name,
            goals,
            solved_on,
            tour.order,
            legs,
            timings,
            records=records,
            samples=samples,
            variant=self.variant,
            note=note,
        )
        tour_legs = [
            (a, b) if (a, b) in regions else (b, a) for a, b in itertools.pairwise(tour.order)
        ]
        return res.replace(
            extras={
                "leg_regions": [(a, b, regions[(a, b)]) for a, b in tour_legs],
                "predicted_lengths": predicted,
                "predictor": getattr(self.predictor, "name", type(self.predictor).__name__),
            }
        )

    # ------------------------------------------------------------------------------------
    def _leg(
        self,
        occupancy: OccupancyMap,
        goals: NDArray[np.float64],
        a: int,
        b: int,
        region: NDArray[np.float32],
        disc_px: float,
        widen_px: float,
        rng: np.random.Generator,
    ) -> _Leg:
        """One leg a -> b: region-guided RRT, then the fallbacks (module docstring)."""
        t0 = time.perf_counter()
        start, goal = goals[a], goals[b]
        mask = region >= self.threshold
        mask |= _discs(occupancy.shape, (start, goal), disc_px)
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
                    a,
                    b,
                    cost=r.cost,
                    raw_cost=r.cost,
                    samples=samples,
                    sampler=r.sampler,
                    fallback=fallback,
                    attempts=tried,
                    time_s=time.perf_counter() - t0,
                )
                return _Leg(r.path, rec, mask)
        path = grid_path(occupancy.occupied, start, goal)
        tried += 1
        if path is None:  # different components: validate_goals refuses these up front
            rec = LegRecord(a, b, math.inf, math.inf, samples, "", "none", tried)
            return _Leg(np.empty((0, 2)), rec, mask)
        c = path_length(path)
        rec = LegRecord(a, b, c, c, samples, "grid", "grid", tried, time.perf_counter() - t0)
        return _Leg(path, rec, mask)

    def _refine(
        self, occupancy: OccupancyMap, path: NDArray[np.float64], region: NDArray[np.bool_]
    ) -> NDArray[np.float64]:
        """The shorter of the shortened raw leg and the shortened grid geodesic inside the
        leg's region (which finds the region's best way around obstacles the raw leg may have
        passed on the wrong side)."""
        best = shorten_path(occupancy.occupied, path)
        alt = _region_geodesic(occupancy.occupied, region, path[0], path[-1])
        if alt is not None:
            alt = shorten_path(occupancy.occupied, alt)
            if path_length(alt) < path_length(best):
                best = alt
        return best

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


def _tour_records(records: dict[tuple[int, int], LegRecord], order: list[int]) -> list[LegRecord]:
    """The records of the legs of ``order``."""
    out = []
    for a, b in itertools.pairwise(order):
        if (a, b) in records:
            out.append(records[(a, b)])
        elif (b, a) in records:
            out.append(records[(b, a)].reversed())
    return out


def _region_geodesic(
    occupied: NDArray[np.bool_],
    region: NDArray[np.bool_],
    start: NDArray[np.float64],
    goal: NDArray[np.float64],
) -> NDArray[np.float64] | None:
    """A grid path from ``start`` to ``goal`` through the free pixels of ``region`` (searched
    inside the region's bounding box), or None when the region does not connect them."""
    rows, cols = np.nonzero(region & ~occupied)
    if len(rows) == 0:
        return None
    r0, r1 = int(rows.min()), int(rows.max()) + 1
    c0, c1 = int(cols.min()), int(cols.max()) + 1
    offset = np.array([c0, r0], dtype=np.float64)
    sub = occupied[r0:r1, c0:c1] | ~region[r0:r1, c0:c1]
    path = grid_path(sub, start - offset, goal - offset)
    if path is None:
        return None
    path = path + offset
    path[0], path[-1] = start, goal  # exactly, not through the float round trip
    return path


def _discs(
    shape: tuple[int, int], centres: tuple[NDArray[np.float64], ...], radius: float
) -> NDArray[np.bool_]:
    """Pixels whose centre lies within ``radius`` (at least one pixel) of a centre."""
    h, w = shape
    out = np.zeros(shape, dtype=bool)
    r = max(radius, 1.0)
    for c in centres:
        x, y = float(c[0]), float(c[1])
        r0, r1 = max(0, math.floor(y - r)), min(h, math.ceil(y + r) + 1)
        c0, c1 = max(0, math.floor(x - r)), min(w, math.ceil(x + r) + 1)
        ys, xs = np.mgrid[r0:r1, c0:c1]
        out[r0:r1, c0:c1] |= np.hypot(xs + 0.5 - x, ys + 0.5 - y) <= r
    return out


def _dilate(mask: NDArray[np.bool_], radius: float) -> NDArray[np.bool_]:
    """Pixels within ``radius`` of the mask (Euclidean)."""
    from scipy import ndimage

    if not mask.any():
        return mask
    return ndimage.distance_transform_edt(~mask) <= radius


class SRegFieldPlanner(SRegPlanner):
    """``sreg`` with its pair predictions read off one learned distance field per goal
    (the distance-field network; :mod:`sandreg.models.field_pairs`): M network passes
    instead of M(M-1)/2.  The tour, region-guided legs, fallback, refinement and tour repair are
    ``sreg``'s.

    Args:
        weights: the field network's ``.onnx`` file (default: the shipped one); it runs in
            OpenVINO.
        band_rel, band_px: the geodesic band's slack
            (:class:`~sandreg.models.field_pairs.FieldPairPredictor`).
        join_bands: raise a band the fields cut to the slack above its lowest joining
            level (the predictor's ``join``; default True).
        batch_size, threads, lengths, predictor and the rest: as :class:`SRegPlanner`'s.
    """

    name = "sreg-field"

    def __init__(
        self,
        weights: str | os.PathLike[str] | None = None,
        batch_size: int | None = None,
        threads: int | None = None,
        lengths: str = "region",
        band_rel: float = BAND_REL,
        band_px: float = BAND_PX,
        join_bands: bool = True,
        predictor: PairPredictor | None = None,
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
        if weights is not None and os.path.splitext(os.fspath(weights))[1].lower() != ".onnx":
            raise ValueError(f"weights must be a field network's .onnx file, got {weights}")
        if not (band_rel >= 0 and band_px >= 0 and math.isfinite(band_rel + band_px)):
            raise ValueError(f"band_rel and band_px must be >= 0, got {band_rel}, {band_px}")
        super().__init__(
            None,
            runtime="openvino",
            batch_size=batch_size,
            threads=threads,
            lengths=lengths,
            predictor=predictor,
            k=k,
            max_samples=max_samples,
            step_size=step_size,
            goal_bias=goal_bias,
            threshold=threshold,
            refine=refine,
            widen_px=widen_px,
            fallback_samples=fallback_samples,
            repair_rounds=repair_rounds,
            connect_regions=connect_regions,
            tour_method=tour_method,
        )
        self.weights = weights
        self.band_rel, self.band_px = float(band_rel), float(band_px)
        self.join_bands = bool(join_bands)

    def load(self) -> float:
        with self._lock:
            if self.predictor is not None:
                return 0.0
            from sandreg.models.runtime import OpenVinoFieldPredictor

            t0 = time.perf_counter()
            self.predictor = OpenVinoFieldPredictor(
                self.weights,
                batch_size=self.batch_size or 8,
                threads=self.threads,
                band_rel=self.band_rel,
                band_px=self.band_px,
                lengths=self.lengths,
                join=self.join_bands,
            )
            return time.perf_counter() - t0
