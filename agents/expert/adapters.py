"""Adapters between the tracking controller / expert and a live environment.

An adapter reads the car's state (rear-axle pose and signed speed), builds the
:class:`~park_env.scenario.Scenario` of the current episode from the env's internals,
and maps physical commands (acceleration in m/s^2, front-wheel angle in rad) to the
env's normalised ``[acceleration, steering]`` action in [-1, 1].

* :class:`ParkEnvAdapter` — park_env's :class:`~park_env.envs.parking.ParkingEnv`:
  the scenario is ``env.unwrapped.scenario``; the pose is already the rear axle.
* :class:`HighwayEnvAdapter` — highway-env's ``parking-v0`` family: the car is
  referenced at its centre and moves by the slip-angle bicycle with ``lr = lf =
  LENGTH / 2``, which is exactly the rear-axle model with wheelbase ``LENGTH`` and the
  rear axle at the rear bumper (``rear = centre - LENGTH / 2 * (cos h, sin h)``; the
  rear axle moves along the heading at ``speed * cos(beta)`` with curvature
  ``tan(delta) / LENGTH``). Walls are the solid ``road.objects``; parked cars are the
  ``road.vehicles`` other than the ego; the goal is ``vehicle.goal``.

:func:`make_adapter` picks the right one and raises :class:`EnvReadError`, naming what is
missing, for an env it cannot read.
"""

from __future__ import annotations

import logging
import math
from abc import ABC, abstractmethod
from dataclasses import replace
from typing import Any

import gymnasium as gym
import numpy as np
import shapely

from agents.expert.tracking import VehicleState
from park_env.checks import is_real
from park_env.goal import STRICT_PARKING, ParkingTolerance, is_parked
from park_env.kinematics import along_heading, body_to_world, wrap_angle
from park_env.scenario import Pose, Scenario
from park_env.vehicle import HIGHWAY_CAR, Vehicle

log = logging.getLogger(__name__)

class EnvReadError(TypeError):
    """The env's internals cannot be read; the message names what is missing."""


def _require(obj: Any, names: tuple[str, ...], where: str, env_name: str) -> None:
    missing = [n for n in names if not hasattr(obj, n)]
    if missing:
        raise EnvReadError(
            f"cannot read {env_name}: {where} has no attribute(s) "
            f"{', '.join(repr(m) for m in missing)}"
        )


def _env_name(env: Any) -> str:
    spec = getattr(env, "spec", None)
    if spec is not None and getattr(spec, "id", None):
        return f"env {spec.id!r} ({type(_unwrapped(env)).__name__})"
    return f"env {type(_unwrapped(env)).__name__}"


def _unwrapped(env: Any) -> Any:
    return getattr(env, "unwrapped", env)


def _rectangle(x: float, y: float, heading: float, length: float, width: float
               ) -> tuple[tuple[float, float], ...]:
    """Corners (CCW) of a ``length`` x ``width`` rectangle centred at (x, y) (m, rad)."""
    hl, hw = 0.5 * length, 0.5 * width
    corners = body_to_world(np.array([x, y, heading]),
                            np.array([(-hl, -hw), (hl, -hw), (hl, hw), (-hl, hw)]))
    return tuple((float(cx), float(cy)) for cx, cy in corners)


def strict_parking(state: VehicleState, goal: Pose,
                   tolerance: ParkingTolerance = STRICT_PARKING) -> bool:
    """The strict parking test (:func:`park_env.goal.is_parked`) on a rear-axle state."""
    return is_parked((state.x, state.y, state.heading), state.speed, goal, tolerance)


def _check_command(acceleration: Any, steer: Any) -> tuple[float, float]:
    """``(acceleration, steer)`` as floats; ValueError naming the first that is not a
    finite real number (m/s^2, rad)."""
    out = []
    for name, value in (("acceleration", acceleration), ("steer", steer)):
        if not (is_real(value) and math.isfinite(value)):
            raise ValueError(f"{name} must be a finite real number, got {value!r}")
        out.append(float(value))
    return out[0], out[1]


