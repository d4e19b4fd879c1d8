"""The margin the expert keeps: how fast a plan may be driven, given its clearance and the
tracker's error bound, and when to replan with more margin.

The car's body strays from the plan's body by at most the tracking error bound

    bound(v) = at_rest_m + per_speed_s * |v|          (m, with v in m/s)

where ``at_rest_m`` is the largest of :attr:`MarginSettings.error_at_rest_m` (the
tracker's own error, measured without perturbations),
:attr:`MarginSettings.observed_factor` times the largest deviation seen in the episode
(``|lateral error| + reach * |heading error|``, ``reach`` being the farthest body corner
from the rear axle), and :attr:`MarginSettings.curvature_noise_gain_m2` times the RMS
error of the applied steering's curvature against the commanded one (1/m): what a noisy
world adds, the first seen as it builds up, the second from the first steps on. A point
of the plan whose body clearance is ``c`` (m) may be passed at speed ``v`` only if
``c >= bound(v)``. :func:`choose` is that rule for one point:

* ``c >= bound(planned speed)``: drive at the planned speed;
* else, if ``c >= bound(min_speed)``: slow down to the speed whose bound is ``c``
  (:meth:`ErrorBound.speed_limit`);
* else (not even creeping keeps the margin): replan with the planner's ``margin`` set to
  ``bound(planned speed)``, and creep at ``min_speed`` until then, or if no such plan
  can be had (the margin is also held below the clearance of the plan's start and goal,
  :func:`planner_margin`).

:func:`speed_envelope` turns the per-point speed limits of a plan into the speed allowed
at every point, so that the car can brake in time for the tight points ahead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from park_env.checks import check_non_negative, check_positive
from park_env.vehicle import Vehicle


@dataclass(frozen=True)
class MarginSettings:
    """Knobs of the margin rule (lengths in m, speeds in m/s)."""

    error_at_rest_m: float = 0.02
    """The tracking error bound at rest without perturbations (m)."""
    error_per_speed_s: float = 0.01
    """Growth of the bound per unit speed (m per m/s, i.e. s)."""
    observed_factor: float = 1.5
    """The bound at rest is at least this times the largest body deviation seen this
    episode."""
    min_speed: float = 0.25
    """The slowest speed the rule slows down to (m/s): below it the rule asks for more
    margin instead."""
    max_margin_m: float = 0.3
    """The most planner margin the rule asks for (m)."""
    endpoint_share: float = 0.8
    """The planner margin stays below this share of the clearance of the plan's start
    and goal (a larger margin makes them infeasible)."""
    margin_step_m: float = 0.02
    """A replan for margin is worth it only when it can raise the clearance of the tight
    points by at least this much (m)."""
    recheck_growth: float = 1.1
    """The plan ahead is re-checked when the bound at rest has grown by this factor since
    the last check."""
    curvature_noise_gain_m2: float = 8.0
    """The bound at rest is at least this times the RMS curvature error of the steering
    (m^2 = m per 1/m). Measured: with Gaussian action noise of σ = 0.1 (a curvature error
    of 0.025 1/m RMS for park_env's bay car) the 99th percentile of the body deviation is
    0.17-0.29 m."""
    min_noise_samples: int = 3
    """Steps of steering error needed before its RMS counts."""

    def __post_init__(self) -> None:
        check_non_negative(self, ("error_at_rest_m", "error_per_speed_s", "observed_factor",
                                  "margin_step_m", "curvature_noise_gain_m2"))
        if not (isinstance(self.min_noise_samples, int) and self.min_noise_samples >= 1):
            raise ValueError(f"min_noise_samples must be an int >= 1, "
                             f"got {self.min_noise_samples!r}")
        check_positive(self, ("min_speed", "max_margin_m", "endpoint_share"))
        if self.endpoint_share > 1.0:
            raise ValueError(f"endpoint_share must be <= 1, got {self.endpoint_share!r}")
        if not (math.isfinite(self.recheck_growth) and self.recheck_growth >= 1.0):
            raise ValueError(f"recheck_growth must be a finite number >= 1, "
                             f"got {self.recheck_growth!r}")

    def bound(self, observed_m: float = 0.0, curvature_noise: float = 0.0) -> ErrorBound:
        """The error bound after a largest observed body deviation of ``observed_m`` (m)
        and a steering curvature error of ``curvature_noise`` RMS (1/m)."""
        return ErrorBound(max(self.error_at_rest_m, self.observed_factor * observed_m,
                              self.curvature_noise_gain_m2 * curvature_noise),
                          self.error_per_speed_s)


@dataclass(frozen=True)
class ErrorBound:
    """``bound(v) = at_rest_m + per_speed_s * |v|`` (m): how far the body may stray.

    Attributes:
        at_rest_m: the bound at rest (m, >= 0).
        per_speed_s: its growth per m/s (s, >= 0).
    """

    at_rest_m: float
    per_speed_s: float

    def __post_init__(self) -> None:
        check_non_negative(self, ("at_rest_m", "per_speed_s"))

    def at(self, speed: float) -> float:
        """The bound (m) at ``speed`` (m/s, either sign)."""
        return self.at_rest_m + self.per_speed_s * abs(speed)

    def speed_limit(self, clearance_m: float) -> float:
        """The largest speed (m/s) whose bound fits in ``clearance_m``: 0 when not even
        the bound at rest does, ``inf`` when the bound does not grow with speed."""
        spare = clearance_m - self.at_rest_m
        if spare < 0.0:
            return 0.0
        return math.inf if self.per_speed_s == 0.0 else spare / self.per_speed_s


@dataclass(frozen=True)
class MarginChoice:
    """What the margin rule says for a point of a plan.

    Attributes:
        speed_cap: the speed to pass the point at (m/s): the planned speed, a lower one
            that keeps the margin, or the creeping speed.
        replan_margin_m: ``None`` (keep the plan), or the planner margin (m) a new plan
            should keep because not even creeping keeps this one's.
    """

    speed_cap: float
    replan_margin_m: float | None = None


def choose(clearance_m: float, planned_speed: float, bound: ErrorBound,
           min_speed: float) -> MarginChoice:
    """The margin rule for one point (see the module doc).

    Args:
        clearance_m: the plan's body clearance at the point (m).
        planned_speed: the speed the tracker would pass it at (m/s).
        bound: the tracking error bound.
        min_speed: the slowest speed to slow down to (m/s).
    """
    speed = abs(planned_speed)
    if clearance_m >= bound.at(speed):
        return MarginChoice(speed)
    limit = bound.speed_limit(clearance_m)
    if limit >= min_speed:
        return MarginChoice(min(limit, speed))
    return MarginChoice(min(min_speed, speed), bound.at(speed))


def speed_envelope(s: np.ndarray, clearance_m: np.ndarray, cruise: float, bound: ErrorBound,
                   min_speed: float, deceleration: float) -> np.ndarray:
    """The speed (m/s) allowed at each point of one driving segment.

    Each point's limit is :func:`choose`'s cap at the segment's cruise speed (never below
    ``min_speed``); the envelope is the largest speed from which the car, braking at
    ``deceleration`` (m/s^2), meets every later limit: ``min_j sqrt(u_j^2 + 2 a (s_j - s_i))``
    over the points ``j >= i``.

    Args:
        s: arc length of the points along the segment (m, increasing).
        clearance_m: body clearance at each point (m).
        cruise: the tracker's cruise speed on the segment (m/s).
        bound: the tracking error bound.
        min_speed: the creeping speed (m/s).
        deceleration: braking deceleration (m/s^2, > 0).
    """
    s = np.asarray(s, dtype=float)
    clearance = np.asarray(clearance_m, dtype=float)
    if s.shape != clearance.shape or s.ndim != 1:
        raise ValueError(f"s and clearance_m must be 1-D of one length, got {s.shape} and "
                         f"{clearance.shape}")
    if not deceleration > 0:
        raise ValueError(f"deceleration must be positive, got {deceleration!r}")
    spare = clearance - bound.at_rest_m
    with np.errstate(divide="ignore", invalid="ignore"):
        limit = spare / bound.per_speed_s if bound.per_speed_s > 0 else \
            np.where(spare >= 0, np.inf, 0.0)
    limit = np.where(spare < 0.0, 0.0, limit)
    cap = np.clip(np.maximum(limit, min_speed), 0.0, max(cruise, min_speed))
    reach = cap * cap + 2.0 * deceleration * s
    ahead = np.minimum.accumulate(reach[::-1])[::-1]
    return np.sqrt(np.maximum(ahead - 2.0 * deceleration * s, 0.0))


def planner_margin(wanted_m: float, endpoint_clearance_m: float,
                   settings: MarginSettings) -> float:
    """The planner margin (m) to ask for: ``wanted_m``, at most ``max_margin_m`` and
    ``endpoint_share`` of the clearance of the plan's start and goal (the smaller)."""
    return max(0.0, min(wanted_m, settings.max_margin_m,
                        settings.endpoint_share * endpoint_clearance_m))


