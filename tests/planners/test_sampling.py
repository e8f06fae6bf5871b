from __future__ import annotations

import numpy as np
import pytest

from sandreg.maps import OccupancyMap
from sandreg.planners.sampling import (
    GoalBiasedSampler,
    HybridSampler,
    RegionSampler,
    UniformSampler,
)


@pytest.fixture
def m() -> OccupancyMap:
    g = np.zeros((40, 40), bool)
    g[:, 20:25] = True
    return OccupancyMap(g)


def test_uniform_covers_free_space_only(m, rng) -> None:
    pts = UniformSampler(m).draw(rng, 5000)
    assert m.points_free(pts).all()
    assert pts[:, 0].min() < 2 and pts[:, 0].max() > 38
    assert abs((pts[:, 0] < 20).mean() - 20 / 35) < 0.03  # uniform by area


def test_goal_bias(m, rng) -> None:
    goal = np.array([5.5, 5.5])
    pts = GoalBiasedSampler(UniformSampler(m), goal, p=0.3).draw(rng, 4000)
    share = np.all(pts == goal, axis=1).mean()
    assert 0.27 < share < 0.33


def test_region_mask_and_probability_map(m, rng) -> None:
    mask = np.zeros((40, 40), bool)
    mask[10:12, 0:30] = True  # includes occupied pixels, which are never sampled
    pts = RegionSampler(m, mask).draw(rng, 2000)
    rows, cols = pts[:, 1].astype(int), pts[:, 0].astype(int)
    assert mask[rows, cols].all() and m.points_free(pts).all()
    prob = np.zeros((40, 40))
    prob[5, 5], prob[30, 30] = 1.0, 3.0
    pts = RegionSampler(m, prob).draw(rng, 4000)
    assert abs((pts[:, 1].astype(int) == 30).mean() - 0.75) < 0.03


def test_empty_region_falls_back_to_uniform(m, rng) -> None:
    s = RegionSampler(m, np.zeros((40, 40), bool))
    assert s.starved
    pts = s.draw(rng, 500)
    assert m.points_free(pts).all() and pts[:, 0].std() > 5


def test_hybrid_mixes_by_k(m, rng) -> None:
    mask = np.zeros((40, 40), bool)
    mask[0:2, 0:2] = True
    goal = np.array([35.5, 35.5])
    hyb = HybridSampler(
        RegionSampler(m, mask), GoalBiasedSampler(UniformSampler(m), goal, 1.0), k=0.1
    )
    pts = hyb.draw(rng, 5000)
    assert abs(np.all(pts == goal, axis=1).mean() - 0.1) < 0.02
    with pytest.raises(ValueError):
        HybridSampler(RegionSampler(m, mask), UniformSampler(m), k=1.5)
