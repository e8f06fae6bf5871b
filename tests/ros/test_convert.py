"""ROS messages' data to sandreg and back, without ROS: grids, frames, headings."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sandreg.errors import MapError
from sandreg.ros.convert import grid_to_map, headings, quaternion_of_yaw, yaw_of_quaternion


def test_the_grid_rows_grow_upwards_and_the_origin_is_its_lower_left_corner() -> None:
    # 3 x 2 cells; cell (row 0, col 2) is at the origin's row: occupied
    data = [0, 0, 100, -1, 0, 50]
    occ = grid_to_map(data, 3, 2, 0.5, (-1.0, 2.0, 0.0))
    # sandreg's row 0 is the grid's top row (its last): [-1, 0, 50]
    assert occ.occupied.tolist() == [[True, False, True], [False, False, True]]
    assert occ.unknown is not None and occ.unknown.tolist() == [[True, False, True], [False] * 3]
    free = grid_to_map(data, 3, 2, 0.5, (-1.0, 2.0, 0.0), unknown="free")
    assert free.occupied.tolist() == [[False, False, False], [False, False, True]]
    # the centre of the origin cell (col 0 of the bottom row) is at the origin + half a cell
    px = occ.frame.world_to_pixel([[-1.0 + 0.25, 2.0 + 0.25]])[0]
    np.testing.assert_allclose(px, [0.5, 1.5])
    np.testing.assert_allclose(occ.frame.pixel_to_world([px])[0], [-0.75, 2.25])


def test_bad_grids_are_refused() -> None:
    with pytest.raises(MapError, match="5 cells for 3 x 2"):
        grid_to_map([0] * 5, 3, 2, 0.5, (0.0, 0.0, 0.0))
    with pytest.raises(MapError, match="resolution"):
        grid_to_map([0] * 6, 3, 2, 0.0, (0.0, 0.0, 0.0))
    with pytest.raises(MapError, match="unknown must be"):
        grid_to_map([0] * 6, 3, 2, 0.5, (0.0, 0.0, 0.0), unknown="maybe")


def test_yaw_quaternion_round_trip_and_headings() -> None:
    for yaw in (-3.0, -1.0, 0.0, 0.5, 2.9):
        assert yaw_of_quaternion(*quaternion_of_yaw(yaw)) == pytest.approx(yaw)
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [1.0, 1.0], [0.0, 1.0]])
    stops = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    np.testing.assert_allclose(headings(path, stops), [0.0, math.pi / 2, math.pi, math.pi])