class EnvAdapter(ABC):
    """What the expert needs from an env (see the module doc)."""

    def __init__(self, env: gym.Env) -> None:
        self.env = env

    @property
    def unwrapped(self) -> Any:
        return _unwrapped(self.env)

    @property
    @abstractmethod
    def dt(self) -> float:
        """Policy step (s): how long one action is held."""

    @property
    @abstractmethod
    def vehicle(self) -> Vehicle:
        """The car's geometry and limits, in the rear-axle convention."""

    @abstractmethod
    def state(self) -> VehicleState:
        """The car's rear-axle pose and signed speed now."""

    @abstractmethod
    def scenario(self) -> Scenario:
        """The current episode as a Scenario (start = the car's pose now)."""

    @abstractmethod
    def episode_token(self) -> tuple[object, float]:
        """``(object that changes with each reset, elapsed time or steps)``."""

    @abstractmethod
    def action(self, acceleration: float, steer: float) -> np.ndarray:
        """The env action for ``acceleration`` (m/s^2) and front-wheel angle ``steer`` (rad).

        Raises:
            ValueError: ``acceleration`` or ``steer`` is not a finite real number.
        """

    @abstractmethod
    def crashed(self) -> bool:
        """Whether the car has crashed this episode."""

    @abstractmethod
    def goal(self) -> Pose:
        """Goal pose of the rear-axle centre (m, m, rad)."""

    @property
    def lead_time_s(self) -> float:
        """Feedforward lead (s) that compensates the env's integration delay (see
        :class:`~agents.expert.tracking.TrackingController`); 0 for exact integration."""
        return 0.0

    @property
    def steer_rate(self) -> float | None:
        """The rate (rad/s) at which the env turns the wheels towards the commanded angle,
        or ``None`` where it sets them at once."""
        return None

    def is_parked(self) -> bool:
        """The strict parking test (0.1 m, 3 deg, stopped) on the current state."""
        return strict_parking(self.state(), self.goal())

    def show_path(self, xy: np.ndarray | None) -> None:  # noqa: B027  (optional hook)
        """Draw a planned path on the env's renders, where the env supports it."""


class ParkEnvAdapter(EnvAdapter):
    """Adapter for park_env's ParkingEnv (pose is the rear axle; actions a*A, s*delta_max)."""

    REQUIRED = ("scenario", "pose", "speed", "steer", "vehicle", "config", "elapsed_steps")

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        _require(self.unwrapped, self.REQUIRED, "env.unwrapped (park_env ParkingEnv)",
                 _env_name(env))

    @property
    def dt(self) -> float:
        return float(self.unwrapped.config.policy_dt)

    @property
    def vehicle(self) -> Vehicle:
        return self.unwrapped.vehicle

    @property
    def steer_rate(self) -> float | None:
        u = self.unwrapped
        return u.vehicle.max_steer_rate if u.config.steer_rate_limited else None

    def state(self) -> VehicleState:
        u = self.unwrapped
        x, y, h = (float(v) for v in u.pose)
        return VehicleState(x, y, h, float(u.speed),
                            math.tan(float(u.steer)) / u.vehicle.wheelbase)

    def scenario(self) -> Scenario:
        env = self.unwrapped
        scenario = env.scenario
        s = self.state()
        return scenario.with_(start=(s.x, s.y, s.heading))

    def episode_token(self) -> tuple[object, float]:
        return self.unwrapped.scenario, float(self.unwrapped.elapsed_steps)

    def action(self, acceleration: float, steer: float) -> np.ndarray:
        acceleration, steer = _check_command(acceleration, steer)
        v = self.vehicle
        return np.clip(
            np.array([acceleration / v.max_acceleration, steer / v.max_steer]), -1.0, 1.0
        ).astype(np.float32)

    def crashed(self) -> bool:
        return bool(getattr(self.unwrapped, "_crashed", False))

    def goal(self) -> Pose:
        return tuple(float(v) for v in self.unwrapped.scenario.goal)  # type: ignore[return-value]

    def is_parked(self) -> bool:
        return strict_parking(self.state(), self.goal(), self.unwrapped.config.parking_tolerance)

    def show_path(self, xy: np.ndarray | None) -> None:
        self.unwrapped.set_path_overlay(xy)


