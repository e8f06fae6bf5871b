"""Multi-goal planners behind one interface, and their registry."""

from sandreg.planners.api import plan_tour
from sandreg.planners.base import (
    DEFAULT_PLANNER,
    PLANNERS,
    LegRecord,
    MultiGoalPlanner,
    TourResult,
    get_planner,
    list_planners,
    register_planner,
)

# Each planner's module is imported when it is first asked for: S&Reg needs a network
# runtime, which `sandreg plan --planner oracle` does not.
PLANNERS.add_lazy("oracle", "sandreg.planners.oracle:OraclePlanner")
PLANNERS.add_lazy("all-pairs-rrt-star", "sandreg.planners.baselines:AllPairsRRTStar")
PLANNERS.add_lazy("euclidean-rrt-star", "sandreg.planners.baselines:EuclideanRRTStar")
PLANNERS.add_lazy("sff", "sandreg.planners.sff:SpaceFillingForest")
PLANNERS.add_lazy("sreg", "sandreg.planners.sreg:SRegPlanner")
PLANNERS.add_lazy("sreg-field", "sandreg.planners.sreg:SRegFieldPlanner")

__all__ = [
    "DEFAULT_PLANNER",
    "PLANNERS",
    "LegRecord",
    "MultiGoalPlanner",
    "TourResult",
    "get_planner",
    "list_planners",
    "plan_tour",
    "register_planner",
]
