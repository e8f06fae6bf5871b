"""What a learned planner needs from a network, as a protocol (no torch here).

A :class:`PairPredictor` takes a map and ``K`` goal pairs and returns, in the *map's* frame,
the predicted shortest-path length of each pair (pixels) and its promising region (a
probability per map pixel).  The networks implement it (:mod:`sandreg.models.pairs`,
:mod:`sandreg.models.field_pairs`); the planners only see this protocol, so they never
import torch, and the networks never know about planners: this module lies below both.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from sandreg.maps.netframe import NetworkFrame
from sandreg.maps.occupancy import OccupancyMap


@runtime_checkable
class RegionStack(Protocol):
    """``K`` regions, each ``(H, W)`` float32 probabilities on the map's grid, on demand."""

    def __len__(self) -> int: ...

    def __getitem__(self, k: int) -> NDArray[np.float32]: ...


@dataclass(frozen=True)
class PairPrediction:
    """Predictions for ``K`` goal pairs of one map.

    Attributes:
        lengths: ``(K,)`` the network's shortest-path lengths in map pixels (never below
            the straight line).
        regions: the ``K`` promising regions on the map's grid (see :class:`RegionStack`).
        timings: seconds spent, by stage (``render``, ``inference``, a field predictor's
            ``regions``).
        frame: the network frame the prediction was made in (None: the map's own grid).
    """

    lengths: NDArray[np.float64]
    regions: RegionStack
    timings: dict[str, float] = field(default_factory=dict)
    frame: NetworkFrame | None = None


@runtime_checkable
class PairPredictor(Protocol):
    """Predicts lengths and regions for goal pairs on a map."""

    name: str
    """What runs the network (the runtime), for reports.  A network's predictor also says
    its ``kind`` (``sreg``, ``field``)."""

    def predict_pairs(self, occupancy: OccupancyMap, pairs: NDArray[np.float64]) -> PairPrediction:
        """``pairs``: ``(K, 2, 2)`` — pair k goes from ``pairs[k, 0]`` to ``pairs[k, 1]``,
        points ``(x, y)`` in map pixels."""
        ...


class ArrayRegions:
    """A :class:`RegionStack` over regions already on the map's grid (tests, oracles)."""

    def __init__(self, regions: Sequence[NDArray[np.floating]] | NDArray[np.floating]) -> None:
        self._regions = regions

    def __len__(self) -> int:
        return len(self._regions)

    def __getitem__(self, k: int) -> NDArray[np.float32]:
        return np.asarray(self._regions[k], dtype=np.float32)