class HighwayEnvAdapter(EnvAdapter):
    """Adapter for highway-env's parking envs (centre-referenced slip-angle bicycle).

    State: the rear axle is ``centre - LENGTH / 2 * (cos h, sin h)``; it moves along the
    heading at ``speed * cos(beta)`` with curvature ``tan(delta) / LENGTH``
    (``tan(beta) = tan(delta) / 2``), so the rear-axle model holds exactly in continuous
    time.

    highway-env integrates it with explicit Euler substeps (``simulation_frequency``,
    15 Hz): each substep moves the centre along the heading of the substep's *start*,
    then turns. The heading per metre is exact, but the rear axle runs half a substep
    behind the turn: on a 40 deg arc at 3.7 m/s the Euler car ends a policy step 16 mm
    to the side of where the continuous model puts it, and started from the *motion
    heading* ``h - v kappa tau`` (``tau`` = half a substep) the continuous model is within
    1 mm (``tests/test_agents_expert.py::test_highway_adapter_lag_model_predicts_the_euler_step``).
    With ``compensate_discretisation`` (default) :attr:`lead_time_s` is that ``tau`` and
    the tracker models the delay (see :class:`~agents.expert.tracking.TrackingController`;
    the README's Agents section gives the measured effect).

    Speed: the reported speed is the rear axle's ``speed * cos(beta)``; commanded
    accelerations are divided by ``cos(beta)`` of the new steering on the way back.

    Args:
        env: a highway-env parking env (``parking-v0`` and relatives), after ``reset``.
        vehicle: the car in the rear-axle convention (default: HIGHWAY_CAR, adjusted to
            the env's LENGTH, WIDTH and action ranges if they differ).
        compensate_discretisation: see above.
    """

    EGO = ("position", "heading", "speed", "LENGTH", "WIDTH", "goal", "crashed")

    def __init__(self, env: gym.Env, vehicle: Vehicle | None = None,
                 compensate_discretisation: bool = True) -> None:
        super().__init__(env)
        self.compensate_discretisation = compensate_discretisation
        name = _env_name(env)
        u = self.unwrapped
        _require(u, ("road", "vehicle", "config", "action_type"),
                 "env.unwrapped (highway-env AbstractEnv)", name)
        if u.road is None or u.vehicle is None:
            raise EnvReadError(f"cannot read {name}: road or vehicle is None (call reset first)")
        _require(u.road, ("vehicles", "objects"), "env.unwrapped.road", name)
        _require(u.vehicle, self.EGO, "env.unwrapped.vehicle (the ego)", name)
        goal = u.vehicle.goal
        if goal is None:
            raise EnvReadError(f"cannot read {name}: env.unwrapped.vehicle.goal is None")
        _require(goal, ("position", "heading"), "env.unwrapped.vehicle.goal", name)
        action_type = u.action_type
        _require(action_type, ("acceleration_range", "steering_range"),
                 "env.unwrapped.action_type (highway-env ContinuousAction)", name)
        if "policy_frequency" not in u.config:
            raise EnvReadError(f"cannot read {name}: config has no 'policy_frequency'")
        self._name = name
        self._vehicle = vehicle or self._vehicle_from_env()

    # ------------------------------------------------------------------ helpers
    def _vehicle_from_env(self) -> Vehicle:
        u = self.unwrapped
        ego, action_type = u.vehicle, u.action_type
        a_lo, a_hi = (float(v) for v in action_type.acceleration_range)
        s_lo, s_hi = (float(v) for v in action_type.steering_range)
        changes = {
            "wheelbase": float(ego.LENGTH), "width": float(ego.WIDTH),
            "front_overhang": 0.0, "rear_overhang": 0.0,
            "max_acceleration": min(abs(a_lo), abs(a_hi)),
            "max_steer": min(abs(s_lo), abs(s_hi)),
        }
        current = {k: getattr(HIGHWAY_CAR, k) for k in changes}
        if all(math.isclose(current[k], changes[k], abs_tol=1e-9) for k in changes):
            return HIGHWAY_CAR
        log.info("highway-env car differs from HIGHWAY_CAR: %s", changes)
        return replace(HIGHWAY_CAR, **changes)

    @property
    def _half_length(self) -> float:
        return 0.5 * float(self.unwrapped.vehicle.LENGTH)

    def _to_rear(self, x: float, y: float, heading: float) -> Pose:
        return (*along_heading(x, y, heading, -self._half_length), heading)

    # ------------------------------------------------------------------ adapter API
    @property
    def dt(self) -> float:
        return 1.0 / float(self.unwrapped.config["policy_frequency"])

    @property
    def vehicle(self) -> Vehicle:
        return self._vehicle

    @property
    def lead_time_s(self) -> float:
        if not self.compensate_discretisation:
            return 0.0
        return 0.5 / float(self.unwrapped.config.get("simulation_frequency", 15))

    def _beta(self) -> float:
        """Slip angle (rad) of the steering applied now (0 before the first action)."""
        action = getattr(self.unwrapped.vehicle, "action", None) or {}
        return math.atan(0.5 * math.tan(float(action.get("steering", 0.0))))

    def state(self) -> VehicleState:
        ego = self.unwrapped.vehicle
        x, y, h = self._to_rear(float(ego.position[0]), float(ego.position[1]),
                                float(ego.heading))
        beta = self._beta()
        return VehicleState(x, y, float(wrap_angle(h)), float(ego.speed) * math.cos(beta),
                            2.0 * math.tan(beta) / float(ego.LENGTH))

    def goal(self) -> Pose:
        goal = self.unwrapped.vehicle.goal
        heading = float(wrap_angle(float(goal.heading)))
        return self._to_rear(float(goal.position[0]), float(goal.position[1]), heading)

    def episode_token(self) -> tuple[object, float]:
        u = self.unwrapped
        return u.road, float(getattr(u, "time", getattr(u, "steps", 0)))

    def action(self, acceleration: float, steer: float) -> np.ndarray:
        acceleration, steer = _check_command(acceleration, steer)
        at = self.unwrapped.action_type
        a_lo, a_hi = (float(v) for v in at.acceleration_range)
        s_lo, s_hi = (float(v) for v in at.steering_range)
        s = 2.0 * (steer - s_lo) / (s_hi - s_lo) - 1.0
        # The tracker speaks of the rear axle's speed v cos(beta); the env integrates v.
        ego = self.unwrapped.vehicle
        v_rear = float(ego.speed) * math.cos(self._beta())
        target = (v_rear + acceleration * self.dt) / math.cos(math.atan(0.5 * math.tan(steer)))
        accel = (target - float(ego.speed)) / self.dt
        a = 2.0 * (accel - a_lo) / (a_hi - a_lo) - 1.0
        return np.clip(np.array([a, s]), -1.0, 1.0).astype(np.float32)

    def crashed(self) -> bool:
        return bool(self.unwrapped.vehicle.crashed)

    def obstacles(self) -> tuple[list, list]:
        """(walls, parked cars): rectangles of the solid objects and other vehicles (m)."""
        u = self.unwrapped
        ego = u.vehicle
        controlled = {id(v) for v in getattr(u, "controlled_vehicles", ())}
        walls, cars = [], []
        for k, obj in enumerate(u.road.objects):
            if not getattr(obj, "solid", True) or not getattr(obj, "collidable", True):
                continue  # landmarks (the goal) are not solid
            _require(obj, ("position", "heading", "LENGTH", "WIDTH"),
                     f"env.unwrapped.road.objects[{k}]", self._name)
            walls.append(_rectangle(float(obj.position[0]), float(obj.position[1]),
                                    float(obj.heading), float(obj.LENGTH), float(obj.WIDTH)))
        for k, veh in enumerate(u.road.vehicles):
            if veh is ego or id(veh) in controlled or not getattr(veh, "collidable", True):
                continue
            _require(veh, ("position", "heading", "LENGTH", "WIDTH"),
                     f"env.unwrapped.road.vehicles[{k}]", self._name)
            if abs(float(getattr(veh, "speed", 0.0))) > 1e-6:
                log.warning("vehicle %d moves (%.2f m/s); planned as a static obstacle",
                            k, float(veh.speed))
            cars.append(_rectangle(float(veh.position[0]), float(veh.position[1]),
                                   float(veh.heading), float(veh.LENGTH), float(veh.WIDTH)))
        return walls, cars

    def scenario(self) -> Scenario:
        walls, cars = self.obstacles()
        s = self.state()
        return Scenario(
            start=(s.x, s.y, s.heading),
            goal=self.goal(),
            vehicle=self._vehicle,
            obstacles=(*walls, *cars),
            bounds=_bounds_inside(walls, (s.x, s.y)),
            collision_model="footprint",
            name="highway_env",
        )


