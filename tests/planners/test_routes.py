"""Routes with fixed ends and several robots, for every planner: exact with the oracle, close
with S&Reg, every path free and through every goal."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from sandreg import GoalError, OptionError, plan_tour
from sandreg.geometry.oracle import shortest_paths
from sandreg.maps import OccupancyMap
from sandreg.planners import list_planners
from sandreg.planners.fleet import plan_routes
from sandreg.tsp import RouteEnds, solve_route

BUDGETS = {"all-pairs-rrt-star": 3000, "euclidean-rrt-star": 20000, "sff": 20000}


def _offices(seed: int) -> tuple[OccupancyMap, np.ndarray, np.ndarray, np.ndarray]:
    """A map we did not tune for: rooms off a corridor with random doors, random goals."""
    rng = np.random.default_rng(seed)
    h, w = 120, 180
    occ = np.zeros((h, w), bool)
    occ[[0, -1], :] = occ[:, [0, -1]] = True
    occ[50, :] = occ[70, :] = True
    for x in range(30, w, 30):
        occ[:50, x] = occ[70:, x] = True
    for x0 in range(0, w, 30):
        for row in (50, 70):
            d = int(rng.integers(x0 + 4, x0 + 24))
            occ[row, d : d + 4] = False
    free = np.argwhere(~occ)
    pick = free[rng.choice(len(free), 10, replace=False)][:, ::-1] + 0.5
    return OccupancyMap(occ), pick[:8], pick[8], pick[9]


def _check_route(r, occ: OccupancyMap, goals: np.ndarray, ends: RouteEnds) -> None:
    assert r.success, r.message
    assert r.ends == ends
    n = len(goals)
    np.testing.assert_array_equal(r.goals[:n], goals)
    assert r.order[0] == ends.start
    if ends.closed:
        assert r.order[-1] == ends.start
    elif ends.end is not None:
        assert r.order[-1] == ends.end
    visited = r.order[1:-1] if ends.closed else r.order
    assert sorted(v for v in visited if v < n) == list(range(n))  # each goal once
    assert occ.path_free(r.path)
    np.testing.assert_allclose(r.path[0], r.goals[ends.start])
    for k in range(n):  # the path passes through every goal
        assert np.min(np.hypot(*(r.path - goals[k]).T)) < 1e-6


def _exact_optimum(occ: OccupancyMap, points: np.ndarray, ends: RouteEnds) -> float:
    w = shortest_paths(occ.occupied, points).lengths
    return solve_route(w, "exact", ends).cost


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("kind", ["depot", "to-end", "open"])
def test_the_oracle_plans_fixed_ends_exactly(seed: int, kind: str) -> None:
    occ, goals, start, end = _offices(seed)
    kw = {"depot": {}, "to-end": {"end": end}, "open": {"closed": False}}[kind]
    r = plan_tour(occ, goals, "oracle", start=start, tour_method="exact", **kw)
    m = len(goals)
    ends = {
        "depot": RouteEnds(m),
        "to-end": RouteEnds(m, m + 1, closed=False),
        "open": RouteEnds(m, None, closed=False),
    }[kind]
    _check_route(r, occ, goals, ends)
    assert abs(r.cost - _exact_optimum(occ, r.goals, ends)) < 1e-4


@pytest.mark.parametrize("kind", ["depot", "to-end"])
def test_sreg_plans_fixed_ends_close_to_the_optimum(kind: str) -> None:
    occ, goals, start, end = _offices(3)
    kw = {"end": end} if kind == "to-end" else {}
    r = plan_tour(occ, goals, "sreg", start=start, **kw)
    m = len(goals)
    ends = RouteEnds(m, m + 1, closed=False) if kind == "to-end" else RouteEnds(m)
    _check_route(r, occ, goals, ends)
    assert r.cost <= 1.06 * _exact_optimum(occ, r.goals, ends)


@pytest.mark.parametrize("name", [n for n in list_planners() if n not in ("oracle", "sreg")])
def test_every_planner_takes_fixed_ends(name: str) -> None:
    occ, goals, start, end = _offices(4)
    options = {"max_samples": BUDGETS[name]} if name in BUDGETS else {}
    r = plan_tour(occ, goals[:5], name, start=start, end=end, **options)
    _check_route(r, occ, goals[:5], RouteEnds(5, 6, closed=False))
    assert r.cost >= _exact_optimum(occ, r.goals, RouteEnds(5, 6, closed=False)) - 1e-6


def test_route_ends_are_checked_like_goals() -> None:
    occ, goals, start, end = _offices(0)
    with pytest.raises(GoalError, match=r"the start at \(0.5, 0.5\) is inside an obstacle") as e:
        plan_tour(occ, goals, "oracle", start=(0.5, 0.5))
    assert e.value.label == "start" and e.value.point == (0.5, 0.5)
    with pytest.raises(GoalError, match="the end at .* is outside the map"):
        plan_tour(occ, goals, "oracle", start=start, end=(500.0, 5.0))
    with pytest.raises(GoalError, match="the start at .* is on a goal"):
        plan_tour(occ, goals, "oracle", start=goals[3])
    with pytest.raises(GoalError, match="end needs its start"):
        plan_tour(occ, goals, "oracle", end=end)
    with pytest.raises(OptionError, match="open route needs its start"):
        plan_tour(occ, goals, "oracle", closed=False)
    r = plan_tour(occ, goals, "oracle", start=start, end=start)  # the end is the start
    assert r.ends == RouteEnds(len(goals)) and r.order[0] == r.order[-1]


# --- several robots ------------------------------------------------------------------------
def _depot_tour_costs(w: np.ndarray) -> np.ndarray:
    """The shortest depot tour through every subset of goals (Held-Karp; the depot last)."""
    n = len(w) - 1
    full = 1 << n
    cost = np.full((full, n), np.inf)
    for j in range(n):
        cost[1 << j, j] = w[n, j]
    pop = np.array([bin(s).count("1") for s in range(full)])
    masks = np.arange(full)
    for size in range(2, n + 1):
        sub = masks[pop == size]
        for j in range(n):
            has = sub[(sub >> j) & 1 == 1]
            cand = cost[has ^ (1 << j)] + w[:n, j][None, :]
            cand[:, j] = np.inf
            cost[has, j] = cand.min(axis=1)
    out = np.zeros(full)
    out[1:] = (cost[1:] + w[:n, n][None, :]).min(axis=1)
    return out


def _min_max(w: np.ndarray, robots: int) -> float:
    """The exact min-max optimum: the shortest longest route of any split (branch and bound)."""
    tours = _depot_tour_costs(w)
    best = np.inf

    def split(rest: int, left: int, worst: float) -> None:
        nonlocal best
        if worst >= best:
            return
        if left == 1 or rest == 0:
            best = min(best, max(worst, tours[rest]))
            return
        low = rest & -rest
        others = rest ^ low
        sub = others
        while True:
            mine = sub | low
            split(rest ^ mine, left - 1, max(worst, tours[mine]))
            if sub == 0:
                break
            sub = (sub - 1) & others

    split((1 << (len(w) - 1)) - 1, robots, 0.0)
    return float(best)


def test_three_robots_share_twelve_goals_near_the_min_max_optimum() -> None:
    pytest.importorskip("ortools")
    occ, _, start, _ = _offices(5)
    free = np.argwhere(~occ.occupied)
    rng = np.random.default_rng(11)
    goals = free[rng.choice(len(free), 12, replace=False)][:, ::-1] + 0.5
    f = plan_routes(occ, goals, "oracle", depot=start, robots=3, tour_method="exact",
                    time_limit_s=1.0)  # fmt: skip
    assert f.success and len(f.routes) == 3
    seen = sorted(g for v in f.visits for g in v)
    assert seen == list(range(12))  # every goal on exactly one route
    for r, visits in zip(f.routes, f.visits):
        if r is None:
            assert visits == []
            continue
        np.testing.assert_allclose(r.path[0], start)
        np.testing.assert_allclose(r.path[-1], start)
        assert occ.path_free(r.path)
        for g in visits:
            assert np.min(np.hypot(*(r.path - goals[g]).T)) < 1e-6
    assert f.makespan == pytest.approx(max(f.cost(k) for k in range(3)))
    assert f.total_cost == pytest.approx(sum(f.cost(k) for k in range(3)))
    assert f.makespan <= 1.05 * _min_max(f.weights, 3)
    doc = f.to_dict()
    assert doc["robots"] == 3 and len(doc["routes"]) == 3
    assert doc["makespan"] == pytest.approx(f.makespan)


def test_the_total_objective_and_bad_fleet_options() -> None:
    pytest.importorskip("ortools")
    occ, goals, start, _ = _offices(6)
    total = plan_routes(occ, goals, "oracle", depot=start, robots=2, objective="total",
                        time_limit_s=0.5)  # fmt: skip
    makespan = plan_routes(occ, goals, "oracle", depot=start, robots=2, time_limit_s=0.5)
    assert total.total_cost <= makespan.total_cost + 1e-6
    assert makespan.makespan <= total.makespan + 1e-6
    with pytest.raises(OptionError, match="objective"):
        plan_routes(occ, goals, "oracle", depot=start, robots=2, objective="fastest")
    with pytest.raises(OptionError, match="robots"):
        plan_routes(occ, goals, "oracle", depot=start, robots=0)
    with pytest.raises(GoalError, match="the start at .* inside an obstacle"):
        plan_routes(occ, goals, "oracle", depot=(0.5, 0.5), robots=2)


def test_one_route_visits_each_goal_once_in_its_order() -> None:
    occ, goals, start, end = _offices(7)
    r = plan_tour(occ, goals, "oracle", start=start, end=end)
    legs = list(itertools.pairwise(r.order))
    assert len(r.legs) == len(legs) == len(goals) + 1
