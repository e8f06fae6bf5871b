"""Between ROS messages' data and sandreg: occupancy grids, poses, paths (no ROS imported).

A ``nav_msgs/OccupancyGrid`` holds ``width x height`` cells row by row from the cell at its
origin, rows growing along the map's +y; sandreg's grids grow downwards (row 0 at the top),
so the rows are flipped, and the origin becomes a :class:`~sandreg.maps.WorldFrame` (the
lower-left corner of the grid, as map_server's YAML says).  Cell values: 0-100 the
occupancy probability in percent, -1 unknown; a cell is occupied from
:data:`OCCUPIED_FROM`, free up to :data:`FREE_UP_TO`, and unknown otherwise (map_server's
``occupied_thresh`` 0.65 and ``free_thresh`` 0.25 of its trinary maps).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sandreg.errors import MapError
from sandreg.maps.occupancy import OccupancyMap, WorldFrame

OCCUPIED_FROM = 65
FREE_UP_TO = 25
UNKNOWN = ("occupied", "free")


def grid_to_map(
    data: ArrayLike,
    width: int,
    height: int,
    resolution: float,
    origin: tuple[float, float, float],
    *,
    unknown: str = "occupied",
) -> OccupancyMap:
    """An :class:`OccupancyMap` (with its world frame and unknown cells) from an occupancy
    grid's ``data``, size, ``resolution`` (m per cell) and ``origin`` ``(x, y, yaw)``.

    Raises:
        MapError: data of the wrong size, a non-positive resolution, an unknown ``unknown``.
    """
    if unknown not in UNKNOWN:
        raise MapError(f"unknown must be one of {', '.join(UNKNOWN)}, got {unknown!r}")
    w, h = int(width), int(height)
    cells = np.asarray(data, dtype=np.int16).reshape(-1)
    if w < 1 or h < 1 or cells.size != w * h:
        raise MapError(f"the occupancy grid has {cells.size} cells for {w} x {h}")
    if not (resolution > 0 and math.isfinite(resolution)):
        raise MapError(f"the occupancy grid's resolution must be > 0, got {resolution}")
    grid = cells.reshape(h, w)[::-1]  # row 0 at the top, as sandreg's grids
    occupied = grid >= OCCUPIED_FROM
    unknown_cells = ~occupied & ~((grid >= 0) & (grid <= FREE_UP_TO))
    if unknown == "occupied":
        occupied = occupied | unknown_cells
    frame = WorldFrame(float(resolution), (float(origin[0]), float(origin[1]), float(origin[2])), h)
    return OccupancyMap(
        np.ascontiguousarray(occupied),
        frame=frame,
        unknown=np.ascontiguousarray(unknown_cells) if unknown_cells.any() else None,
    )


def yaw_of_quaternion(x: float, y: float, z: float, w: float) -> float:
    """The rotation about +z of a quaternion (the map's plane)."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_of_yaw(yaw: float) -> tuple[float, float, float, float]:
    """``(x, y, z, w)`` of a rotation by ``yaw`` about +z."""
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


def headings(path: NDArray[np.float64], points: NDArray[np.float64]) -> NDArray[np.float64]:
    """For each of ``points`` on the polyline ``path`` (world coordinates), the direction the
    path leaves it in (the direction it arrives in, at the path's end): the yaw a robot
    should face there."""
    path = np.asarray(path, dtype=np.float64)
    out = np.zeros(len(points))
    if len(path) < 2:
        return out
    steps = np.diff(path, axis=0)
    moving = np.flatnonzero(np.hypot(*steps.T) > 1e-12)
    if not len(moving):
        return out
    for k, p in enumerate(points):
        at = np.flatnonzero(np.hypot(*(path - p).T) < 1e-6)
        i = int(at[0]) if len(at) else int(np.argmin(np.hypot(*(path - p).T)))
        ahead = moving[moving >= i]
        j = int(ahead[0]) if len(ahead) else int(moving[-1])
        out[k] = math.atan2(steps[j, 1], steps[j, 0])
    return out
