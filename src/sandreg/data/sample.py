"""One training sample: a map with two goals, the region around their shortest path, its length.

The network's input is rendered from the sample on demand (:func:`render_input`): white free
space, black obstacles, the start a red disc and the goal a blue disc (paper Fig. 6a).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

GOAL_RADIUS_PX = 3.0
"""Radius of the goal discs drawn on the network input (pixels, at 256x256)."""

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


def _pixel_centres(shape: tuple[int, int]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    h, w = shape
    ys, xs = np.mgrid[0:h, 0:w]
    return xs + 0.5, ys + 0.5


def disc_mask(
    shape: tuple[int, int], centre: NDArray[np.float64], radius: float
) -> NDArray[np.bool_]:
    """Pixels whose centre lies within ``radius`` of ``centre``."""
    mask = np.zeros(shape, dtype=bool)
    rows, cols, disc = disc_window(shape, centre, radius)
    mask[rows, cols] = disc
    return mask


def disc_window(
    shape: tuple[int, int], centre: NDArray[np.float64], radius: float
) -> tuple[slice, slice, NDArray[np.bool_]]:
    """:func:`disc_mask` as the window of the pixels that can hold it and the mask there:
    ``disc_mask(shape, centre, radius)[rows, cols] == disc``, False outside."""
    h, w = shape
    cx, cy, r = float(centre[0]), float(centre[1]), float(radius)
    if not math.isfinite(cx + cy + r):  # (the whole grid tested)
        x, y = _pixel_centres(shape)
        return slice(0, h), slice(0, w), np.hypot(x - cx, y - cy) <= r
    r0, r1 = max(0, math.floor(cy - r - 1)), min(h, math.ceil(cy + r + 1))
    c0, c1 = max(0, math.floor(cx - r - 1)), min(w, math.ceil(cx + r + 1))
    if r0 >= r1 or c0 >= c1:
        return slice(0, 0), slice(0, 0), np.zeros((0, 0), bool)
    ys, xs = np.mgrid[r0:r1, c0:c1]
    return slice(r0, r1), slice(c0, c1), np.hypot(xs + 0.5 - cx, ys + 0.5 - cy) <= r


def render_input(
    occupied: NDArray[np.bool_],
    start: NDArray[np.float64],
    goal: NDArray[np.float64],
    radius: float = GOAL_RADIUS_PX,
) -> NDArray[np.uint8]:
    """Draw the ``(3, H, W)`` RGB input: white free, black obstacles, red start, blue goal."""
    img = np.where(occupied, 0, 255).astype(np.uint8)
    rgb = np.stack([img, img, img])
    for centre, colour in ((start, (255, 0, 0)), (goal, (0, 0, 255))):
        mask = disc_mask(occupied.shape, np.asarray(centre, float), radius)
        for ch in range(3):
            rgb[ch][mask] = colour[ch]
    return rgb


def render_field_input(
    occupied: NDArray[np.bool_], goal: NDArray[np.float64], radius: float = GOAL_RADIUS_PX
) -> NDArray[np.uint8]:
    """Draw the ``(2, H, W)`` input of a distance-field network
    (:class:`sandreg.models.field.FieldNet`): channel 0 free space (255 free, 0 occupied),
    channel 1 the goal's disc (255 inside)."""
    free = np.where(occupied, 0, 255).astype(np.uint8)
    disc = np.where(disc_mask(occupied.shape, np.asarray(goal, float), radius), 255, 0)
    return np.stack([free, disc.astype(np.uint8)])


def band_mask(shape: tuple[int, int], path: NDArray[np.float64], width: float) -> NDArray[np.bool_]:
    """Pixels whose centre lies within ``width / 2`` of the polyline ``path``."""
    x, y = _pixel_centres(shape)
    half = width / 2.0
    best = np.full(shape, np.inf)
    pts = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 1:
        pts = np.vstack([pts, pts])
    for (ax, ay), (bx, by) in itertools.pairwise(pts):
        dx, dy = bx - ax, by - ay
        denom = dx * dx + dy * dy
        if denom == 0:
            t = np.zeros(shape)
        else:
            t = np.clip(((x - ax) * dx + (y - ay) * dy) / denom, 0.0, 1.0)
        d = np.hypot(x - (ax + t * dx), y - (ay + t * dy))
        np.minimum(best, d, out=best)
    return best <= half
