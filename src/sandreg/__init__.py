"""sandreg: multi-goal path planning on 2D occupancy maps with S&Reg.

Quick start::

    from sandreg import load_scenario, plan_tour
    sc = load_scenario("complex")
    result = plan_tour(sc.map, sc.goals, planner="oracle")
    print(result.order, result.cost)
"""

from sandreg._extras import MissingExtra
from sandreg._version import __version__
from sandreg.errors import (
    GoalError,
    MapError,
    OptionError,
    OutputError,
    RegistryError,
    SandregError,
    ScenarioError,
)
from sandreg.geometry.oracle import VisibilityGraph, shortest_path, shortest_paths
from sandreg.maps import OccupancyMap, WorldFrame, load_map
from sandreg.planners import (
    DEFAULT_PLANNER,
    LegRecord,
    TourResult,
    get_planner,
    list_planners,
    plan_tour,
)
from sandreg.scenarios import list_scenarios, load_scenario
from sandreg.tsp import solve_tour

__all__ = [
    "DEFAULT_PLANNER",
    "GoalError",
    "LegRecord",
    "MapError",
    "MissingExtra",
    "OccupancyMap",
    "OptionError",
    "OutputError",
    "RegistryError",
    "SandregError",
    "ScenarioError",
    "TourResult",
    "VisibilityGraph",
    "WorldFrame",
    "__version__",
    "get_planner",
    "list_planners",
    "list_scenarios",
    "load_map",
    "load_scenario",
    "plan_tour",
    "shortest_path",
    "shortest_paths",
    "solve_tour",
]
