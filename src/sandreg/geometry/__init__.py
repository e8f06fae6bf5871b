"""Exact geometry on occupancy grids: segment checks and any-angle shortest paths."""

from sandreg.geometry.oracle import ShortestPaths, VisibilityGraph, shortest_path, shortest_paths
from sandreg.geometry.segments import (
    FIXED_SCALE,
    path_free,
    path_length,
    point_free,
    points_free,
    segment_free,
    segments_free,
)

__all__ = [
    "FIXED_SCALE",
    "ShortestPaths",
    "VisibilityGraph",
    "path_free",
    "path_length",
    "point_free",
    "points_free",
    "segment_free",
    "segments_free",
    "shortest_path",
    "shortest_paths",
]
