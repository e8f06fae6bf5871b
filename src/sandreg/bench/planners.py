"""``sandreg bench planners``: speed and quality of the single-query planners.

For each planner and bundled scenario, the queries are the scenario's goal pairs that do not
see each other (straight lines are trivial), each run with several seeds and the paper's
budget of 2000 samples.  Reported per row (medians over runs): samples (iterations) per
second, time and cost to the first solution, the cost after the whole budget, costs as ratios
to the exact optimum (the oracle), and the success rate.  When the optional ``ompl`` package
is installed, OMPL's RRT* (C++, with a Python validity callback on the same map and step
size) runs the same queries side by side.
"""

from __future__ import annotations

import itertools
import math
import platform
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from sandreg.geometry.oracle import shortest_path
from sandreg.maps.occupancy import OccupancyMap
from sandreg.planners.rrt import Budget, get_single_planner, list_single_planners
from sandreg.scenarios import load_scenario


@dataclass
class Run:
    planner: str
    scenario: str
    query: tuple[int, int]
    seed: int
    success: bool
    samples: int
    time_s: float
    first_time_s: float
    first_cost_ratio: float
    cost_ratio: float


@dataclass
class Row:
    planner: str
    scenario: str
    runs: int
    success_rate: float
    samples_per_s: float
    first_time_ms: float
    first_cost_ratio: float
    cost_ratio: float
    time_ms: float


def queries(m: OccupancyMap, goals: np.ndarray, k: int) -> list[tuple[int, int]]:
    out = []
    for i, j in itertools.combinations(range(len(goals)), 2):
        if not m.segment_free(goals[i], goals[j]):
            out.append((i, j))
        if len(out) == k:
            break
    return out


def _median(v: list[float]) -> float:
    finite = [x for x in v if math.isfinite(x)]
    return float(np.median(finite)) if finite else math.nan


def summarise(runs: list[Run]) -> list[Row]:
    rows = []
    keys = sorted({(r.planner, r.scenario) for r in runs}, key=lambda k: (k[1], k[0]))
    for planner, scenario in keys:
        rs = [r for r in runs if r.planner == planner and r.scenario == scenario]
        ok = [r for r in rs if r.success]
        rows.append(
            Row(
                planner=planner,
                scenario=scenario,
                runs=len(rs),
                success_rate=len(ok) / len(rs),
                samples_per_s=_median([r.samples / r.time_s for r in rs if r.time_s > 0]),
                first_time_ms=_median([r.first_time_s * 1e3 for r in ok]),
                first_cost_ratio=_median([r.first_cost_ratio for r in ok]),
                cost_ratio=_median([r.cost_ratio for r in ok]),
                time_ms=_median([r.time_s * 1e3 for r in rs]),
            )
        )
    return rows


def _ompl_runner(m: OccupancyMap, step: float) -> Callable[..., Run] | None:
    try:
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou
    except ImportError:
        return None
    ou.setLogLevel(ou.LOG_NONE)
    h, w = m.shape
    occ = m.occupied

    def valid(state: Any) -> bool:
        x, y = state[0], state[1]
        return 0 <= x < w and 0 <= y < h and not occ[int(y), int(x)]

    def run(
        scenario: str,
        query: tuple[int, int],
        start: np.ndarray,
        goal: np.ndarray,
        seed: int,
        budget: int,
        exact: float,
    ) -> Run:
        ou.RNG.setSeed(seed + 1)
        space = ob.RealVectorStateSpace(2)
        bounds = ob.RealVectorBounds(2)
        bounds.setLow(0, 0.0)
        bounds.setHigh(0, float(w))
        bounds.setLow(1, 0.0)
        bounds.setHigh(1, float(h))
        space.setBounds(bounds)
        ss = og.SimpleSetup(space)
        ss.setStateValidityChecker(valid)
        # check motions every 0.5 px, as a pixel-grid collision checker would
        ss.getSpaceInformation().setStateValidityCheckingResolution(0.5 / math.hypot(w, h))
        s, g = space.allocState(), space.allocState()
        s[0], s[1], g[0], g[1] = float(start[0]), float(start[1]), float(goal[0]), float(goal[1])
        ss.setStartAndGoalStates(s, g, step)
        planner = og.RRTstar(ss.getSpaceInformation())
        planner.setRange(step)
        ss.setPlanner(planner)
        ss.setup()
        first: list[float] = []
        t0 = time.perf_counter()

        def stop() -> bool:
            if not first:
                best = planner.bestCost().value()
                if math.isfinite(best) and best < 1e300:
                    first.extend([time.perf_counter() - t0, best])
            return planner.numIterations() >= budget

        ss.solve(ob.PlannerTerminationCondition(stop))
        elapsed = time.perf_counter() - t0
        ok = ss.getProblemDefinition().hasExactSolution()
        cost = ss.getSolutionPath().length() if ok else math.inf
        return Run(
            "ompl-rrt-star",
            scenario,
            query,
            seed,
            bool(ok),
            int(planner.numIterations()),
            elapsed,
            first[0] if first else math.nan,
            (first[1] / exact) if first else math.inf,
            cost / exact,
        )

    return run


