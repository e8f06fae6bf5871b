"""Exact distance fields against the exact oracle, pixel by pixel."""

from __future__ import annotations

import numpy as np
import pytest

from sandreg.geometry.fields import FieldError, geodesic_field
from sandreg.geometry.oracle import VisibilityGraph, shortest_paths
from sandreg.maps.families import generate_map
from sandreg.scenarios import load_scenario


def _check(occ: np.ndarray, goal: np.ndarray, field: np.ndarray, rng, n: int = 150) -> None:
    """The field at ``n`` random free pixel centres equals the oracle's length from the goal
    (to its fixed-point rounding) and is inf exactly where the oracle finds no path."""
    free = np.argwhere(~occ)
    pick = free[rng.choice(len(free), min(n, len(free)), replace=False)]
    exact = shortest_paths(occ, np.vstack([goal, pick[:, ::-1] + 0.5])).lengths[0, 1:]
    got = field[pick[:, 0], pick[:, 1]]
    joined = np.isfinite(exact)
    assert np.array_equal(np.isfinite(got), joined)
    np.testing.assert_allclose(got[joined], exact[joined], rtol=0, atol=1e-9)
    assert np.isinf(field[occ]).all()


@pytest.mark.parametrize("family", ["rooms_doors", "maze", "office", "slam", "city"])
def test_field_is_the_oracles_distance_at_every_pixel_checked(family, rng) -> None:
    occ = generate_map(family, rng, 96)
    free = np.argwhere(~occ)
    goal = free[rng.integers(len(free))][::-1] + rng.uniform(0.05, 0.95, 2)
    _check(occ, goal, geodesic_field(occ, goal), rng)


def test_field_on_a_bundled_map_reads_the_goal_to_goal_lengths(rng) -> None:
    sc = load_scenario("complex")
    graph = VisibilityGraph.build(sc.map.occupied)
    exact = shortest_paths(sc.map.occupied, sc.goals).lengths
    for i in (0, 7):
        field = geodesic_field(sc.map.occupied, sc.goals[i], graph=graph)
        at_goals = np.array([field[int(y), int(x)] for x, y in sc.goals])  # pixel centres
        np.testing.assert_allclose(at_goals, exact[i], atol=1e-9)
        _check(sc.map.occupied, sc.goals[i], field, rng, n=60)


def test_goal_on_a_pixel_edge_and_corner_and_a_non_square_map(rng) -> None:
    occ = np.zeros((40, 70), dtype=bool)
    occ[5:35, 30] = True  # a wall with a way round at both ends
    occ[20, 40:60] = True
    for goal in (np.array([30.0, 3.0]), np.array([31.0, 20.5]), np.array([45.0, 21.0])):
        _check(occ, goal, geodesic_field(occ, goal), rng, n=120)


def test_unjoined_pixels_are_inf_and_bad_goals_are_refused(rng) -> None:
    occ = np.zeros((30, 30), dtype=bool)
    occ[:, 14:16] = True  # two halves that never meet
    field = geodesic_field(occ, np.array([5.5, 5.5]))
    assert np.isfinite(field[:, :14]).all() and np.isinf(field[:, 14:]).all()
    assert field[5, 5] == pytest.approx(0.0) and field[5, 13] == pytest.approx(8.0)
    with pytest.raises(FieldError, match="not a free point"):
        geodesic_field(occ, np.array([14.5, 5.5]))
    other = VisibilityGraph.build(np.zeros((30, 30), dtype=bool))
    with pytest.raises(ValueError, match="another map"):
        geodesic_field(occ, np.array([5.5, 5.5]), graph=other)


@pytest.mark.parametrize(
    "pixels", ["near and sampled", pytest.param("all", marks=pytest.mark.slow)]
)
def test_goals_off_the_fixed_point_grid_get_every_pixel(pixels, rng) -> None:
    """Goals that 1/65536 px does not represent, on the row, column and diagonal of their
    pixel: every free pixel is finite and equals the oracle, the goal's own pixel included
    (the bound, the corners and the tests all measure from the rounded goal).  The fast
    variant checks the goal's 5x5 pixels and 120 others at random."""
    occ = np.zeros((32, 32), dtype=bool)
    occ[20:24, 4:28] = True
    for goal in (np.array([10.2, 5.5]), np.array([10.2, 10.2]), np.array([7.3, 29.71])):
        field = geodesic_field(occ, goal)
        assert np.isfinite(field[~occ]).all()
        free = np.argwhere(~occ)
        if pixels != "all":
            near = np.abs(free - goal[::-1].astype(int)).max(axis=1) <= 2
            pick = rng.choice(np.flatnonzero(~near), 120, replace=False)
            free = np.vstack([free[near], free[pick]])
        exact = shortest_paths(occ, np.vstack([goal, free[:, ::-1] + 0.5])).lengths[0, 1:]
        np.testing.assert_allclose(field[free[:, 0], free[:, 1]], exact, rtol=0, atol=1e-9)
