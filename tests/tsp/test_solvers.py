from __future__ import annotations

import itertools

import numpy as np
import pytest

from sandreg.errors import RegistryError
from sandreg.tsp import list_tour_methods, solve_tour, tour_cost


def _brute_force(w: np.ndarray) -> float:
    m = len(w)
    best = np.inf
    for perm in itertools.permutations(range(1, m)):
        order = [0, *perm, 0]
        best = min(best, sum(w[a, b] for a, b in itertools.pairwise(order)))
    return best


def _random_instance(rng: np.random.Generator, m: int) -> np.ndarray:
    # geodesic-like weights: Euclidean plus random detours, then symmetrised
    p = rng.random((m, 2)) * 200
    w = np.hypot(*(p[:, None] - p[None]).transpose(2, 0, 1)) * (1 + rng.random((m, m)) * 0.5)
    return (w + w.T) / 2


def test_exact_matches_brute_force(rng) -> None:
    for m in range(2, 9):
        w = _random_instance(rng, m)
        assert solve_tour(w, "exact").cost == pytest.approx(_brute_force(w))


@pytest.mark.parametrize("method", ["lkh", "fast-tsp"])
def test_heuristics_equal_exact_up_to_12(rng, method) -> None:
    for m in [*range(2, 13), 12, 12, 11, 10]:
        w = _random_instance(rng, m)
        exact = solve_tour(w, "exact")
        tour = solve_tour(w, method)
        assert tour.cost == pytest.approx(exact.cost, rel=1e-6), (m, tour, exact)


@pytest.mark.parametrize("method", ["lkh", "exact", "fast-tsp"])
def test_tour_shape(rng, method) -> None:
    for m in (2, 3, 7):
        w = _random_instance(rng, m)
        t = solve_tour(w, method)
        assert t.order[0] == t.order[-1] == 0
        assert sorted(t.order[:-1]) == list(range(m))
        assert t.cost == pytest.approx(tour_cost(w, t.order))


def test_asymmetry_is_symmetrised_and_fast(rng) -> None:
    w = _random_instance(rng, 30)
    noisy = w + rng.random(w.shape) * 1e-9
    a = solve_tour(noisy, "lkh")
    b = solve_tour((noisy + noisy.T) / 2, "lkh")
    assert a.order == b.order


def test_missing_edges_are_avoided(rng) -> None:
    w = _random_instance(rng, 8)
    w[0, 1] = w[1, 0] = np.inf
    w[2, 5] = w[5, 2] = np.inf
    for method in list_tour_methods():
        t = solve_tour(w, method)
        assert np.isfinite(t.cost), method
    # a huge number of missing edges does not overflow LKH's integer weights
    w = _random_instance(rng, 40)
    w[np.triu_indices(40, 2)] = np.inf
    w = np.minimum(w, w.T)
    t = solve_tour(w, "lkh")
    assert np.isfinite(t.cost) and sorted(t.order[:-1]) == list(range(40))


def test_errors() -> None:
    with pytest.raises(RegistryError, match="choose from: exact, fast-tsp, lkh"):
        solve_tour(np.zeros((3, 3)), "nope")
    with pytest.raises(ValueError, match="square"):
        solve_tour(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="at most 13"):
        solve_tour(np.ones((14, 14)), "exact")
