"""``sandreg plan``: plan a closed tour through goals on a map."""

from __future__ import annotations

import argparse
import contextlib
import itertools
import logging
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from sandreg import _json as strict_json
from sandreg._atomic import atomic_path, check_writable
from sandreg.cli.types import bounded, nonneg_float, nonneg_int, positive_float, unit_float
from sandreg.errors import GoalError, OptionError, OutputError
from sandreg.goals import load_goals, parse_goals
from sandreg.maps.io import load_map
from sandreg.maps.occupancy import OccupancyMap
from sandreg.planners import DEFAULT_PLANNER, TourResult, list_planners, plan_tour
from sandreg.scenarios import list_scenarios, load_scenario
from sandreg.tsp import list_tour_methods

HELP = "plan a closed tour through goals on a map"
log = logging.getLogger(__name__)

# named flags -> planner option names (passed only when given, so that each planner's own
# defaults hold and a flag a planner does not take is refused with its option list)
NAMED_OPTIONS = {
    "weights": "weights",
    "device": "device",
    "runtime": "runtime",
    "max_samples": "max_samples",
    "step_size": "step_size",
    "time_limit": "time_limit_s",
    "k": "k",
}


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
    p.add_argument("--seed", type=nonneg_int, default=0, help="random seed (default 0)")
    opts = p.add_argument_group("planner options (each reaches the planner only when given)")
    opts.add_argument("--weights", metavar="FILE", help="sreg: network weights (.onnx or .pt)")
    opts.add_argument("--device", metavar="DEV", help="sreg: cpu (default) or cuda[:N]")
    opts.add_argument(
        "--runtime",
        choices=("auto", "openvino", "onnx", "torch"),
        help="sreg: what runs the network",
    )
    opts.add_argument(
        "--max-samples",
        type=bounded(int, "an integer from 1 to 5,000,000", low=1, high=5_000_000),
        metavar="N",
        help="samples per query (2000)",
    )
    opts.add_argument(
        "--step-size", type=positive_float, metavar="PX", help="RRT/SFF step length in pixels"
    )
    opts.add_argument(
        "--time-limit",
        type=positive_float,
        metavar="S",
        help="sampling planners: seconds per query (on top of --max-samples); "
        "oracle: seconds for the exact distances",
    )
    opts.add_argument(
        "--k", type=unit_float, metavar="K", help="sreg: share of goal-biased samples (0.1)"
    )
    opts.add_argument(
        "--no-refine",
        action="store_true",
        help="sreg: keep the raw RRT legs (the paper's variant) instead of refining them",
    )
    opts.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        type=key_value,
        help="any planner option, e.g. --set threshold=0.4 (repeatable)",
    )
    radius = p.add_mutually_exclusive_group()
    radius.add_argument(
        "--robot-radius",
        type=nonneg_float,
        metavar="PX",
        help="inflate obstacles by this radius in pixels",
    )
    radius.add_argument(
        "--robot-radius-m",
        type=nonneg_float,
        metavar="M",
        help="inflate obstacles by this radius in metres (world-frame maps)",
    )
    p.add_argument(
        "--threshold",
        type=bounded(int, "an integer from 1 to 255", low=1, high=255),
        default=None,
        help="image maps: grey level below which a pixel is occupied (default 128)",
    )
    p.add_argument(
        "--unknown",
        choices=("occupied", "free"),
        default=None,
        help="ROS YAML maps and .pgm images: what unknown cells are (default: occupied for "
        "YAML; a .pgm with map_server's unknown grey gets a warning)",
    )
    p.add_argument("--json", metavar="OUT", help="write the TourResult as JSON")
    p.add_argument("--image", metavar="OUT.png", help="draw the map, goals and closed path")


