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
from sandreg.planners.fleet import FleetResult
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
    route = p.add_argument_group("routes and robots")
    route.add_argument(
        "--start",
        type=point,
        metavar="X,Y",
        help="start the route here (in --goals-frame) and, by default, return here",
    )
    route.add_argument("--end", type=point, metavar="X,Y", help="with --start: end here instead")
    route.add_argument(
        "--open", action="store_true", help="with --start: end at the last goal, not back"
    )
    route.add_argument(
        "--robots",
        type=bounded(int, "an integer from 1 to 64", low=1, high=64),
        default=1,
        metavar="K",
        help="with --start (the depot): split the goals between K routes (needs sandreg[fleet])",
    )
    route.add_argument(
        "--objective",
        choices=("makespan", "total"),
        default="makespan",
        help="with --robots: make the longest route short (default) or the sum of them",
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
    start, end = check_route_flags(args)
    if args.goals_frame == "world":
        if occupancy.frame is None:
            raise GoalError("--goals-frame world needs a map with a world frame (ROS YAML)")
        goals = occupancy.frame.world_to_pixel(goals)
        start, end = (
            None if q is None else occupancy.frame.world_to_pixel(q)[0] for q in (start, end)
        )
    original = occupancy
    if args.robot_radius is not None:
        occupancy = occupancy.inflate(args.robot_radius)
    elif args.robot_radius_m is not None:
        if occupancy.frame is None:
            raise GoalError("--robot-radius-m needs a map with a world frame (ROS YAML)")
        occupancy = occupancy.inflate(radius_m=args.robot_radius_m)
    check_goals(original, occupancy, goals, args, start=start, end=end)

    options = planner_options_from(args)
    result: TourResult | FleetResult
    try:
        if args.robots > 1:
            from sandreg.planners.fleet import plan_routes

            result = plan_routes(
                occupancy, goals, args.planner, depot=start, robots=args.robots,
                objective=args.objective, seed=args.seed, **options,
            )  # fmt: skip
        else:
            result = plan_tour(
                occupancy, goals, planner=args.planner, seed=args.seed, start=start, end=end,
                closed=not args.open, **options,
            )  # fmt: skip
    except GoalError as exc:  # plan_tour validated the goals: say where in the given frame
        raise in_given_frame(exc, occupancy, args) from None
    if isinstance(result, FleetResult):
        report_fleet(result)
    else:
        report(result)

    write_outputs(args, occupancy, result)
    return 0 if result.success else 1


def check_route_flags(args: argparse.Namespace) -> tuple[Any, Any]:
    """The route's start and end as given (in ``--goals-frame``), or a one-line error for
    flags that do not go together."""
    if args.end is not None and args.start is None:
        raise OptionError("--end needs --start")
    if args.open and args.start is None:
        raise OptionError("--open needs --start (the route's first point)")
    if args.open and args.end is not None:
        raise OptionError("--open and --end do not go together (--end fixes the last point)")
    if args.robots > 1:
        if args.start is None:
            raise OptionError("--robots needs --start (the depot every route starts and ends at)")
        if args.end is not None or args.open:
            raise OptionError("--robots: every route returns to the depot (drop --end/--open)")
    elif args.objective != "makespan":
        raise OptionError("--objective applies with --robots 2 or more")
    start = None if args.start is None else np.array(args.start, dtype=np.float64)
    end = None if args.end is None else np.array(args.end, dtype=np.float64)
    return start, end


def _where(label: str, point: Any, occupancy: OccupancyMap, args: argparse.Namespace) -> str:
    """``goal k at (x, y)`` (``start at ...``), or in world units when goals were given so."""
    x, y = (float(v) for v in point)
    if args.goals_frame == "world" and occupancy.frame is not None:
        wx, wy = occupancy.frame.pixel_to_world(np.array([x, y]))[0]
        return f"{label} at world ({wx:g}, {wy:g}) m (pixel ({x:g}, {y:g}))"
    return f"{label} at ({x:g}, {y:g})"


def check_goals(
    original: OccupancyMap,
    occupancy: OccupancyMap,
    goals: Any,
    args: argparse.Namespace,
    *,
    start: Any = None,
    end: Any = None,
) -> None:
    """What only the command line knows, checked before :func:`plan_tour` validates the goals
    and the route's ends: a point in the map's unknown space, and one that only the robot
    radius covers ("inside the inflated obstacles"); named in world coordinates when goals
    were given so."""
    g = np.asarray(goals, dtype=np.float64)
    if not (g.ndim == 2 and g.shape[1:] == (2,) and len(g)):
        return  # plan_tour refuses it, naming what is wrong
    named = [(f"goal {k}", q) for k, q in enumerate(g)]
    named += [
        (f"the {name}", np.asarray(q, np.float64))
        for name, q in (("start", start), ("end", end))
        if q is not None
    ]
    inflated = occupancy is not original
    for label, q in named:
        if not (np.all(np.isfinite(q)) and original.contains(q[None])[0]):
            continue
        if original.in_unknown(q) and not original.point_free(q):
            raise GoalError(
                f"{_where(label, q, occupancy, args)} is in unknown space (the map marks it "
                "neither free nor occupied; --unknown free plans through unknown space)"
            )
    for label, q in named if inflated else []:
        if not (np.all(np.isfinite(q)) and original.contains(q[None])[0]):
            continue
        if original.point_free(q) and not occupancy.point_free(q):
            radius = (
                f"{args.robot_radius_m:g} m"
                if args.robot_radius_m is not None
                else f"{args.robot_radius:g} px"
            )
            raise GoalError(
                f"{_where(label, q, occupancy, args)} is inside the inflated obstacles (robot "
                f"radius {radius}): it is free on the map but closer than the radius to an "
                "obstacle"
            )


def in_given_frame(exc: GoalError, occupancy: OccupancyMap, args: argparse.Namespace) -> GoalError:
    """A goal's (or a route end's) error from validation, located in world units when the
    goals were given so (``exc`` itself otherwise)."""
    world = args.goals_frame == "world" and occupancy.frame is not None
    if not world or exc.label is None or exc.point is None:
        return exc
    label = exc.label if exc.index is not None else f"the {exc.label}"
    where = _where(label, exc.point, occupancy, args)
    return GoalError(
        f"{where} {exc.reason}",
        index=exc.index,
        point=exc.point,
        reason=exc.reason,
        label=exc.label,
    )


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


def result_document(result: TourResult | FleetResult, occupancy: OccupancyMap) -> dict[str, Any]:
    """The ``--json`` document: the result, plus the world frame's view for ROS maps."""
    doc = result.to_dict()
    frame = occupancy.frame
    if frame is None:
        return doc

    def world(points: Any) -> list[Any]:
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        return frame.pixel_to_world(pts).tolist() if len(pts) else []

    doc["frame"] = {"resolution": frame.resolution, "origin": list(frame.origin)}
    doc["goals_world"] = world(result.goals[: len(doc["goals"])])
    if isinstance(result, FleetResult):
        doc["depot_world"] = world(result.depot)[0]
        for route in doc["routes"]:
            route["path_world"] = world(route["path"])
            route["cost_m"] = None if route["cost"] is None else route["cost"] * frame.resolution
        doc["makespan_m"] = None if doc["makespan"] is None else doc["makespan"] * frame.resolution
        return doc
    for key in ("start", "end"):
        doc[f"{key}_world"] = None if doc[key] is None else world(doc[key])[0]
    doc["path_world"] = world(result.path)
    doc["cost_m"] = result.cost * frame.resolution if result.success else None
    return doc


def write_outputs(
    args: argparse.Namespace, occupancy: Any, result: TourResult | FleetResult
) -> None:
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


def report_fleet(result: FleetResult) -> None:
    """The terminal summary of several robots' routes."""
    status = "" if result.success else ": FAILED"
    print(f"planner  {result.planner}, {len(result.routes)} robots, {result.objective}{status}")
    for k, visits in enumerate(result.visits):
        route = result.routes[k]
        cost = result.cost(k)
        mark = "" if route is None or route.success else f"  FAILED: {route.message}"
        goals = " ".join(map(str, visits)) if visits else "(stays at the depot)"
        print(f"robot {k}  goals {goals}  cost {cost:.3f} px{mark}")
    if result.success:
        print(f"makespan {result.makespan:.3f} px  total {result.total_cost:.3f} px")
    for k, route in enumerate(result.routes):
        if route is not None and route.fallback_legs:
            legs = ", ".join(f"{r.start}-{r.end} ({r.fallback})" for r in route.fallback_legs)
            print(f"warning: robot {k}: legs that needed a fallback: {legs}", file=sys.stderr)
    print("timings  " + "  ".join(f"{k} {v * 1e3:.1f} ms" for k, v in result.timings.items()))


def report(result: TourResult) -> None:
    """The terminal summary; partial results and fallbacks get a line of their own."""
    name = result.planner + (f" ({result.variant})" if result.variant else "")
    if result.success:
        print(f"planner  {name}")
        print(f"order    {' '.join(map(str, result.order))}")
        start, end = result.route_points()
        if start is not None:
            n = result.n_goals
            where = (
                "back at the start"
                if result.ends and result.ends.closed
                else (
                    f"ending at {n + 1} ({end[0]:g}, {end[1]:g})"
                    if end is not None
                    else "ending at its last goal"
                )
            )
            print(f"route    from {n} ({start[0]:g}, {start[1]:g}), {where}")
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


def point(text: str) -> tuple[float, float]:
    """``X,Y``: two finite numbers."""
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        x, y = float(parts[0]), float(parts[1])
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y (two numbers), got {text!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise argparse.ArgumentTypeError(f"expected finite coordinates, got {text!r}")
    return x, y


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
