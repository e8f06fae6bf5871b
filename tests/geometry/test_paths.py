"""Path shortening and the grid fallback, cross-checked against the exact oracle."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import random_grid
from independent import ShapelyChecker
from sandreg.geometry import path_free, path_length, shortest_path
from sandreg.geometry.paths import densify, grid_path, shorten_path
from sandreg.maps import OccupancyMap


def _free_point(rng, occ) -> np.ndarray:
    rows, cols = np.nonzero(~occ)
    k = rng.integers(len(rows))
    return np.array([cols[k] + rng.random(), rows[k] + rng.random()])


def test_grid_path_is_complete_free_and_never_shorter_than_exact(rng) -> None:
    found = 0
    for _ in range(30):
        occ = random_grid(rng, 40, 50, 0.3)
        m = OccupancyMap(occ)
        a, b = _free_point(rng, occ), _free_point(rng, occ)
        path = grid_path(occ, a, b)
        same = m.component_of(a) == m.component_of(b)
        assert (path is not None) == same
        if path is None:
            continue
        found += 1
        np.testing.assert_allclose(path[0], a)
        np.testing.assert_allclose(path[-1], b)
        assert path_free(occ, path)
        exact, _ = shortest_path(occ, a, b)
        assert path_length(path) >= exact - 1e-9
    assert found >= 10


def test_shorten_keeps_ends_stays_free_and_reaches_the_optimum_of_its_class(rng) -> None:
    """From grid paths (wandering, but in a good homotopy class) on maps with few obstacles,
    shortening lands within 0.5% of the exact shortest path, and never below it."""
    ratios = []
    for _ in range(25):
        occ = np.zeros((80, 80), bool)
        for _ in range(6):
            r, c = rng.integers(5, 70, 2)
            occ[r : r + rng.integers(3, 12), c : c + rng.integers(3, 12)] = True
        a, b = _free_point(rng, occ), _free_point(rng, occ)
        raw = grid_path(occ, a, b)
        if raw is None:
            continue
        short = shorten_path(occ, raw)
        np.testing.assert_array_equal(short[0], raw[0])
        np.testing.assert_array_equal(short[-1], raw[-1])
        assert path_free(occ, short) and ShapelyChecker(occ).path_free(short)
        assert path_length(short) <= path_length(raw) + 1e-9
        exact, _ = shortest_path(occ, a, b)
        assert (
            path_length(short) >= exact - 1e-4
        )  # nothing beats the optimum (ends rounded to 1/65536 px)
        ratios.append(path_length(short) / exact)
    assert len(ratios) >= 15
    assert np.median(ratios) < 1.005


def test_shorten_around_one_corner_is_exact() -> None:
    occ = np.zeros((20, 20), bool)
    occ[5:15, 5:15] = True
    raw = np.array([[2.5, 10.5], [2.5, 17.5], [10.5, 17.5], [17.5, 17.5], [17.5, 10.5]])
    short = shorten_path(occ, densify(raw, 0.7))
    exact, _ = shortest_path(occ, raw[0], raw[-1])
    assert path_length(short) == pytest.approx(exact, rel=2e-3)
    assert path_free(occ, short)


def test_short_paths_are_returned_as_they_are() -> None:
    occ = np.zeros((5, 5), bool)
    two = np.array([[0.5, 0.5], [4.5, 4.5]])
    np.testing.assert_array_equal(shorten_path(occ, two), two)