def _bounds_inside(walls: list, point: tuple[float, float]
                   ) -> tuple[float, float, float, float] | None:
    """The axis-aligned box enclosed by the walls around ``point`` (m), if there is one.

    The free region inside the walls' bounding box that contains the point must be a
    rectangle (within 1e-6 of its envelope's area); otherwise ``None`` (no bounds, the
    walls still count as obstacles).
    """
    if not walls:
        return None
    union = shapely.union_all([shapely.Polygon(w) for w in walls])
    free = shapely.box(*union.bounds).difference(union)
    here = shapely.Point(point)
    for part in shapely.get_parts(free):
        if part.covers(here):
            envelope = part.envelope
            if abs(envelope.area - part.area) <= 1e-6 * max(envelope.area, 1.0):
                return tuple(float(b) for b in part.bounds)  # type: ignore[return-value]
            return None
    return None


def make_adapter(env: gym.Env, compensate_discretisation: bool = True) -> EnvAdapter:
    """The adapter for ``env``: park_env's ParkingEnv or a highway-env parking env.

    ``compensate_discretisation`` is passed to :class:`HighwayEnvAdapter` (park_env
    integrates exactly and needs none).

    Raises:
        EnvReadError: the env is neither; the message names what was looked for.
    """
    u = _unwrapped(env)
    if all(hasattr(u, n) for n in ParkEnvAdapter.REQUIRED):
        return ParkEnvAdapter(env)
    if hasattr(u, "road") and hasattr(u, "vehicle"):
        return HighwayEnvAdapter(env, compensate_discretisation=compensate_discretisation)
    missing_park = [n for n in ParkEnvAdapter.REQUIRED if not hasattr(u, n)]
    missing_hw = [n for n in ("road", "vehicle") if not hasattr(u, n)]
    raise EnvReadError(
        f"cannot read the parking scene of {_env_name(env)}: it is neither park_env's "
        f"ParkingEnv (env.unwrapped lacks {', '.join(missing_park)}) nor a highway-env "
        f"parking env (env.unwrapped lacks {', '.join(missing_hw)})"
    )
