"""Grid search: one move rule, one cost rule and one connectivity for every search (the C
kernels, SciPy's Dijkstra, grid paths), each checked against a brute-force statement."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from conftest import random_grid
from sandreg.geometry.grid import (
    MOVES,
    cells_at,
    components,
    grid_distances,
    masked_astar,
    move_cost,
    moves,
    shortest_cells,
    sparse_graph,
)
from sandreg.geometry.paths import grid_path
from sandreg.geometry.segments import path_length


def _may_move(free: np.ndarray, r: int, c: int, dr: int, dc: int) -> bool:
    """The rule, one pixel at a time: both pixels free (and inside), and for a diagonal
    step both pixels beside it."""
    h, w = free.shape

    def ok(rr: int, cc: int) -> bool:
        return 0 <= rr < h and 0 <= cc < w and bool(free[rr, cc])

    if not (ok(r, c) and ok(r + dr, c + dc)):
        return False
    return not (dr and dc) or (ok(r + dr, c) and ok(r, c + dc))


def _astar(free, inside, penalty, a, b, greed=0.0, heuristic=None):  # type: ignore[no-untyped-def]
    n = free.size
    return masked_astar(
        free,
        inside,
        penalty,
        a,
        b,
        greed,
        np.full(n, np.inf),
        np.zeros(n, bool),
        np.empty(n, np.int64),
        np.empty(0) if heuristic is None else heuristic,
    )


def _cost(chain: np.ndarray, free: np.ndarray, cost: np.ndarray) -> float:
    """A chain's cost by the rules, each step checked to be a legal move."""
    w = free.shape[1]
    total = 0.0
    for u, v in itertools.pairwise(chain.tolist()):
        (ur, uc), (vr, vc) = divmod(u, w), divmod(v, w)
        dr, dc = vr - ur, vc - uc
        assert max(abs(dr), abs(dc)) == 1 and _may_move(free, ur, uc, dr, dc)
        total += move_cost(math.hypot(dr, dc), cost.flat[u], cost.flat[v])
    return total


def _pair(rng: np.random.Generator, free: np.ndarray) -> tuple[int, int]:
    cells = np.flatnonzero(free)
    a, b = rng.choice(cells, 2, replace=False)
    return int(a), int(b)


