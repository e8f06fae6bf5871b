"""An independent exact collision check built on shapely (GEOS), for end-to-end tests."""

from __future__ import annotations

import itertools

import numpy as np
from shapely.geometry import LineString, Point, box
from shapely.ops import unary_union


class ShapelyChecker:
    """Free = the segment never meets the obstacles' interior and touches no pinch point."""

    def __init__(self, occupied: np.ndarray) -> None:
        padded = np.pad(occupied, 1, constant_values=True)
        boxes = [box(c - 1, r - 1, c, r) for r, c in np.argwhere(padded)]
        self.obstacles = unary_union(boxes)
        ul, ur, dl, dr = padded[:-1, :-1], padded[:-1, 1:], padded[1:, :-1], padded[1:, 1:]
        pinch = (ul & dr & ~ur & ~dl) | (ur & dl & ~ul & ~dr)
        self.pinches = [Point(c, r) for r, c in np.argwhere(pinch)]

    def segment_free(self, a, b) -> bool:
        seg = LineString([a, b]) if not np.allclose(a, b) else Point(a)
        # the obstacles are merged, so a seam between two occupied pixels is interior;
        # running along an obstacle's outer edge touches only its boundary and is allowed
        if seg.relate_pattern(self.obstacles, "T********"):  # interiors meet
            return False
        return not any(seg.distance(p) < 1e-12 for p in self.pinches)

    def path_free(self, path) -> bool:
        pts = np.asarray(path, float)
        return all(self.segment_free(a, b) for a, b in itertools.pairwise(pts))
