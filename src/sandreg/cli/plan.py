"""``sandreg plan``: plan a closed tour through goals on a map."""

from __future__ import annotations

import argparse
import json
import logging

from sandreg._atomic import atomic_open, check_writable
from sandreg.errors import GoalError
from sandreg.goals import load_goals, parse_goals
from sandreg.maps.io import load_map
from sandreg.planners import list_planners, plan_tour
from sandreg.scenarios import list_scenarios, load_scenario
from sandreg.tsp import list_tour_methods

HELP = "plan a closed tour through goals on a map"
DEFAULT_PLANNER = "oracle"
log = logging.getLogger(__name__)


def add_arguments(p: argparse.ArgumentParser) -> None:
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--map", metavar="FILE", help="map file (PNG/JPG/BMP, .npy, ROS .yaml, .map)")
    src.add_argument(
        "--scenario", metavar="NAME", help=f"bundled scenario: {', '.join(list_scenarios())}"
    )
    goals = p.add_mutually_exclusive_group()
    goals.add_argument("--goals", metavar="'x,y;x,y;...'", help="goals in pixels (x right, y down)")
    goals.add_argument("--goals-file", metavar="F", help="JSON list of [x, y] or CSV with x,y")
    p.add_argument(
        "--goals-frame",
        choices=("pixel", "world"),
        default="pixel",
        help="frame of the given goals; 'world' (metres) needs a ROS YAML map",
    )
    p.add_argument(
        "--planner",
        default=DEFAULT_PLANNER,
        help=f"one of: {', '.join(list_planners())} (default {DEFAULT_PLANNER})",
    )
    p.add_argument(
        "--tour",
        default="lkh",
        choices=list_tour_methods(),
        help="tour solver (default lkh; LKH is for non-commercial use)",
    )
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    radius = p.add_mutually_exclusive_group()
    radius.add_argument(
        "--robot-radius",
        type=float,
        metavar="PX",
        help="inflate obstacles by this radius in pixels",
    )
    radius.add_argument(
        "--robot-radius-m",
        type=float,
        metavar="M",
        help="inflate obstacles by this radius in metres (world-frame maps)",
    )
    p.add_argument(
        "--threshold",
        type=int,
        default=None,
        help="image maps: grey level below which a pixel is occupied (default 128)",
    )
    p.add_argument("--json", metavar="OUT", help="write the TourResult as JSON")
    p.add_argument("--image", metavar="OUT.png", help="draw the map, goals and closed path")


def run(args: argparse.Namespace) -> int:
    # Check outputs first so that a bad path fails before any work and nothing is written.
    for out in (args.json, args.image):
        if out:
            check_writable(out)
    if args.scenario:
        sc = load_scenario(args.scenario)
        occupancy, goals = sc.map, sc.goals
    else:
        options = {"threshold": args.threshold} if args.threshold is not None else {}
        occupancy = load_map(args.map, **options)
        goals = None
    if args.goals is not None:
        goals = parse_goals(args.goals)
    elif args.goals_file is not None:
        goals = load_goals(args.goals_file)
    if goals is None:
        raise GoalError("no goals: give --goals or --goals-file (or use --scenario)")
    if args.goals_frame == "world":
        if occupancy.frame is None:
            raise GoalError("--goals-frame world needs a map with a world frame (ROS YAML)")
        goals = occupancy.frame.world_to_pixel(goals)
    if args.robot_radius is not None:
        occupancy = occupancy.inflate(args.robot_radius)
    elif args.robot_radius_m is not None:
        if occupancy.frame is None:
            raise GoalError("--robot-radius-m needs a map with a world frame (ROS YAML)")
        occupancy = occupancy.inflate(radius_m=args.robot_radius_m)

    options = {"tour_method": args.tour}
    result = plan_tour(occupancy, goals, planner=args.planner, seed=args.seed, **options)

    if result.success:
        print(f"planner  {result.planner}")
        print(f"order    {' '.join(map(str, result.order))}")
        print(f"cost     {result.cost:.3f} px")
    else:
        print(f"planner  {result.planner}: FAILED: {result.message}")
        if result.missing_pairs:
            pairs = ", ".join(f"{a}-{b}" for a, b in result.missing_pairs)
            print(f"missing  {pairs}")
    if result.samples is not None:
        print(f"samples  {result.samples}")
    print("timings  " + "  ".join(f"{k} {v * 1e3:.1f} ms" for k, v in result.timings.items()))

    if args.json:
        with atomic_open(args.json) as fh:
            json.dump(result.to_dict(), fh, indent=1, allow_nan=False)
            fh.write("\n")
    if args.image:
        from sandreg.plotting import save_tour_image

        save_tour_image(occupancy, result, args.image)
    return 0 if result.success else 1
