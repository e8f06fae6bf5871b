"""One training sample: a map with two goals, the region around their shortest path, its length.

The network's input is rendered from the sample on demand (:func:`sandreg.encoding.render_input`):
white free space, black obstacles, the start a red disc and the goal a blue disc (paper
Fig. 6a).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from sandreg.encoding import render_input

DEFAULT_BAND_PX = 38.0
"""Width of the region label around the exact path (pixels, at 256x256).

CEMP labels its regions with a 30 px band at 201x201; 38 px is the same share of the map's
side at 256x256, so generated and CEMP samples carry labels of one width.
"""


@dataclass(frozen=True)
class Sample:
    """A labelled pair of goals on a map, in the sample's own pixel frame.

    Attributes:
        occupied: ``(H, W)`` bool, True = occupied.
        start: ``(2,)`` the red goal ``(x, y)``.
        goal: ``(2,)`` the blue goal ``(x, y)``.
        region: ``(H, W)`` bool, the exact path dilated to a band (the segmentation label).
        length: exact shortest-path length in this sample's pixels.
        path: ``(N, 2)`` the exact shortest path.
        family: map family, or ``"cemp/<category>"``.
        seed: the generator seed of this sample (-1 for external data).
        case: the sample's index, or the CEMP file number.
        scale: sample pixels per pixel of the source map (1 for generated samples).
        source_length: the exact length on the source map, in its pixels.
        reference_cost: an external planner's cost in source pixels (CEMP's RRT*), else NaN.
        distance_field: ``(H, W)`` float32 or None: the exact shortest-path distance from ``start``
            to every free pixel centre, inf at occupied and unjoined pixels
            (:func:`sandreg.geometry.fields.geodesic_field`; datasets made by
            ``sandreg data fields``, stored as float16).
    """

    occupied: NDArray[np.bool_]
    start: NDArray[np.float64]
    goal: NDArray[np.float64]
    region: NDArray[np.bool_]
    length: float
    path: NDArray[np.float64]
    family: str
    seed: int
    case: int
    scale: float = 1.0
    source_length: float = float("nan")
    reference_cost: float = float("nan")
    meta: dict[str, float] = field(default_factory=dict, repr=False)
    distance_field: NDArray[np.float32] | None = field(default=None, repr=False)

    @property
    def euclidean(self) -> float:
        """Straight-line distance between the goals, in this sample's pixels."""
        return float(np.hypot(*(self.goal - self.start)))

    @property
    def detour(self) -> float:
        """``length / euclidean`` (>= 1)."""
        return self.length / max(self.euclidean, 1e-12)

    def image(self) -> NDArray[np.uint8]:
        """The network input, ``(3, H, W)`` uint8 RGB."""
        return render_input(self.occupied, self.start, self.goal)