def run(args: argparse.Namespace) -> int:
    # Check outputs first so that a bad path fails before any work and nothing is written.
    check_outputs(args)
    if args.scenario:
        for flag, value in (("--threshold", args.threshold), ("--unknown", args.unknown)):
            if value is not None:
                raise OptionError(f"{flag} applies to --map files, not to --scenario")
        sc = load_scenario(args.scenario)
        occupancy, goals = sc.map, sc.goals
    else:
        options = {k: v for k, v in (("threshold", args.threshold), ("unknown", args.unknown)) if v}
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
    original = occupancy
    if args.robot_radius is not None:
        occupancy = occupancy.inflate(args.robot_radius)
    elif args.robot_radius_m is not None:
        if occupancy.frame is None:
            raise GoalError("--robot-radius-m needs a map with a world frame (ROS YAML)")
        occupancy = occupancy.inflate(radius_m=args.robot_radius_m)
    check_goals(original, occupancy, goals, args)

    options = planner_options_from(args)
    try:
        result = plan_tour(occupancy, goals, planner=args.planner, seed=args.seed, **options)
    except GoalError as exc:  # plan_tour validated the goals: say where in the given frame
        raise in_given_frame(exc, occupancy, args) from None
    report(result)

    write_outputs(args, occupancy, result)
    return 0 if result.success else 1


def _where(k: int, point: Any, occupancy: OccupancyMap, args: argparse.Namespace) -> str:
    """``goal k at (x, y)``, or in world units when the goals were given so."""
    x, y = (float(v) for v in point)
    if args.goals_frame == "world" and occupancy.frame is not None:
        wx, wy = occupancy.frame.pixel_to_world(np.array([x, y]))[0]
        return f"goal {k} at world ({wx:g}, {wy:g}) m (pixel ({x:g}, {y:g}))"
    return f"goal {k} at ({x:g}, {y:g})"


def check_goals(
    original: OccupancyMap, occupancy: OccupancyMap, goals: Any, args: argparse.Namespace
) -> None:
    """What only the command line knows, checked before :func:`plan_tour` validates the goals:
    a goal in the map's unknown space, and one that only the robot radius covers ("inside the
    inflated obstacles"); named in world coordinates when goals were given so."""
    g = np.asarray(goals, dtype=np.float64)
    if not (g.ndim == 2 and g.shape[1:] == (2,) and len(g)):
        return  # plan_tour refuses it, naming what is wrong
    inside = original.contains(g)
    for k in range(len(g)):
        if inside[k] and original.in_unknown(g[k]) and not original.point_free(g[k]):
            raise GoalError(
                f"{_where(k, g[k], occupancy, args)} is in unknown space (the map marks it "
                "neither free nor occupied; --unknown free plans through unknown space)"
            )
    for k in range(len(g) if occupancy is not original else 0):
        if inside[k] and original.point_free(g[k]) and not occupancy.point_free(g[k]):
            radius = (
                f"{args.robot_radius_m:g} m"
                if args.robot_radius_m is not None
                else f"{args.robot_radius:g} px"
            )
            raise GoalError(
                f"{_where(k, g[k], occupancy, args)} is inside the inflated obstacles (robot "
                f"radius {radius}): it is free on the map but closer than the radius to an "
                "obstacle"
            )


def in_given_frame(exc: GoalError, occupancy: OccupancyMap, args: argparse.Namespace) -> GoalError:
    """A goal's error from :func:`validate_goals`, located in world units when the goals were
    given so (``exc`` itself otherwise)."""
    world = args.goals_frame == "world" and occupancy.frame is not None
    if not world or exc.index is None or exc.point is None:
        return exc
    where = _where(exc.index, exc.point, occupancy, args)
    return GoalError(f"{where} {exc.reason}", index=exc.index, point=exc.point, reason=exc.reason)


def check_outputs(args: argparse.Namespace) -> None:
    """Refuse, before any work: empty paths, one file given twice, a picture that is not
    .png, an output that is an input, and what :func:`check_writable` refuses."""
    outs = {"--json": args.json, "--image": args.image}
    for flag, out in outs.items():
        if out is not None and not str(out).strip():
            raise OutputError(f"{flag}: empty path")
    if args.image is not None and not str(args.image).lower().endswith(".png"):
        raise OutputError(f"--image {args.image}: pictures are written as PNG; name it .png")
    given = [Path(o).resolve() for o in outs.values() if o]
    if len(given) != len(set(given)):
        raise OutputError(f"--json and --image name the same file: {args.json}")
    inputs = [Path(x).resolve() for x in (args.map, args.goals_file) if x]
    for flag, out in outs.items():
        if out and Path(out).resolve() in inputs:
            raise OutputError(f"{flag} {out} is an input of this command; refusing to overwrite it")
        if out:
            check_writable(out)


