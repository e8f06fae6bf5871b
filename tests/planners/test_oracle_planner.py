from __future__ import annotations

import itertools

import numpy as np
import pytest

from conftest import some_slow
from independent import ShapelyChecker
from sandreg.errors import GoalError, RegistryError
from sandreg.geometry import path_length
from sandreg.planners import get_planner, list_planners, plan_tour
from sandreg.scenarios import list_scenarios, load_scenario
from sandreg.tsp import solve_tour


def check_tour(result, occupancy, goals) -> None:
    """The contract every successful TourResult meets."""
    assert result.success
    m = len(goals)
    assert result.order[0] == result.order[-1] == 0
    assert sorted(result.order[:-1]) == list(range(m))
    assert len(result.legs) == m
    for (a, b), leg in zip(itertools.pairwise(result.order), result.legs):
        np.testing.assert_allclose(leg[0], goals[a], atol=1e-4)
        np.testing.assert_allclose(leg[-1], goals[b], atol=1e-4)
    np.testing.assert_allclose(result.path[0], result.path[-1])
    assert occupancy.path_free(result.path)
    assert result.cost == pytest.approx(path_length(result.path))
    assert {"tour", "paths", "total"} <= set(result.timings)
    stages = {k: v for k, v in result.timings.items() if k not in ("total", "load")}
    assert result.timings["total"] == pytest.approx(sum(stages.values()))
    # one record per leg, in the tour's direction, whose cost is that leg's length
    assert [(r.start, r.end) for r in result.leg_records] == list(itertools.pairwise(result.order))
    for rec, leg in zip(result.leg_records, result.legs):
        assert rec.cost == pytest.approx(path_length(leg))
        assert rec.raw_cost >= rec.cost - 1e-6
    assert result.complete_weights == (not result.missing_pairs)


def test_registry() -> None:
    assert "oracle" in list_planners()
    with pytest.raises(RegistryError, match="choose from: .*oracle"):
        get_planner("nope")


@pytest.mark.parametrize(
    "name",
    some_slow(["simple", "complex", *sorted(set(list_scenarios()) - {"simple", "complex"})], 2),
)
def test_oracle_on_scenarios_is_optimal_and_free(name) -> None:
    sc = load_scenario(name)
    result = plan_tour(sc.map, sc.goals, "oracle", seed=3)
    check_tour(result, sc.map, sc.goals)
    assert ShapelyChecker(sc.map.occupied).path_free(result.path)
    if len(sc.goals) <= 13:
        best = solve_tour(result.weights, "exact")
        assert result.cost == pytest.approx(best.cost, rel=1e-9)
    assert result.seed == 3


def test_unreachable_and_bad_goals() -> None:
    sc = load_scenario("simple")
    with pytest.raises(GoalError, match="goal 1"):
        plan_tour(sc.map, [sc.goals[0], [-5.0, 3.0]], "oracle")
    grid = np.zeros((10, 10), bool)
    grid[:, 5] = True
    from sandreg.maps import OccupancyMap

    with pytest.raises(GoalError, match="unreachable"):
        plan_tour(OccupancyMap(grid), [[1.5, 1.5], [8.5, 8.5]], "oracle")
