"""Vehicle parameter record and presets.

All poses in this project refer to the centre of the rear axle (m, m, rad); the body
extends ``rear_overhang`` behind it and ``wheelbase + front_overhang`` ahead of it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from park_env.checks import check_non_negative, check_positive


@dataclass(frozen=True)
class Vehicle:
    """Geometry and limits of a car-like vehicle (single-track, rear-axle reference).

    Attributes:
        wheelbase: rear axle to front axle (m).
        front_overhang: front axle to front bumper (m).
        rear_overhang: rear axle to rear bumper (m).
        width: body width (m).
        max_steer: largest front-wheel steering angle (rad).
        max_speed: largest absolute speed (m/s).
        max_acceleration: largest absolute acceleration (m/s^2).
        max_steer_rate: largest steering rate (rad/s); ``None`` for instantaneous steering.
    """

    wheelbase: float
    front_overhang: float
    rear_overhang: float
    width: float
    max_steer: float
    max_speed: float
    max_acceleration: float = 1.0
    max_steer_rate: float | None = None

    def __post_init__(self) -> None:
        check_positive(self, ("wheelbase", "width", "max_steer", "max_speed",
                              "max_acceleration"), prefix="vehicle.")
        check_non_negative(self, ("front_overhang", "rear_overhang"), prefix="vehicle.")
        rate = self.max_steer_rate
        if rate is not None and not (
            isinstance(rate, int | float) and math.isfinite(rate) and rate > 0
        ):
            raise ValueError(
                f"vehicle.max_steer_rate must be None or a finite positive number, got {rate!r}"
            )
        if self.max_steer >= math.pi / 2:
            raise ValueError(f"vehicle.max_steer must be below pi/2 rad, got {self.max_steer!r}")

    @property
    def length(self) -> float:
        """Bumper-to-bumper length (m)."""
        return self.rear_overhang + self.wheelbase + self.front_overhang

    @property
    def max_curvature(self) -> float:
        """Largest path curvature tan(max_steer) / wheelbase (1/m)."""
        return math.tan(self.max_steer) / self.wheelbase

    @property
    def min_turning_radius(self) -> float:
        """Smallest turning radius of the rear-axle centre (m)."""
        return 1.0 / self.max_curvature

    @property
    def centre_offset(self) -> float:
        """Distance from the rear axle forward to the body's geometric centre (m)."""
        return (self.wheelbase + self.front_overhang - self.rear_overhang) / 2.0

    def body_corners(self) -> np.ndarray:
        """The four body corners in the vehicle frame (rear axle at origin), CCW, shape (4, 2)."""
        back, front = -self.rear_overhang, self.wheelbase + self.front_overhang
        half = self.width / 2
        return np.array([[back, -half], [front, -half], [front, half], [back, half]])

    def to_dict(self) -> dict[str, float | None]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> Vehicle:
        """Build from a mapping such as a scenario file's ``vehicle`` object."""
        required = (
            "wheelbase", "front_overhang", "rear_overhang", "width", "max_steer", "max_speed"
        )
        missing = [key for key in required if key not in data]
        if missing:
            raise ValueError(f"vehicle: missing key(s) {', '.join(missing)}")
        known = {f: data[f] for f in cls.__dataclass_fields__ if f in data}
        return cls(**known)


#: The paper's car: the convexified Reeds-Shepp car with unit turning radius (R = 1 m,
#: |v| <= 1 m/s). The paper tracks only the rear-axle point; the small body here is
#: for drawing and for footprint experiments.
PAPER_CAR = Vehicle(
    wheelbase=1.0, front_overhang=0.2, rear_overhang=0.2, width=0.6,
    max_steer=math.atan(1.0), max_speed=1.0, max_acceleration=1.0,
)

#: The TPCAP competition's car (automated-parking trajectory planning competition).
TPCAP_CAR = Vehicle(
    wheelbase=2.8, front_overhang=0.96, rear_overhang=0.929, width=1.942,
    max_steer=0.7, max_speed=2.5, max_acceleration=1.0, max_steer_rate=0.5,
)

#: highway-env's parking car: 5 m x 2 m, centre-referenced bicycle with lr = lf = 2.5,
#: which is the rear-axle model with wheelbase 5 m and the rear axle at the rear bumper.
HIGHWAY_CAR = Vehicle(
    wheelbase=5.0, front_overhang=0.0, rear_overhang=0.0, width=2.0,
    max_steer=math.radians(45.0), max_speed=5.0, max_acceleration=5.0,
)

PRESETS: dict[str, Vehicle] = {"paper": PAPER_CAR, "tpcap": TPCAP_CAR, "highway": HIGHWAY_CAR}
