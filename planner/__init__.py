"""planner: parking manoeuvres by Successive Convexification with compound state triggers.

    >>> from planner import plan, PlannerSettings
    >>> result = plan(scenario, PlannerSettings(init="rs"))
"""

from planner.planner import Planner, plan
from planner.result import Plan, Timings, Trajectory
from planner.settings import CostWeights, PlannerSettings, TrustRegion

__all__ = ["CostWeights", "Plan", "Planner", "PlannerSettings", "Timings", "Trajectory",
           "TrustRegion", "plan"]
