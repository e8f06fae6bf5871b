"""``sandreg ros``: run sandreg as a ROS 2 node (the ``ros`` extra)."""

from __future__ import annotations

import argparse

HELP = "run a ROS 2 node: /map and /sandreg/goals in, /sandreg/path and waypoints out"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--ros-args",
        dest="ros_args",
        nargs=argparse.REMAINDER,
        default=[],
        metavar="ARGS",
        help="ROS arguments, e.g. --ros-args -p planner:=oracle -p robot_radius:=0.2 "
        "(parameters: planner, robot_radius, closed, fixed_start, robots, objective, "
        "unknown, seed)",
    )


def run(args: argparse.Namespace) -> int:
    from sandreg.ros.node import main

    return main(list(args.ros_args))
