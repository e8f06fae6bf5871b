"""Routes with fixed ends against brute force, for every tour solver."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from sandreg.tsp import RouteEnds, list_tour_methods, solve_route


def _brute(w: np.ndarray, ends: RouteEnds) -> float:
    m, s = len(w), ends.start
    fixed = {s} | ({ends.end} if ends.end is not None and not ends.closed else set())
    best = np.inf
    for perm in itertools.permutations([v for v in range(m) if v not in fixed]):
        order = [s, *perm]
        if ends.closed:
            order.append(s)
        elif ends.end is not None:
            order.append(ends.end)
        best = min(best, sum(w[a, b] for a, b in itertools.pairwise(order)))
    return float(best)


@pytest.mark.parametrize("method", list_tour_methods())
@pytest.mark.parametrize("seed", range(6))
def test_routes_with_fixed_ends_are_optimal_on_small_cases(method: str, seed: int) -> None:
    rng = np.random.default_rng(seed)
    m = int(rng.integers(4, 9))
    pts = rng.uniform(0, 100, (m, 2))
    w = np.hypot(*(pts[:, None] - pts[None]).transpose(2, 0, 1))
    s, e = (int(v) for v in rng.choice(m, 2, replace=False))
    for ends in (RouteEnds(s), RouteEnds(s, e, closed=False), RouteEnds(s, None, closed=False)):
        t = solve_route(w, method, ends)
        assert t.order[0] == s and sorted(set(t.order)) == list(range(m))
        if ends.closed:
            assert t.order[-1] == s and len(t.order) == m + 1
        else:
            assert len(t.order) == m
            if ends.end is not None:
                assert t.order[-1] == e
        assert t.cost == pytest.approx(sum(w[a, b] for a, b in itertools.pairwise(t.order)))
        if method == "exact":
            assert t.cost == pytest.approx(_brute(w, ends), rel=1e-12)
        else:
            assert t.cost <= _brute(w, ends) * 1.0001


def test_a_closed_route_must_end_at_its_start_and_ends_must_be_nodes() -> None:
    with pytest.raises(ValueError, match="closed route ends where it starts"):
        RouteEnds(0, 2)
    with pytest.raises(ValueError, match="not a node"):
        solve_route(np.ones((3, 3)), "lkh", RouteEnds(5))
