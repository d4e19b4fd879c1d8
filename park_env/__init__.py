"""park_env: the parking world — vehicles, kinematics, scenarios, geometry and Gymnasium envs."""

import park_env.envs  # noqa: F401  (registers the Gymnasium ids ParkEnv/*)
from park_env.geometry import CollisionChecker, convex_parts
from park_env.kinematics import arc_step, footprint, footprint_corners, footprints, wrap_angle
from park_env.scenario import Scenario, ScenarioError
from park_env.vehicle import HIGHWAY_CAR, PAPER_CAR, PRESETS, TPCAP_CAR, Vehicle

__all__ = [
    "HIGHWAY_CAR", "PAPER_CAR", "PRESETS", "TPCAP_CAR",
    "CollisionChecker", "Scenario", "ScenarioError", "Vehicle",
    "arc_step", "convex_parts", "footprint", "footprint_corners", "footprints", "wrap_angle",
]
