from __future__ import annotations

import numpy as np
import pytest

from sandreg.maps import OccupancyMap, WorldFrame


def test_immutable_and_shape() -> None:
    m = OccupancyMap(np.zeros((3, 5), bool))
    assert m.shape == (3, 5) and m.width == 5 and m.height == 3
    with pytest.raises(ValueError):
        m.occupied[0, 0] = True
    with pytest.raises(ValueError, match="2-D"):
        OccupancyMap(np.zeros(4, bool))


def test_components_do_not_connect_through_pinch_points() -> None:
    g = np.array([[0, 1], [1, 0]], bool)
    m = OccupancyMap(g)
    assert m.component_of((0.5, 0.5)) != m.component_of((1.5, 1.5))
    assert m.component_of((0.5, 0.5)) > 0 and m.component_of((1.5, 0.5)) == 0


def _square_distance(a: tuple[int, int], b: tuple[int, int]) -> float:
    """Distance between the closed pixel squares a and b, (row, col), written out."""
    dr, dc = abs(a[0] - b[0]), abs(a[1] - b[1])
    return float(np.hypot(max(dr - 1, 0), max(dc - 1, 0)))


def test_inflate_pixels_and_metres() -> None:
    g = np.zeros((21, 21), bool)
    g[10, 10] = True
    m = OccupancyMap(g)
    grown = m.inflate(3)
    # square distances from (10, 10): (10, 13) is 2 away, (10, 14) 3, (12, 13) 2.24
    assert grown.occupied[10, 13] and grown.occupied[12, 12] and grown.occupied[12, 13]
    assert not grown.occupied[10, 14]
    # the map border counts as an obstacle too
    assert grown.occupied[0, 10] and grown.occupied[2, 10] and not grown.occupied[3, 10]
    world = OccupancyMap(g, frame=WorldFrame(0.1, (0, 0, 0), 21))
    assert np.array_equal(world.inflate(radius_m=0.3).occupied, grown.occupied)
    with pytest.raises(ValueError, match="world frame"):
        m.inflate(radius_m=0.3)
    assert m.inflate(0) is m


@pytest.mark.parametrize("radius", [0.5, 1.0, 2.5, 3.0, 4.2])
def test_inflation_keeps_the_clearance_exactly(rng, radius) -> None:
    """Every free pixel of the inflated map is at least ``radius`` from every original
    obstacle and the outside (closed squares, brute force), and every pixel it added is
    closer than that: the clearance is guaranteed and nothing more is taken."""
    h, w = 24, 30
    g = rng.random((h, w)) < 0.06
    grown = OccupancyMap(g).inflate(radius).occupied
    obstacles = [
        (r, c)
        for r in range(-1, h + 1)
        for c in range(-1, w + 1)
        if not (0 <= r < h and 0 <= c < w) or g[r, c]
    ]
    for r in range(h):
        for c in range(w):
            if g[r, c]:
                assert grown[r, c]
                continue
            nearest = min(_square_distance((r, c), q) for q in obstacles)
            assert grown[r, c] == (nearest < radius - 1e-9), (r, c, nearest)


def test_paths_on_an_inflated_map_keep_the_clearance(rng) -> None:
    """An independent check with shapely: every point of the oracle's tour on the inflated
    map keeps the radius from the original obstacles."""
    from shapely.geometry import LineString, box
    from shapely.ops import unary_union

    from sandreg.planners import plan_tour

    g = np.zeros((60, 80), bool)
    g[15:45, 30:33] = True
    g[5:20, 55:70] = True
    radius = 3.0
    grown = OccupancyMap(g).inflate(radius)
    goals = np.array([[10.5, 30.5], [60.5, 50.5], [45.5, 8.5]])
    r = plan_tour(grown, goals, "oracle")
    assert r.success
    pad = np.pad(g, 1, constant_values=True)
    obstacles = unary_union([box(c - 1, rr - 1, c, rr) for rr, c in np.argwhere(pad)])
    assert LineString(r.path).distance(obstacles) >= radius - 1e-6
