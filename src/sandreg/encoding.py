"""The networks' inputs: a map with goals drawn on it, as ``uint8`` images.

An S&Reg input (paper Fig. 6a) is RGB: white free space, black obstacles, the start a red
disc and the goal a blue disc; a distance-field input has two channels, free space and the
goal's disc.  Torch-free: data, models and planners all draw inputs this way.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from sandreg.geometry.discs import GOAL_RADIUS_PX, disc_mask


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