def body_reach(vehicle: Vehicle) -> float:
    """Distance (m) from the rear-axle centre to the farthest body corner: how far a
    heading error of 1 rad moves the body, at most."""
    corners = vehicle.body_corners()
    return float(np.max(np.hypot(corners[:, 0], corners[:, 1])))


class SteeringNoise:
    """The RMS error (1/m) of the curvature a car's steering applies against the one
    commanded, step by step.

    A step's error is the smaller of its errors against the two nominal actuators: the
    command applied at once, and the command reached at ``max_steer_rate`` (when the car
    has one), so that neither kind of nominal env counts as noisy. Steering angles are
    turned into curvatures with the nominal wheelbase.

    Args:
        vehicle: the nominal car.
        dt: the policy step (s).
    """

    def __init__(self, vehicle: Vehicle, dt: float) -> None:
        self.vehicle = vehicle
        self.dt = float(dt)
        self.samples = 0
        self._sum_sq = 0.0

    def record(self, previous_steer: float, commanded_steer: float,
               applied_steer: float) -> None:
        """One step: the steering angle before it, the command (clipped to the car's
        limit) and the angle applied after it (rad)."""
        limit = self.vehicle.max_steer
        command = min(limit, max(-limit, commanded_steer))
        nominal = [command]
        rate = self.vehicle.max_steer_rate
        if rate is not None:
            step = rate * self.dt
            nominal.append(previous_steer + min(step, max(-step, command - previous_steer)))
        applied = math.tan(applied_steer)
        error = min(abs(applied - math.tan(angle)) for angle in nominal)
        self._sum_sq += (error / self.vehicle.wheelbase) ** 2
        self.samples += 1

    @property
    def rms(self) -> float:
        """The RMS curvature error (1/m); 0 before the first step."""
        return math.sqrt(self._sum_sq / self.samples) if self.samples else 0.0


def body_deviation(lateral_m: float, heading_rad: float, reach_m: float) -> float:
    """A bound (m) on how far the body is from the plan's body: ``|lateral| + reach |heading|``."""
    return abs(lateral_m) + reach_m * abs(heading_rad)
