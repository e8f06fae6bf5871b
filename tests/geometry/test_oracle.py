from __future__ import annotations

import itertools

import numpy as np
import pytest
from PIL import Image

from conftest import some_slow
from reference import ref_corner_edges, ref_shortest_path
from sandreg.geometry import (
    VisibilityGraph,
    oracle,
    path_free,
    path_length,
    shortest_path,
    shortest_paths,
)
from sandreg.geometry.oracle import convex_corners
from sandreg.geometry.segments import to_fixed


def test_empty_map_is_straight_line(rng: np.random.Generator) -> None:
    grid = np.zeros((64, 64), bool)
    pts = rng.random((8, 2)) * 64
    sp = shortest_paths(grid, pts)
    d = np.hypot(*(sp.points[:, None] - sp.points[None]).transpose(2, 0, 1))
    np.testing.assert_allclose(sp.lengths, d, rtol=0, atol=1e-9)
    assert len(convex_corners(grid)[0]) == 0


def test_around_a_block() -> None:
    grid = np.zeros((10, 10), bool)
    grid[3:7, 3:7] = True
    length, path = shortest_path(grid, (1.5, 5.5), (8.5, 5.5))
    assert length == pytest.approx(4 + 2 * np.hypot(1.5, 1.5))
    assert path_free(grid, path)
    assert path[0].tolist() == [1.5, 5.5] and path[-1].tolist() == [8.5, 5.5]


def test_pinch_point_blocks_the_shortcut() -> None:
    grid = np.zeros((6, 6), bool)
    grid[0:3, 0:3] = True
    grid[3:6, 3:6] = True  # the two blocks touch only at (3, 3)
    length, _ = shortest_path(grid, (4.5, 1.5), (1.5, 4.5))
    # the straight line runs through the pinch point (3, 3): free by no means
    assert length == np.inf or length > np.hypot(3, 3)
    assert length == np.inf  # the two free quadrants meet only at the pinch point


def test_unreachable_gives_inf() -> None:
    grid = np.zeros((8, 8), bool)
    grid[:, 4] = True
    sp = shortest_paths(grid, [(1.5, 1.5), (6.5, 6.5), (2.5, 6.5)])
    assert sp.lengths[0, 1] == np.inf and np.isfinite(sp.lengths[0, 2])
    assert len(sp.path(0, 1)) == 0


@pytest.mark.parametrize("seed", range(6))
def test_agrees_with_slow_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    grid = rng.random((6, 6)) < 0.3
    free_cells = np.argwhere(~grid)
    pick = free_cells[rng.choice(len(free_cells), size=3, replace=False)]
    pts = pick[:, ::-1] + rng.choice([0.25, 0.5, 0.75], size=(3, 2))
    sp = shortest_paths(grid, pts)
    for i, j in itertools.combinations(range(3), 2):
        ref = ref_shortest_path(grid, pts[i], pts[j])
        assert sp.lengths[i, j] == pytest.approx(ref, abs=1e-9), (grid.astype(int), pts)
        if np.isfinite(ref):
            path = sp.path(i, j)
            assert path_free(grid, path)
            assert path_length(path) == pytest.approx(ref, abs=1e-9)


def test_paths_are_free_and_symmetric_on_random_maps(rng: np.random.Generator) -> None:
    for _ in range(5):
        grid = rng.random((48, 48)) < 0.15
        free_cells = np.argwhere(~grid)
        pts = free_cells[rng.choice(len(free_cells), 10, replace=False)][:, ::-1] + 0.5
        sp = VisibilityGraph.build(grid).shortest_paths(pts)
        np.testing.assert_allclose(sp.lengths, sp.lengths.T, atol=1e-9)
        for i, j in itertools.combinations(range(10), 2):
            if np.isfinite(sp.lengths[i, j]):
                path = sp.path(i, j)
                assert path_free(grid, path)
                assert path_length(path) == pytest.approx(sp.lengths[i, j], abs=1e-9)
                straight = np.hypot(*(pts[i] - pts[j]))
                assert sp.lengths[i, j] >= straight - 1e-9


def test_cemp_lengths_never_exceed_rrt_star_costs(cemp_root) -> None:
    """On CEMP TEST/SEEN, exact lengths lie at or below the authors' RRT* costs.

    CEMP coordinates ``x1 y1 x2 y2`` are (row, column) indices of pixel centres.  A handful of
    RRT* paths cut obstacle corners and come out up to 0.1% shorter than the exact optimum.
    """
    split = cemp_root / "TEST" / "SEEN"
    ratios = []
    for i in range(0, 1200, 4):
        grid = np.asarray(Image.open(split / "MAP [BINARY]" / f"{i}.jpg").convert("L")) < 128
        r1, c1, r2, c2 = (
            float(v) for v in (split / "COORDINATE [TARGET&GOAL]" / f"{i}.txt").read_text().split()
        )
        cost = float((split / "PATH [COST]" / f"{i}.txt").read_text())
        length, path = shortest_path(grid, (c1 + 0.5, r1 + 0.5), (c2 + 0.5, r2 + 0.5))
        assert path_free(grid, path)
        ratios.append(cost / length)
    r = np.array(ratios)
    assert r.min() > 0.999  # never meaningfully above an RRT* path
    assert (r < 1).mean() < 0.02
    assert 1.10 < r.max() < 1.25  # and RRT* is far from optimal on some