def result_document(result: TourResult, occupancy: OccupancyMap) -> dict[str, Any]:
    """The ``--json`` document: the result, plus the world frame's view for ROS maps."""
    doc = result.to_dict()
    frame = occupancy.frame
    if frame is not None:
        doc["frame"] = {"resolution": frame.resolution, "origin": list(frame.origin)}
        doc["goals_world"] = frame.pixel_to_world(result.goals).tolist()
        doc["path_world"] = frame.pixel_to_world(result.path).tolist() if len(result.path) else []
        doc["cost_m"] = result.cost * frame.resolution if result.success else None
    return doc


def write_outputs(args: argparse.Namespace, occupancy: Any, result: TourResult) -> None:
    """Write the JSON and the picture together: both, or neither (on any error)."""
    with contextlib.ExitStack() as stack:
        if args.json:
            tmp = stack.enter_context(atomic_path(args.json, suffix=".json"))
            with open(tmp, "w") as fh:
                strict_json.dump(result_document(result, occupancy), fh)
        if args.image:
            from sandreg.plotting import save_tour_image

            save_tour_image(occupancy, result, stack.enter_context(atomic_path(args.image)))


def planner_options_from(args: argparse.Namespace) -> dict[str, Any]:
    """The planner options the user gave (named flags, then ``--set``); a named flag the
    chosen planner does not take is refused by its flag's name."""
    from sandreg.planners.base import PLANNERS, planner_options

    known = planner_options(PLANNERS.get(args.planner))
    options: dict[str, Any] = {"tour_method": args.tour}
    given = {flag: getattr(args, flag) for flag in NAMED_OPTIONS}
    given["no_refine"] = False if args.no_refine else None
    for flag, value in given.items():
        if value is None:
            continue
        option = NAMED_OPTIONS.get(flag, "refine")
        if option not in known:
            raise OptionError(
                f"--{flag.replace('_', '-')}: planner {args.planner!r} does not take it "
                f"(its options: {', '.join(known)})"
            )
        options[option] = value
    for key, value in args.set:
        options[key] = value
    return options


def report(result: TourResult) -> None:
    """The terminal summary; partial results and fallbacks get a line of their own."""
    name = result.planner + (f" ({result.variant})" if result.variant else "")
    if result.success:
        print(f"planner  {name}")
        print(f"order    {' '.join(map(str, result.order))}")
        print(f"cost     {result.cost:.3f} px")
        raw = sum(r.raw_cost for r in result.leg_records)
        if result.variant == "refined" and result.leg_records:
            print(f"raw      {raw:.3f} px (before refinement)")
    else:
        print(f"planner  {name}: FAILED: {result.message}")
    if not result.complete_weights:
        m = len(result.goals)
        unweighted = [
            (a, b)
            for a, b in itertools.combinations(range(m), 2)
            if not math.isfinite(result.weights[a, b])
        ]
        print(
            f"warning: {len(unweighted)} of {m * (m - 1) // 2} goal pairs were never connected; "
            "the tour was solved without them: " + ", ".join(f"{a}-{b}" for a, b in unweighted),
            file=sys.stderr,
        )
    fallbacks = result.fallback_legs
    if fallbacks:
        print(
            f"warning: {len(fallbacks)} of {len(result.leg_records)} legs needed a fallback: "
            + ", ".join(f"{r.start}-{r.end} ({r.fallback})" for r in fallbacks),
            file=sys.stderr,
        )
    if result.samples is not None:
        print(f"samples  {result.samples}")
    print("timings  " + "  ".join(f"{k} {v * 1e3:.1f} ms" for k, v in result.timings.items()))


def key_value(text: str) -> tuple[str, Any]:
    """``KEY=VALUE`` with VALUE read as an int, a finite float, true/false, none, or text."""
    key, sep, raw = text.partition("=")
    key = key.strip().replace("-", "_")
    if not sep or not key.isidentifier():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    raw = raw.strip()
    low = raw.lower()
    value: Any
    if low in ("true", "false"):
        value = low == "true"
    elif low in ("none", "null"):
        value = None
    else:
        try:
            value = int(raw)
        except ValueError:
            try:
                value = float(raw)
            except ValueError:
                value = raw
            else:
                if not math.isfinite(value):
                    raise argparse.ArgumentTypeError(
                        f"{key}: expected a finite number, got {raw!r}"
                    ) from None
    return key, value
