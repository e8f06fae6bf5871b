"""Multi-goal planners behind one interface, and their registry."""

from sandreg.planners import baselines as _baselines  # noqa: F401  (registers baselines)
from sandreg.planners import oracle as _oracle  # noqa: F401  (registers "oracle")
from sandreg.planners import sff as _sff  # noqa: F401  (registers "sff")
from sandreg.planners.api import plan_tour
from sandreg.planners.base import (
    PLANNERS,
    LegRecord,
    MultiGoalPlanner,
    TourResult,
    get_planner,
    list_planners,
    register_planner,
)

# S&Reg needs a network runtime: its module is imported when "sreg" is first asked for
PLANNERS.add_lazy("sreg", "sandreg.planners.sreg:SRegPlanner")

__all__ = [
    "PLANNERS",
    "LegRecord",
    "MultiGoalPlanner",
    "TourResult",
    "get_planner",
    "list_planners",
    "plan_tour",
    "register_planner",
]