def test_moves_are_the_rule_pixel_by_pixel(rng) -> None:
    for _ in range(20):
        free = ~random_grid(rng, int(rng.integers(1, 12)), int(rng.integers(1, 12)), 0.35)
        for neighbours in (4, 8):
            steps = moves(free, neighbours)
            assert [(s.dr, s.dc, s.length) for s in steps] == list(MOVES[: neighbours // 2])
            for s in steps:
                want = np.array(
                    [
                        [_may_move(free, r, c, s.dr, s.dc) for c in range(free.shape[1])]
                        for r in range(free.shape[0])
                    ],
                    dtype=bool,
                ).reshape(free.shape)
                assert np.array_equal(s.ok, want)
    with pytest.raises(ValueError, match="neighbours"):
        moves(np.ones((3, 3), bool), 6)


def test_grid_distances_are_dijkstras_on_the_same_moves() -> None:
    """The bucketed Dijkstra (C) against SciPy's on the sparse graph of :func:`moves`
    (Python): the same distances, bit for bit (a maze, and a random grid)."""
    from scipy.sparse.csgraph import dijkstra

    from sandreg.maps.families import generate_map

    maze = generate_map("maze_widths", np.random.default_rng(3), 96)
    speckle = random_grid(np.random.default_rng(4), 70, 90, 0.3)
    for occ in (maze, speckle):
        free = np.ascontiguousarray(~occ)
        graph = sparse_graph(free.shape, moves(free))
        for source in np.flatnonzero(free.ravel())[[0, 500, -1]]:
            want = dijkstra(graph, directed=False, indices=int(source))
            assert np.array_equal(grid_distances(free, int(source)), want)


def test_every_search_keeps_the_same_moves_and_costs(rng) -> None:
    """SciPy's Dijkstra, the C A* (plain and guided by the exact distances) and grid_path
    find paths of one cost, made of legal moves: among equal-cost paths they may pick
    different ones."""
    checked = 0
    for k in range(40):
        occ = random_grid(rng, 30, 40, 0.3)
        free = np.ascontiguousarray(~occ)
        a, b = _pair(rng, free)
        dist = grid_distances(free, b)
        joined = np.isfinite(dist[a])
        ones = np.ones(free.shape)
        scipy_path = shortest_cells(free, a, b)
        assert (scipy_path is not None) == joined
        w = free.shape[1]
        start = np.array([a % w + 0.5, a // w + 0.5])
        goal = np.array([b % w + 0.5, b // w + 0.5])
        through = grid_path(occ, start, goal)
        assert (through is not None) == joined
        for heuristic in (None, dist):
            assert bool(len(_astar(free, free, 1.0, a, b, 1.0, heuristic))) == joined
        if not joined:
            continue
        checked += 1
        assert scipy_path is not None and through is not None
        length = _cost(scipy_path, free, ones)
        assert length == pytest.approx(dist[a], rel=1e-12)
        assert path_length(through) == pytest.approx(length, rel=1e-12)  # centre to centre
        for heuristic in (None, dist):
            assert _cost(_astar(free, free, 1.0, a, b, 1.0, heuristic), free, ones) == (
                pytest.approx(length, rel=1e-12)
            )
        # a penalty outside a mask: the A* and SciPy on the same cell costs
        inside = rng.random(free.shape) < 0.5
        penalty = 4.0 if k % 2 else 1.5
        cost = np.where(inside, 1.0, penalty)
        cheapest = shortest_cells(free, a, b, cost=cost)
        assert cheapest is not None
        want = _cost(cheapest, free, cost)
        assert _cost(_astar(free, inside, penalty, a, b), free, cost) == pytest.approx(
            want, rel=1e-12
        )
        four = shortest_cells(free, a, b, neighbours=4)
        assert four is not None and np.all(np.abs(np.diff(four)) != w + 1)
    assert checked >= 20


def test_components_are_what_the_searches_join(rng) -> None:
    """With 8 neighbours and no corner cutting a grid path joins exactly the 4-connected
    components (a pinch point joins nothing)."""
    occ = np.zeros((6, 6), bool)
    occ[:3, 3] = occ[3, :3] = True  # the top-left 3 x 3 touches the rest at a pinch only
    free = ~occ
    labels = components(free)
    assert labels[2, 2] != labels[3, 3]
    assert not np.isfinite(grid_distances(free, 2 * 6 + 2)[3 * 6 + 3])
    for _ in range(10):
        occ = random_grid(rng, 25, 25, 0.4)
        free = np.ascontiguousarray(~occ)
        labels = components(free)
        assert np.all(labels[occ] == -1)
        for source in np.flatnonzero(free)[:3]:
            reached = np.isfinite(grid_distances(free, int(source))).reshape(free.shape)
            assert np.array_equal(reached, labels == labels.flat[source])


def test_cells_at_inside_on_an_edge_and_on_a_corner() -> None:
    free = np.ones((4, 5), bool)
    free[1, 1] = False
    assert cells_at(free, (2.5, 0.25)) == [2]
    assert cells_at(free, (2.0, 0.5)) == [1, 2]  # on a vertical edge: both sides
    assert cells_at(free, (2.0, 2.0)) == [5 + 2, 10 + 1, 10 + 2]  # a corner, (1, 1) occupied
    assert cells_at(free, (1.5, 1.5)) == []  # in the occupied pixel
    assert cells_at(free, (0.0, 0.0)) == [0]  # the map's corner
    assert cells_at(free, (5.0, 4.0)) == [3 * 5 + 4]
    assert cells_at(free, (5.5, 1.0)) == []  # outside


def test_move_cost_is_the_length_times_the_mean_in_the_costs_dtype() -> None:
    a = np.float32([0.05, 1.05])
    b = np.float32([0.55, 0.05])
    got = move_cost(1.0, a, b)
    assert got.dtype == np.float32 and np.array_equal(got, np.float32(0.5) * (a + b))
    assert move_cost(math.sqrt(2.0), 1.0, 1.0) == math.sqrt(2.0)
    assert move_cost(2.0, 1.0, 4.0) == 5.0


def test_shortest_cells_ends_and_refusals() -> None:
    free = np.ones((3, 4), bool)
    free[:, 2] = False
    assert shortest_cells(free, 0, 3) is None  # a wall between
    one = shortest_cells(free, 5, 5)
    assert one is not None and one.tolist() == [5]
    path = shortest_cells(free, 0, 9)
    assert path is not None and path[0] == 0 and path[-1] == 9
    with pytest.raises(IndexError, match="target"):
        shortest_cells(free, 0, 12)
