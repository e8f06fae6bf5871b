"""The occupancy map: a boolean grid (True = occupied) with an optional world frame.

Pixel frame (used everywhere in sandreg): a point is ``(x, y)`` in pixels, x along columns,
y along rows, origin at the top-left corner of the image; pixel (row r, column c) covers
x in [c, c+1), y in [r, r+1).  Outside the map counts as occupied.  Cells are ``(row, col)``
integers; points are ``(x, y)`` floats.

World frame (ROS ``map_server`` convention): ``origin = (x, y, yaw)`` is the world pose of the
*lower-left* corner of the image, ``resolution`` is metres per pixel, and world y points up.
All conversions between the frames live in :class:`WorldFrame`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sandreg.geometry import segments

if TYPE_CHECKING:
    from sandreg.geometry.oracle import VisibilityGraph


@dataclass(frozen=True)
class WorldFrame:
    """Placement of a pixel grid in the world (metres), as in a ROS map YAML.

    Attributes:
        resolution: metres per pixel (> 0).
        origin: ``(x, y, yaw)`` of the lower-left image corner in the world.
        height: the grid's height in pixels (needed because image rows grow downwards).
    """

    resolution: float
    origin: tuple[float, float, float]
    height: int

    def __post_init__(self) -> None:
        if not (self.resolution > 0 and math.isfinite(self.resolution)):
            raise ValueError(f"resolution must be a positive number, got {self.resolution}")

    def pixel_to_world(self, points: ArrayLike) -> NDArray[np.float64]:
        """``(N, 2)`` pixel points ``(x, y)`` to world points (metres)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        u = p[:, 0] * self.resolution
        v = (self.height - p[:, 1]) * self.resolution
        ox, oy, yaw = self.origin
        cy, sy = math.cos(yaw), math.sin(yaw)
        return np.stack([ox + cy * u - sy * v, oy + sy * u + cy * v], axis=1)

    def world_to_pixel(self, points: ArrayLike) -> NDArray[np.float64]:
        """``(N, 2)`` world points (metres) to pixel points ``(x, y)``."""
        w = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        ox, oy, yaw = self.origin
        cy, sy = math.cos(yaw), math.sin(yaw)
        dx, dy = w[:, 0] - ox, w[:, 1] - oy
        u = cy * dx + sy * dy
        v = -sy * dx + cy * dy
        return np.stack([u / self.resolution, self.height - v / self.resolution], axis=1)

    def metres_to_pixels(self, distance_m: float) -> float:
        return distance_m / self.resolution


