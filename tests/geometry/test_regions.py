"""Region repair: a region that misses the passage gets a corridor; others are untouched."""

from __future__ import annotations

import numpy as np

from sandreg.geometry.regions import connect_region, region_joins


def _room_with_door() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    occ = np.zeros((60, 60), bool)
    occ[:, 30:32] = True
    occ[40:42, 30:32] = False  # a 2 px door low down
    return occ, np.array([10.5, 10.5]), np.array([50.5, 10.5])


def test_a_region_through_the_wall_is_joined_through_the_door() -> None:
    occ, a, b = _room_with_door()
    prob = np.zeros(occ.shape, np.float32)
    prob[8:14, 8:54] = 0.9  # the straight band: through the wall, so it joins nothing
    assert not region_joins(occ, prob > 0.5, a, b, 3.0)
    fixed, repaired = connect_region(occ, prob, a, b, radius=3.0, width=1)
    assert repaired and region_joins(occ, fixed > 0.5, a, b, 3.0)
    assert (fixed[40:42, 30:32] > 0.5).all()  # through the door
    assert not ((fixed > prob) & occ).any()  # the corridor is all free pixels
    assert np.all(fixed >= prob)  # only adds


def test_a_joined_region_is_returned_unchanged() -> None:
    occ, a, b = _room_with_door()
    prob = np.zeros(occ.shape, np.float32)
    prob[8:44, 8:14] = 0.9
    prob[38:44, 8:54] = 0.9
    prob[8:44, 48:54] = 0.9
    fixed, repaired = connect_region(occ, prob, a, b, radius=3.0)
    assert not repaired and np.array_equal(fixed, prob)


def test_goals_the_map_does_not_join_are_left_alone() -> None:
    occ, a, b = _room_with_door()
    occ[40:42, 30:32] = True  # no door
    prob = np.full(occ.shape, 0.2, np.float32)
    fixed, repaired = connect_region(occ, prob, a, b, radius=3.0)
    assert not repaired and np.array_equal(fixed, prob)