def _test_maps(seed: int) -> np.ndarray:
    """Small maps of the kinds that stress the sweep: blocks, noise, pinch lattices, rooms."""
    rng = np.random.default_rng(1000 + seed)
    h, w = (int(v) for v in rng.integers(5, 90, 2))
    kind = seed % 5
    grid = np.zeros((h, w), bool)
    if kind == 0:
        for _ in range(int(rng.integers(1, 15))):
            r, c = rng.integers(0, h), rng.integers(0, w)
            grid[r : r + rng.integers(1, 20), c : c + rng.integers(1, 20)] = True
    elif kind == 1:
        grid = rng.random((h, w)) < rng.uniform(0.01, 0.7)
    elif kind == 2:  # diagonal lattices: pinch points everywhere
        diag = np.add.outer(np.arange(h), np.arange(w)) % int(rng.integers(2, 5)) == 0
        grid = diag & (rng.random((h, w)) < 0.8)
    elif kind == 3:  # walls with doors
        grid[:: int(rng.integers(3, 9)), :] = True
        grid[:, :: int(rng.integers(3, 9))] = True
        grid &= rng.random((h, w)) < 0.85
    else:  # speckle
        grid = rng.random((h, w)) < 0.02
    return grid


@pytest.mark.parametrize("seed", some_slow(range(100), 12))
def test_sweep_finds_exactly_the_all_pairs_edges(seed: int) -> None:
    """The octant sweep gives the same taut visible edges as testing every corner pair."""
    grid = _test_maps(seed)
    edges = VisibilityGraph.build(grid).edges()
    got = set(map(tuple, edges.tolist()))
    assert len(got) == len(edges)  # each edge once
    assert got == ref_corner_edges(grid)


@pytest.mark.parametrize("handoff", [False, True])
@pytest.mark.parametrize("seed", some_slow(range(30), 6))
def test_a_star_in_ellipses_equals_the_whole_graph(seed: int, handoff: bool, monkeypatch) -> None:
    """The ellipse-bounded A* (large maps) gives the whole graph's lengths, paths included,
    whether it solves every pair itself or hands the long detours to the whole graph."""
    grid = _test_maps(seed)
    rng = np.random.default_rng(seed)
    free_cells = np.argwhere(~grid)
    if len(free_cells) < 6:
        pytest.skip("no room for goals")
    pts = free_cells[rng.choice(len(free_cells), 6, replace=False)][:, ::-1] + 0.5
    whole = VisibilityGraph.build(grid).shortest_paths(pts)
    assert whole.method == "graph"
    monkeypatch.setattr(oracle, "FULL_GRAPH_CORNERS", -1)
    monkeypatch.setattr(oracle, "GRAPH_SECONDS", -1.0)
    monkeypatch.setattr(oracle, "ASTAR_SLACK", (0.0, 2.0) if handoff else (1e9, 1e9))
    monkeypatch.setattr(oracle, "ASTAR_SECONDS", 1e9)
    lazy = VisibilityGraph.build(grid).shortest_paths(pts)
    assert lazy.method in ("a-star", "a-star+graph")
    if not handoff:
        assert lazy.method == "a-star"
    np.testing.assert_allclose(lazy.lengths, whole.lengths, rtol=0, atol=1e-9)
    for i, j in itertools.combinations(range(6), 2):
        if np.isfinite(lazy.lengths[i, j]):
            path = lazy.path(i, j)
            assert path_free(grid, path)
            assert path_length(path) == pytest.approx(lazy.lengths[i, j], abs=1e-9)


def test_free_components_follow_the_pinch_rule() -> None:
    grid = np.zeros((6, 6), bool)
    grid[0:3, 0:3] = True
    grid[3:6, 3:6] = True  # free quadrants touch only at the pinch point (3, 3)
    vg = VisibilityGraph.build(grid)
    a, b = (to_fixed(p) for p in ((4.5, 1.5), (1.5, 4.5)))
    assert vg.component(a) != vg.component(b)
    grid[2, 2] = False  # a free pixel at the corner joins them
    vg = VisibilityGraph.build(grid)
    assert vg.component(a) == vg.component(b)


def test_time_limit_and_progress(monkeypatch) -> None:
    grid = _test_maps(1)
    lines: list[str] = []
    with pytest.raises(oracle.OracleTimeLimit, match="time limit of 0 s"):
        VisibilityGraph.build(grid).shortest_paths([(0.5, 0.5), (3.5, 3.5)], time_limit=0.0)
    monkeypatch.setattr(oracle._Clock, "EVERY", 0.0)
    VisibilityGraph.build(grid).shortest_paths([(0.5, 0.5), (3.5, 3.5)], progress=lines.append)
    assert lines and all(line.startswith("oracle: ") for line in lines)