@dataclass(frozen=True, eq=False)
class OccupancyMap:
    """An immutable 2-D occupancy grid.

    Args:
        occupied: ``(H, W)`` bool array, True = occupied.
        frame: optional world placement (ROS maps).
        name: a label used in messages and pictures.
        unknown: optional ``(H, W)`` bool, the cells the map file marks as unknown (kept for
            messages; whether they are occupied is decided when loading).

    Example:
        >>> grid = np.zeros((4, 4), dtype=bool); grid[1, 1] = True
        >>> m = OccupancyMap(grid)
        >>> m.segment_free((0.5, 0.5), (3.5, 0.5))
        True
    """

    occupied: NDArray[np.bool_]
    frame: WorldFrame | None = None
    name: str = "map"
    unknown: NDArray[np.bool_] | None = field(default=None, repr=False, compare=False)
    _cache: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        grid = np.asarray(self.occupied)
        if grid.ndim != 2:
            raise ValueError(f"occupancy grid must be 2-D (H, W), got shape {grid.shape}")
        if grid.shape[0] < 1 or grid.shape[1] < 1:
            raise ValueError(f"occupancy grid is empty: shape {grid.shape}")
        grid = np.ascontiguousarray(grid.astype(np.bool_, copy=True))
        grid.setflags(write=False)
        object.__setattr__(self, "occupied", grid)
        if self.unknown is not None:
            mask = np.asarray(self.unknown, dtype=bool)
            if mask.shape != grid.shape:
                raise ValueError(f"unknown mask {mask.shape} differs from the grid {grid.shape}")
            object.__setattr__(self, "unknown", mask if mask.any() else None)

    # --- basic properties -------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        """``(H, W)`` in pixels."""
        return (int(self.occupied.shape[0]), int(self.occupied.shape[1]))

    @property
    def height(self) -> int:
        return self.shape[0]

    @property
    def width(self) -> int:
        return self.shape[1]

    @property
    def diagonal(self) -> float:
        return math.hypot(self.width, self.height)

    @property
    def free(self) -> NDArray[np.bool_]:
        """``(H, W)`` bool, True = free."""
        return ~self.occupied

    def contains(self, points: ArrayLike) -> NDArray[np.bool_]:
        """True for ``(N, 2)`` points inside ``[0, W) x [0, H)``."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        return (p[:, 0] >= 0) & (p[:, 0] < self.width) & (p[:, 1] >= 0) & (p[:, 1] < self.height)

    # --- exact checks -------------------------------------------------------------------
    def point_free(self, point: ArrayLike) -> bool:
        return segments.point_free(self.occupied, point)

    def points_free(self, points: ArrayLike) -> NDArray[np.bool_]:
        return segments.points_free(self.occupied, points)

    def segment_free(self, start: ArrayLike, end: ArrayLike) -> bool:
        return segments.segment_free(self.occupied, start, end)

    def segments_free(self, starts: ArrayLike, ends: ArrayLike) -> NDArray[np.bool_]:
        return segments.segments_free(self.occupied, starts, ends)

    def path_free(self, path: ArrayLike) -> bool:
        return segments.path_free(self.occupied, path)

    # --- derived structures (cached; the grid is immutable) ----------------------------
    @cached_property
    def components(self) -> NDArray[np.int32]:
        """``(H, W)`` labels of 4-connected free components (0 = occupied).

        Two free pixels that touch only diagonally are not connected: the segment rules
        forbid passing through such a pinch point.
        """
        from sandreg import _native

        grid = np.ascontiguousarray(self.occupied, dtype=np.bool_)
        return (_native.free_components(grid) + 1).astype(np.int32)

    def component_of(self, point: ArrayLike) -> int:
        """Label of the free component holding ``point`` (0 when it is in no free pixel).

        A point on a pixel edge or corner belongs to any adjacent free pixel; for a free point
        these all share one component.
        """
        x, y = (float(v) for v in np.asarray(point, dtype=np.float64))
        cols = {math.floor(x)} | ({int(x) - 1} if x == int(x) else set())
        rows = {math.floor(y)} | ({int(y) - 1} if y == int(y) else set())
        labels = self.components
        for r in sorted(rows):
            for c in sorted(cols):
                if 0 <= r < self.height and 0 <= c < self.width and labels[r, c] > 0:
                    return int(labels[r, c])
        return 0

    def visibility_graph(self) -> VisibilityGraph:
        """The exact any-angle visibility graph over convex obstacle corners (cached)."""
        graph = self._cache.get("visibility_graph")
        if graph is None:
            from sandreg.geometry.oracle import VisibilityGraph

            graph = VisibilityGraph.build(self.occupied)
            self._cache["visibility_graph"] = graph
        return graph

    # --- transformations ----------------------------------------------------------------
    def inflate(
        self, radius_px: float | None = None, *, radius_m: float | None = None
    ) -> OccupancyMap:
        """Grow obstacles by a robot radius, so that every free point keeps that clearance.

        Rule: a free pixel stays free only when *every point* of it lies at least ``radius``
        from every occupied pixel and from the outside of the map (the distance between
        closed squares); otherwise it becomes occupied.  Any path through the remaining free
        space therefore keeps at least ``radius`` from the original obstacles (tested against
        an exact clearance check).  The distance between two pixel squares at offset
        ``(dr, dc)`` is ``hypot(max(|dr| - 1, 0), max(|dc| - 1, 0))``, which is the distance
        between pixel centres once the obstacles are grown by their 8 neighbours: one exact
        Euclidean distance transform.  Give the radius in pixels, or in metres (``radius_m``)
        for maps with a world frame.
        """
        if (radius_px is None) == (radius_m is None):
            raise ValueError("give exactly one of radius_px and radius_m")
        if radius_m is not None:
            if self.frame is None:
                raise ValueError("radius_m needs a map with a world frame (resolution)")
            radius_px = self.frame.metres_to_pixels(radius_m)
        assert radius_px is not None
        if not (radius_px >= 0 and math.isfinite(radius_px)):
            raise ValueError(f"robot radius must be >= 0, got {radius_px}")
        if radius_px == 0:
            return self
        padded = np.pad(self.occupied, 1, constant_values=True)
        from scipy import ndimage

        touching = ndimage.binary_dilation(padded, structure=np.ones((3, 3), dtype=bool))
        dist = ndimage.distance_transform_edt(~touching)[1:-1, 1:-1]
        # strictly closer than the radius is too close (1e-9: 0.3 m / 0.1 m is 2.9999...)
        grown = self.occupied | (dist < radius_px - 1e-9)
        return OccupancyMap(grown, frame=self.frame, name=self.name, unknown=self.unknown)

    def with_name(self, name: str) -> OccupancyMap:
        return OccupancyMap(self.occupied, frame=self.frame, name=name, unknown=self.unknown)

    def in_unknown(self, point: ArrayLike) -> bool:
        """True when ``point`` lies in a cell the map file marked unknown."""
        if self.unknown is None:
            return False
        x, y = (float(v) for v in np.asarray(point, dtype=np.float64).ravel()[:2])
        r, c = math.floor(y), math.floor(x)
        return 0 <= r < self.height and 0 <= c < self.width and bool(self.unknown[r, c])

    def __repr__(self) -> str:
        h, w = self.shape
        share = float(self.occupied.mean())
        return f"OccupancyMap(name={self.name!r}, shape=({h}, {w}), occupied={share:.1%})"
