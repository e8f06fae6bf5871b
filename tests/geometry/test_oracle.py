from __future__ import annotations

import itertools

import numpy as np
import pytest
from PIL import Image

from reference import ref_shortest_path
from sandreg.geometry import VisibilityGraph, path_free, path_length, shortest_path, shortest_paths
from sandreg.geometry.oracle import convex_corners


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
