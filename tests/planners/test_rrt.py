"""Contract tests over every registered single-query planner, and RRT* convergence."""

from __future__ import annotations

import numpy as np
import pytest

from independent import ShapelyChecker
from sandreg.errors import GoalError, RegistryError
from sandreg.geometry import path_length, shortest_path
from sandreg.maps import OccupancyMap
from sandreg.planners.rrt import Budget, get_single_planner, list_single_planners
from sandreg.scenarios import load_scenario

SIMPLE = load_scenario("simple")
QUERY = (SIMPLE.goals[0], SIMPLE.goals[1])  # blocked straight line


@pytest.mark.parametrize("name", list_single_planners())
class TestContract:
    def test_path_is_valid(self, name) -> None:
        p = get_single_planner(name)
        r = p.plan(SIMPLE.map, *QUERY, rng=np.random.default_rng(1), budget=Budget(4000))
        assert r.success and r.reason == ""
        np.testing.assert_allclose(r.path[0], QUERY[0])
        np.testing.assert_allclose(r.path[-1], QUERY[1])
        assert SIMPLE.map.path_free(r.path)
        assert ShapelyChecker(SIMPLE.map.occupied).path_free(r.path)
        assert r.cost == pytest.approx(path_length(r.path))
        assert r.cost >= shortest_path(SIMPLE.map.occupied, *QUERY)[0] - 1e-9
        assert len(r.tree_nodes) == r.nodes and r.tree_parents[0] == -1

    def test_same_seed_same_result(self, name) -> None:
        p = get_single_planner(name)
        a = p.plan(SIMPLE.map, *QUERY, rng=np.random.default_rng(7), budget=Budget(1500))
        b = p.plan(SIMPLE.map, *QUERY, rng=np.random.default_rng(7), budget=Budget(1500))
        assert a.success == b.success and np.array_equal(a.path, b.path)
        assert np.array_equal(a.tree_nodes, b.tree_nodes)

    def test_budget_is_respected(self, name) -> None:
        p = get_single_planner(name)
        r = p.plan(SIMPLE.map, *QUERY, rng=np.random.default_rng(2), budget=Budget(300))
        assert r.samples <= 300 and r.nodes <= 301
        r = p.plan(
            SIMPLE.map,
            *QUERY,
            rng=np.random.default_rng(2),
            budget=Budget(10**6, time_limit_s=0.05),
        )
        assert r.time_s < 2.0 and r.samples < 10**6

    def test_unreachable_goal_fails_fast(self, name) -> None:
        g = np.zeros((50, 50), bool)
        g[:, 25] = True
        r = get_single_planner(name).plan(
            OccupancyMap(g), (5.5, 5.5), (45.5, 45.5), rng=np.random.default_rng(0)
        )
        assert not r.success and "unreachable" in r.reason and r.samples == 0

    def test_no_path_within_budget_is_reported(self, name) -> None:
        sc = load_scenario("complex")
        r = get_single_planner(name).plan(
            sc.map, sc.goals[0], sc.goals[5], rng=np.random.default_rng(0), budget=Budget(50)
        )
        assert not r.success and "within 50 samples" in r.reason

    def test_a_free_straight_line_needs_no_samples(self, name) -> None:
        a, b = (5.5, 5.5), (20.5, 9.5)
        assert SIMPLE.map.segment_free(a, b)
        r = get_single_planner(name).plan(SIMPLE.map, a, b, rng=np.random.default_rng(0))
        assert r.success and r.samples == 0 and r.nodes == 1 and r.reason == ""
        np.testing.assert_array_equal(r.path, [a, b])
        assert r.first_solution_samples == 0 and r.first_solution_cost == r.cost
        assert r.first_solution_time_s == 0.0

    def test_every_outcome_reports_its_tree(self, name) -> None:
        """Found, not found within the budget, unreachable, straight: one shape of result."""
        g = np.zeros((50, 50), bool)
        g[:, 25] = True
        split = OccupancyMap(g)
        queries = [
            (SIMPLE.map, *QUERY, 3000),
            (SIMPLE.map, *QUERY, 5),
            (split, (5.5, 5.5), (45.5, 45.5), 100),
            (split, (5.5, 5.5), (10.5, 40.5), 100),
        ]
        for occ, a, b, n in queries:
            r = get_single_planner(name).plan(
                occ, a, b, rng=np.random.default_rng(4), budget=Budget(n)
            )
            assert r.nodes == len(r.tree_nodes) == len(r.tree_parents) >= 1
            assert r.tree_parents[0] == -1 and r.samples <= n
            assert r.success == (len(r.path) >= 2) == np.isfinite(r.cost) == (r.reason == "")
            assert r.sampler == "goal-biased" and not r.fell_back

    def test_bad_points(self, name) -> None:
        with pytest.raises(GoalError, match="obstacle"):
            get_single_planner(name).plan(
                SIMPLE.map, (70.5, 50.5), QUERY[1], rng=np.random.default_rng(0)
            )


def test_rrt_star_rewires_and_rrt_stops_first() -> None:
    rng = np.random.default_rng(3)
    star = get_single_planner("rrt-star").plan(SIMPLE.map, *QUERY, rng=rng, budget=Budget(3000))
    assert star.rewires > 0 and star.samples == 3000
    rrt = get_single_planner("rrt").plan(
        SIMPLE.map, *QUERY, rng=np.random.default_rng(3), budget=Budget(3000)
    )
    assert rrt.samples == rrt.first_solution_samples < 3000 and rrt.rewires == 0


@pytest.mark.slow
def test_rrt_star_cost_falls_with_budget() -> None:
    """Mean cost over 20 seeds falls 500 -> 2000 -> 8000 and ends within 5% of the optimum."""
    opt = shortest_path(SIMPLE.map.occupied, *QUERY)[0]
    planner = get_single_planner("rrt-star")
    means = []
    for budget in (500, 2000, 8000):
        costs = [
            planner.plan(
                SIMPLE.map, *QUERY, rng=np.random.default_rng(s), budget=Budget(budget)
            ).cost
            for s in range(20)
        ]
        assert np.all(np.isfinite(costs))
        means.append(float(np.mean(costs)))
    assert means[0] > means[1] > means[2]
    assert means[2] <= 1.05 * opt


def test_registry_errors() -> None:
    with pytest.raises(RegistryError, match="rrt, rrt-star"):
        get_single_planner("prm")
