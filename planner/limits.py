"""Does a dense trajectory respect a real car's limits? Speed, acceleration, steering
angle and steering rate, measured between the re-simulated samples."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from park_env.vehicle import Vehicle

#: Relative slack on each limit: the re-simulation and finite differences of first-order
#: hold controls are exact only to round-off.
LIMIT_TOLERANCE = 1e-3


@dataclass(frozen=True)
class LimitReport:
    """The largest values a trajectory reaches, and whether each is within the vehicle's
    limit (``None`` limit: not limited).

    Attributes:
        max_speed: largest |v| (m/s).
        max_acceleration: largest |dv/dt| (m/s^2).
        max_steer: largest |steering angle| (rad).
        max_steer_rate: largest |d steer / dt| (rad/s).
        violations: the names of the limits exceeded, empty when all hold.
    """

    max_speed: float
    max_acceleration: float
    max_steer: float
    max_steer_rate: float
    violations: tuple[str, ...]

    @property
    def ok(self) -> bool:
        return not self.violations

    def to_dict(self) -> dict:
        """The report as JSON values: an infinite rate (a jump) becomes ``None``."""
        def num(value: float) -> float | None:
            return float(value) if np.isfinite(value) else None

        return {"max_speed": num(self.max_speed),
                "max_acceleration": num(self.max_acceleration),
                "max_steer": num(self.max_steer), "max_steer_rate": num(self.max_steer_rate),
                "ok": self.ok, "violations": list(self.violations)}


def _largest_rate(values: np.ndarray, t: np.ndarray) -> float:
    dt = np.diff(t)
    moving = dt > 1e-9  # samples at one instant (section joins) have no rate
    if not np.any(moving):
        return 0.0
    return float(np.max(np.abs(np.diff(values)[moving] / dt[moving])))


def check_limits(t: np.ndarray, v: np.ndarray, steer: np.ndarray, vehicle: Vehicle,
                 tolerance: float = LIMIT_TOLERANCE) -> LimitReport:
    """Measure a trajectory's samples (times t in s, speeds v in m/s, steering angles in
    rad) against ``vehicle``'s limits. A jump in steering at one instant (a section
    join) counts as an infinite rate."""
    t, v, steer = (np.asarray(a, dtype=float) for a in (t, v, steer))
    jumps = (np.diff(t) <= 1e-9) & (np.abs(np.diff(steer)) > 1e-6)
    report = {
        "max_speed": float(np.max(np.abs(v))) if len(v) else 0.0,
        "max_acceleration": _largest_rate(v, t),
        "max_steer": float(np.max(np.abs(steer))) if len(steer) else 0.0,
        "max_steer_rate": np.inf if np.any(jumps) else _largest_rate(steer, t),
    }
    limits = {"max_speed": vehicle.max_speed, "max_acceleration": vehicle.max_acceleration,
              "max_steer": vehicle.max_steer, "max_steer_rate": vehicle.max_steer_rate}
    violations = tuple(name for name, value in report.items()
                       if limits[name] is not None and value > limits[name] * (1 + tolerance))
    return LimitReport(**report, violations=violations)
