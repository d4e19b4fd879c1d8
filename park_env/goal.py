"""The strict parking test: close to the goal pose of the rear axle, aligned and stopped.

One definition serves park_env's ``info["is_parked"]`` (with the tolerances of its
config), the expert and the evaluation of envs that have no such test (highway-env).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from park_env.kinematics import wrap_angle
from park_env.scenario import Pose


@dataclass(frozen=True)
class ParkingTolerance:
    """How close counts as parked.

    Attributes:
        position_m: largest distance of the rear-axle centre from the goal's (m).
        heading_rad: largest heading error (rad).
        speed: largest absolute speed (m/s).
    """

    position_m: float = 0.1
    heading_rad: float = math.radians(3.0)
    speed: float = 0.05

    def admits(self, position_error: float, heading_error: float, speed: float) -> bool:
        """Whether errors already measured (m, rad, m/s) count as parked."""
        return (position_error <= self.position_m and heading_error <= self.heading_rad
                and abs(speed) <= self.speed)


#: The default strict test: 0.1 m, 3 deg, 0.05 m/s.
STRICT_PARKING = ParkingTolerance()


def heading_error(heading: float, goal_heading: float) -> float:
    """Absolute heading error, wrapped to [0, pi] (rad)."""
    return abs(float(wrap_angle(heading - goal_heading)))


def is_parked(pose: Pose, speed: float, goal: Pose,
              tolerance: ParkingTolerance = STRICT_PARKING) -> bool:
    """Whether a rear-axle ``pose`` at ``speed`` is parked on ``goal`` (m, m, rad; m/s)."""
    return tolerance.admits(math.hypot(pose[0] - goal[0], pose[1] - goal[1]),
                            heading_error(pose[2], goal[2]), speed)
