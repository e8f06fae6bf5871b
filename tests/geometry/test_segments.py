from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from shapely.geometry import LineString, box
from shapely.ops import unary_union

from reference import dense_segment_free, ref_point_free, ref_segment_free
from sandreg.geometry import path_free, path_length, point_free, segment_free, segments_free
from sandreg.geometry.segments import FIXED_SCALE, to_fixed


def test_basic_rules() -> None:
    occ = np.zeros((4, 4), bool)
    occ[1, 1] = occ[2, 2] = True  # diagonal pair touching at (2, 2)
    assert not segment_free(occ, (0.5, 0.5), (3.5, 3.5))  # through pixels and the pinch point
    assert not segment_free(occ, (1.5, 3.5), (3.5, 0.5))  # through the pinch point (2, 2) only
    assert segment_free(occ, (0.0, 0.0), (1.0, 1.0))  # ends on a convex corner
    assert segment_free(occ, (1.0, 0.5), (1.0, 3.5))  # slides along an edge
    assert not point_free(occ, (2.0, 2.0))  # the pinch point itself
    assert not point_free(occ, (1.5, 1.5))
    wall = np.zeros((4, 4), bool)
    wall[1, 1] = wall[1, 2] = True
    assert not segment_free(wall, (2.0, 0.5), (2.0, 1.5))  # seam between two occupied pixels
    assert segment_free(wall, (0.5, 1.0), (3.5, 1.0))  # along the top edge
    assert not segment_free(wall, (0.5, 0.5), (2.5, 1.5))


def test_outside_the_map_is_occupied() -> None:
    occ = np.zeros((3, 3), bool)
    assert not segment_free(occ, (0.5, 0.5), (-0.5, 0.5))
    assert not point_free(occ, (3.5, 1.0))
    assert segment_free(occ, (0.0, 0.5), (0.0, 2.5))  # along the border
    assert segment_free(occ, (0.0, 0.0), (3.0, 3.0))  # corner to corner


def _dyadic_points(rng: np.random.Generator, n: int, h: int, w: int) -> np.ndarray:
    """Points on a 1/4 px lattice, a little beyond the map: many exact touches."""
    return rng.integers(-2, 4 * max(h, w) + 2, size=(n, 2)) / 4.0


def test_matches_rational_reference_on_degenerate_segments(rng: np.random.Generator) -> None:
    checked = blocked = 0
    for _ in range(12):
        h, w = rng.integers(3, 9, size=2)
        grid = rng.random((h, w)) < 0.35
        p = _dyadic_points(rng, 150, h, w)
        q = _dyadic_points(rng, 150, h, w)
        # also axis-aligned and lattice-to-lattice segments
        q[:30, 0] = p[:30, 0]
        q[30:60, 1] = p[30:60, 1]
        p[60:100] = np.round(p[60:100])
        q[60:100] = np.round(q[60:100])
        fast = segments_free(grid, p, q)
        for k in range(len(p)):
            ref = ref_segment_free(grid, tuple(map(Fraction, p[k])), tuple(map(Fraction, q[k])))
            assert fast[k] == ref, (grid.astype(int), p[k], q[k])
        checked += len(p)
        blocked += int((~fast).sum())
    assert checked == 1800 and 0 < blocked < checked  # both outcomes exercised


def test_matches_dense_sampling_on_generic_segments(rng: np.random.Generator) -> None:
    grid = rng.random((20, 20)) < 0.08
    p = rng.random((400, 2)) * 20
    q = p + rng.normal(scale=4.0, size=(400, 2))
    fast = segments_free(grid, p, q)
    dense = np.array([dense_segment_free(grid, a, b) for a, b in zip(p, q)])
    # Dense sampling cannot see contacts thinner than its spacing, and the exact test rounds
    # generic floats to 1/65536 px: compare where the clearance is unambiguous.
    obstacles = unary_union([box(c, r, c + 1, r + 1) for r, c in np.argwhere(grid)])
    segs = [LineString([a, b]) for a, b in zip(p, q)]
    clear = np.array(
        [s.distance(obstacles) > 1e-3 or s.intersection(obstacles).length > 1e-3 for s in segs]
    )
    assert clear.mean() > 0.95
    assert np.array_equal(fast[clear], dense[clear])
    assert 0 < fast.sum() < len(fast)


def test_points_agree_with_reference(rng: np.random.Generator) -> None:
    grid = rng.random((6, 6)) < 0.4
    pts = _dyadic_points(rng, 500, 6, 6)
    fast = np.array([point_free(grid, p) for p in pts])
    ref = np.array([ref_point_free(grid, Fraction(x), Fraction(y)) for x, y in pts])
    assert np.array_equal(fast, ref)


def test_batch_equals_scalar(rng: np.random.Generator) -> None:
    grid = rng.random((30, 30)) < 0.2
    p = rng.random((200, 2)) * 30
    q = rng.random((200, 2)) * 30
    batch = segments_free(grid, p, q)
    assert list(batch) == [segment_free(grid, a, b) for a, b in zip(p, q)]


def test_fixed_point_rounding() -> None:
    assert to_fixed([0.5, 2.0]).tolist() == [FIXED_SCALE // 2, 2 * FIXED_SCALE]
    with pytest.raises(ValueError, match="finite"):
        to_fixed([np.nan, 1.0])


def test_path_helpers() -> None:
    grid = np.zeros((5, 5), bool)
    grid[2, 2] = True
    assert path_free(grid, [(0.5, 0.5), (4.5, 0.5), (4.5, 4.5)])
    assert not path_free(grid, [(0.5, 0.5), (4.5, 4.5)])
    assert path_length([(0, 0), (3, 4), (3, 0)]) == pytest.approx(9.0)
    assert path_length([(1, 1)]) == 0.0


def test_matches_shapely_checker(rng: np.random.Generator) -> None:
    from independent import ShapelyChecker

    grid = rng.random((8, 8)) < 0.3
    checker = ShapelyChecker(grid)
    p = _dyadic_points(rng, 300, 8, 8)
    q = _dyadic_points(rng, 300, 8, 8)
    p[:100] = np.round(p[:100])
    q[:100] = np.round(q[:100])
    fast = segments_free(grid, p, q)
    ref = np.array([checker.segment_free(a, b) for a, b in zip(p, q)])
    assert np.array_equal(fast, ref)