def bench_planners(
    scenarios: list[str],
    *,
    n_queries: int = 5,
    seeds: int = 5,
    budget: int = 2000,
    step_size: float = 8.0,
    with_ompl: bool = True,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    runs: list[Run] = []
    for name in scenarios:
        sc = load_scenario(name)
        qs = queries(sc.map, sc.goals, n_queries)
        exact = {q: shortest_path(sc.map.occupied, sc.goals[q[0]], sc.goals[q[1]])[0] for q in qs}
        planners = {
            n: get_single_planner(n, step_size=step_size, chunk=32) for n in list_single_planners()
        }
        # warm the compiled code outside the timings
        planners["rrt-star"].plan(
            sc.map,
            sc.goals[qs[0][0]],
            sc.goals[qs[0][1]],
            rng=np.random.default_rng(0),
            budget=Budget(50),
        )
        ompl_run = _ompl_runner(sc.map, step_size) if with_ompl else None
        for q in qs:
            a, b = sc.goals[q[0]], sc.goals[q[1]]
            for seed in range(seeds):
                for pname, planner in planners.items():
                    r = planner.plan(
                        sc.map, a, b, rng=np.random.default_rng(seed), budget=Budget(budget)
                    )
                    runs.append(
                        Run(
                            pname,
                            name,
                            q,
                            seed,
                            r.success,
                            r.samples,
                            r.time_s,
                            r.first_solution_time_s,
                            r.first_solution_cost / exact[q],
                            r.cost / exact[q],
                        )
                    )
                if ompl_run is not None:
                    runs.append(ompl_run(name, q, a, b, seed, budget, exact[q]))
            if progress:
                progress(f"{name} {q}")
    rows = summarise(runs)
    ratio = {}
    for name in scenarios:
        ours = next((r for r in rows if r.planner == "rrt-star" and r.scenario == name), None)
        theirs = next(
            (r for r in rows if r.planner == "ompl-rrt-star" and r.scenario == name), None
        )
        if ours and theirs:
            ratio[name] = ours.samples_per_s / theirs.samples_per_s
    return {
        "benchmark": "planners",
        "settings": {
            "scenarios": scenarios,
            "queries": n_queries,
            "seeds": seeds,
            "budget": budget,
            "step_size": step_size,
        },
        "machine": {
            "python": platform.python_version(),
            "processor": platform.processor(),
            "platform": platform.platform(),
        },
        "rows": [asdict(r) for r in rows],
        "rrt_star_speedup_over_ompl": ratio,
        "runs": [asdict(r) for r in runs],
    }


def format_table(doc: dict[str, Any]) -> str:
    head = (
        f"{'scenario':9s} {'planner':15s} {'runs':>4s} {'success':>7s} {'samples/s':>10s} "
        f"{'first ms':>9s} {'first/opt':>9s} {'final/opt':>9s} {'time ms':>8s}"
    )
    lines = [head, "-" * len(head)]
    for r in doc["rows"]:
        lines.append(
            f"{r['scenario']:9s} {r['planner']:15s} {r['runs']:4d} {r['success_rate']:7.0%} "
            f"{r['samples_per_s']:10.0f} {r['first_time_ms']:9.2f} {r['first_cost_ratio']:9.3f} "
            f"{r['cost_ratio']:9.3f} {r['time_ms']:8.1f}"
        )
    for name, x in doc["rrt_star_speedup_over_ompl"].items():
        lines.append(f"{name}: our RRT* runs {x:.1f}x OMPL's RRT* samples/s (same queries)")
    return "\n".join(lines)
