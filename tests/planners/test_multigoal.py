"""Contract tests over every registered multi-goal planner."""

from __future__ import annotations

import re

import numpy as np
import pytest

from planners.test_oracle_planner import check_tour
from sandreg.planners import get_planner, list_planners, plan_tour
from sandreg.scenarios import load_scenario


@pytest.mark.parametrize("name", list_planners())
def test_contract_on_simple(name) -> None:
    """Every planner plans the simple scenario, and does so reproducibly."""
    sc = load_scenario("simple")
    result = plan_tour(sc.map, sc.goals, name, seed=1)
    check_tour(result, sc.map, sc.goals)
    again = plan_tour(sc.map, sc.goals, name, seed=1)
    assert again.order == result.order and np.array_equal(again.path, result.path)
    assert result.weights.shape == (5, 5)
    np.testing.assert_allclose(result.weights, result.weights.T)


# budgets with which each sampling planner must connect the complex scenario (a tour whose
# legs are all found), and one with which none can (20 samples for 12 goals in a maze)
GENEROUS = {"all-pairs-rrt-star": 3000, "euclidean-rrt-star": 20000, "sff": 20000}


@pytest.mark.parametrize(
    "name",
    [
        pytest.param(n, marks=pytest.mark.slow) if n == "euclidean-rrt-star" else n
        for n in sorted(GENEROUS)
    ],
)
def test_complex_with_a_generous_budget_is_a_tour(name) -> None:
    sc = load_scenario("complex")
    r = plan_tour(sc.map, sc.goals, name, seed=0, max_samples=GENEROUS[name])
    assert r.success, r.message
    check_tour(r, sc.map, sc.goals)
    assert r.cost >= plan_tour(sc.map, sc.goals, "oracle").cost - 1e-6
    assert r.samples and 0 < r.samples
    assert all(np.isfinite(x.cost) for x in r.leg_records)


@pytest.mark.parametrize("name", sorted(GENEROUS))
def test_complex_with_a_tiny_budget_is_a_visible_failure(name, capsys) -> None:
    """No tour: success False, no path, an infinite cost and a message that names the legs
    the tour needed (each among the reported pairs); the CLI prints FAILED and exits 1."""
    from sandreg.cli.main import main

    sc = load_scenario("complex")
    r = plan_tour(sc.map, sc.goals, name, seed=0, max_samples=20)
    assert not r.success and len(r.path) == 0 and not np.isfinite(r.cost)
    named = re.findall(r"(\d+)-(\d+)", r.message)
    assert "not found" in r.message and named
    assert {(int(a), int(b)) for a, b in named} <= set(r.missing_pairs)
    assert r.samples and 0 < r.samples <= 20 * len(sc.goals) ** 2
    argv = ["plan", "--scenario", "complex", "--planner", name, "--max-samples", "20"]
    assert main(argv) == 1
    out = capsys.readouterr().out
    assert f"planner  {name}: FAILED: the tour needs legs that were not found" in out


def test_sample_budgets() -> None:
    sc = load_scenario("simple")
    m = len(sc.goals)
    r = plan_tour(sc.map, sc.goals, "all-pairs-rrt-star", max_samples=300)
    assert r.samples <= 300 * m * (m - 1) // 2
    r = plan_tour(sc.map, sc.goals, "sff", max_samples=700)
    assert r.samples <= 700
    r = plan_tour(sc.map, sc.goals, "euclidean-rrt-star", max_samples=300)
    assert r.samples <= 300 * m


def test_options_reach_the_planner() -> None:
    assert get_planner("sff", step_size=10.0).step == 10.0


@pytest.mark.parametrize("name", list_planners())
def test_unreachable_goal_is_a_reported_failure(name) -> None:
    """Called directly (bypassing plan_tour's validation), a cut-off goal fails with a reason."""
    from sandreg.maps import OccupancyMap

    grid = np.zeros((60, 60), bool)
    grid[:, 40] = True
    goals = np.array([[5.5, 5.5], [30.5, 50.5], [50.5, 30.5]])
    r = get_planner(name).plan(OccupancyMap(grid), goals, rng=np.random.default_rng(0))
    assert not r.success and r.message
    assert {(0, 2), (1, 2)} <= set(r.missing_pairs)


def test_failed_legs_keep_their_records_and_complete_weights_stay_true() -> None:
    """Euclidean RRT* has every weight (straight lines); a leg it did not find is reported
    in the message and its record (cost inf) is kept, one record per leg of the order."""
    sc = load_scenario("simple")
    r = plan_tour(sc.map, sc.goals, "euclidean-rrt-star", max_samples=100, seed=0)
    assert not r.success and r.complete_weights
    assert len(r.leg_records) == len(r.order) - 1
    assert any(not np.isfinite(x.cost) for x in r.leg_records)
    assert "not found" in r.message
