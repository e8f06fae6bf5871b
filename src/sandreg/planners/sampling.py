"""Samplers for sampling-based planners, behind one protocol.

A sampler draws ``n`` points ``(x, y)`` at once (the planners pre-draw their whole budget,
which keeps the tree-growing loop compiled and allocation-free).

* :class:`UniformSampler` — uniform over free space (a free pixel uniformly, then a uniform
  point inside it).
* :class:`GoalBiasedSampler` — the paper's GB_sampler: the goal with probability ``p``, else
  the base sampler.
* :class:`RegionSampler` — the paper's H_sampler: uniform over the free pixels of a region
  mask, or in proportion to a probability map.  An empty region falls back to uniform
  (``starved`` is then True), so completeness holds.
* :class:`HybridSampler` — paper Eq. 12: the region sampler if ``rand() > k``, else the
  goal-biased one (``k = 0.1`` by default).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sandreg.maps.occupancy import OccupancyMap


@runtime_checkable
class Sampler(Protocol):
    """Draws points for one query; says what it is and whether it had to fall back."""

    name: str

    @property
    def fell_back(self) -> bool:
        """True when the sampler could not sample as configured (an empty region)."""
        ...

    def draw(self, rng: np.random.Generator, n: int) -> NDArray[np.float64]:
        """``(n, 2)`` points."""
        ...


def _pixels_to_points(
    rng: np.random.Generator, rows: NDArray[np.int64], cols: NDArray[np.int64]
) -> NDArray[np.float64]:
    offsets = rng.random((len(rows), 2))
    return np.stack([cols + offsets[:, 0], rows + offsets[:, 1]], axis=1)


class UniformSampler:
    """Uniform over the free pixels of a map."""

    name = "uniform"
    fell_back = False

    def __init__(self, occupancy: OccupancyMap) -> None:
        self.rows, self.cols = np.nonzero(occupancy.free)
        if len(self.rows) == 0:
            raise ValueError("the map has no free space to sample")

    def draw(self, rng: np.random.Generator, n: int) -> NDArray[np.float64]:
        k = rng.integers(0, len(self.rows), size=n)
        return _pixels_to_points(rng, self.rows[k], self.cols[k])


class GoalBiasedSampler:
    """The goal with probability ``p``, else ``base``."""

    name = "goal-biased"

    def __init__(self, base: Sampler, goal: ArrayLike, p: float = 0.05) -> None:
        if not 0 <= p <= 1:
            raise ValueError(f"goal bias must be in [0, 1], got {p}")
        self.base, self.goal, self.p = base, np.asarray(goal, dtype=np.float64), p

    @property
    def fell_back(self) -> bool:
        return self.base.fell_back

    def draw(self, rng: np.random.Generator, n: int) -> NDArray[np.float64]:
        pts = self.base.draw(rng, n)
        pts[rng.random(n) < self.p] = self.goal
        return pts


class RegionSampler:
    """Uniform over a region mask's free pixels, or in proportion to a probability map.

    Args:
        occupancy: the map (occupied pixels are never sampled).
        region: ``(H, W)`` bool mask, or float weights >= 0 (e.g. predicted probabilities).
    """

    name = "region"

    def __init__(self, occupancy: OccupancyMap, region: ArrayLike) -> None:
        reg = np.asarray(region)
        if reg.shape != occupancy.shape:
            raise ValueError(f"region shape {reg.shape} differs from the map's {occupancy.shape}")
        weights = np.where(occupancy.free, reg.astype(np.float64), 0.0)
        if np.any(weights < 0) or not np.all(np.isfinite(weights)):
            raise ValueError("region weights must be finite and >= 0")
        flat = weights.ravel()
        total = flat.sum()
        self.starved = not total > 0
        self.fallback = UniformSampler(occupancy)
        self.cdf = np.cumsum(flat) / total if not self.starved else None
        self.width = occupancy.width

    @property
    def fell_back(self) -> bool:
        return self.starved

    def draw(self, rng: np.random.Generator, n: int) -> NDArray[np.float64]:
        if self.cdf is None:
            return self.fallback.draw(rng, n)
        idx = np.minimum(np.searchsorted(self.cdf, rng.random(n), side="right"), len(self.cdf) - 1)
        rows, cols = np.divmod(idx, self.width)
        return _pixels_to_points(rng, rows, cols)


class HybridSampler:
    """Paper Eq. 12: ``region`` if ``rand() > k``, else ``goal_biased``."""

    name = "hybrid"

    def __init__(self, region: Sampler, goal_biased: Sampler, k: float = 0.1) -> None:
        if not 0 <= k <= 1:
            raise ValueError(f"k must be in [0, 1], got {k}")
        self.region, self.goal_biased, self.k = region, goal_biased, k

    @property
    def fell_back(self) -> bool:
        return self.region.fell_back or self.goal_biased.fell_back

    def draw(self, rng: np.random.Generator, n: int) -> NDArray[np.float64]:
        use_region = rng.random(n) > self.k
        a = self.region.draw(rng, n)
        b = self.goal_biased.draw(rng, n)
        return np.where(use_region[:, None], a, b)


def hybrid_sampler(
    occupancy: OccupancyMap,
    goal: ArrayLike,
    region: ArrayLike,
    *,
    k: float = 0.1,
    goal_bias: float = 0.05,
) -> HybridSampler:
    """The S&Reg sampler of one query (Eq. 12): ``region`` (mask or probabilities) with
    probability ``1 - k``, else goal-biased uniform."""
    gb = GoalBiasedSampler(UniformSampler(occupancy), goal, goal_bias)
    return HybridSampler(RegionSampler(occupancy, region), gb, k)
