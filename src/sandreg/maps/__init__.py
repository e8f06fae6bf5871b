"""Occupancy maps, their file formats and world frames."""

from sandreg.maps.io import (
    load_image,
    load_map,
    load_movingai,
    load_npy,
    load_ros_yaml,
    save_png,
    save_ros_yaml,
)
from sandreg.maps.occupancy import OccupancyMap, WorldFrame

__all__ = [
    "OccupancyMap",
    "WorldFrame",
    "load_image",
    "load_map",
    "load_movingai",
    "load_npy",
    "load_ros_yaml",
    "save_png",
    "save_ros_yaml",
]
