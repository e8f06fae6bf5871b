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


def test_inflate_pixels_and_metres() -> None:
    g = np.zeros((21, 21), bool)
    g[10, 10] = True
    m = OccupancyMap(g)
    grown = m.inflate(3)
    inner = grown.occupied[4:-4, 4:-4]  # away from the (inflated) border
    r, c = np.nonzero(inner)
    d = np.hypot(r + 4 - 10, c + 4 - 10)
    assert d.max() <= 3 and grown.occupied[10, 13] and grown.occupied[12, 12]
    assert not grown.occupied[10, 14]
    # the map border counts as an obstacle too
    assert grown.occupied[0, 10] and grown.occupied[2, 10] and not grown.occupied[4, 10]
    world = OccupancyMap(g, frame=WorldFrame(0.1, (0, 0, 0), 21))
    assert np.array_equal(world.inflate(radius_m=0.3).occupied, grown.occupied)
    with pytest.raises(ValueError, match="world frame"):
        m.inflate(radius_m=0.3)
    assert m.inflate(0) is m
