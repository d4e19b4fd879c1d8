"""What a learned policy observes: one named option that BC, DAgger, SB3 and the
evaluation share (:data:`OBSERVATIONS`).

* ``"goal"`` — the env's own goal-conditioned dict (``observation``, ``achieved_goal``,
  ``desired_goal``): the car's kinematics and the goal, no walls and no parked cars.
* ``"lidar"`` — the same dict plus two keys. ``"ranges"``, ``Box(0, 1, (beams,),
  float32)``: the free distance along ``beams`` evenly spaced beams divided by the beam
  range (1: nothing within range). ``"gear"``, ``Box(-1, 1, (1,), float32)``: the
  direction the car last moved in this episode (+1, -1, 0 before it moved;
  :class:`LastGear`), since at rest a memoryless policy cannot otherwise tell the start
  of a manoeuvre from a cusp. The three goal keys are untouched, so SB3's HER relabels
  goals exactly as before (the extra keys are stored and replayed as they are).

  - park_env (``ParkEnv/...``): its own range sensor (``range_sensor_beams``,
    ``range_sensor_max_range``): beams from the centre of the car body in the car's
    frame (beam 0 straight ahead, counter-clockwise), the body's outline subtracted, so
    0 is touching.
  - highway-env (``parking-v0``): its own ``LidarObservation`` through its
    ``observation`` config, as a ``TupleObservation`` of the usual ``KinematicsGoal``
    and the lidar; :class:`GoalLidarObservation` turns the tuple into the flat dict.
    highway-env casts its rays in fixed world directions (ray ``k`` at ``k * 360 / n``
    deg from +x) from the car's centre; the wrapper turns them into the car's frame like
    park_env's beams (beam 0 straight ahead, counter-clockwise in x-y), each beam
    interpolated linearly between the two world rays beside it, so in both families the
    same beam looks the same way relative to the car. Distances are from the car's
    centre (the car is 5 m x 2 m: 1 m to the side, 2.5 m ahead is touching). Only
    highway-env's distance column is kept: its second column, the obstacles' speed
    along each ray relative to the car, is minus the car's own velocity for the parked
    cars and walls, already in ``observation``.

With ``neighbours`` K > 0 (highway-env only) the ``"lidar"`` option adds a third key,
``"neighbours"``, ``Box(-inf, inf, (K, 5), float32)``: the K parked cars nearest to the
car's centre, nearest first, each as ``[present, ahead, left, cos 2a, sin 2a]`` in the
car's frame (:func:`neighbour_features`): 1, the offset of its centre from the car's
(10 m units) along and across the car's heading, and its heading ``a`` relative to the
car's, doubled because a parked car seen end-on is the same obstacle both ways (rows of
zeros when the lot has fewer cars). These are highway-env's ``Kinematics`` features of
the nearest vehicles, turned into the car's frame; the lidar sees a car beside the slot
only as a few beams from the car's centre, while these place its body exactly. They are
computed from the car's pose as the goal dict's ``observation`` rounds it (float32) and
the road's parked cars, so a stored episode's observations give the same numbers again
from its seed's scene (:func:`parked_poses`).

The option travels with a trained policy: training commands write it into their
``run.json`` (key ``"observation"``) and :func:`policy_observation` reads it back, so
``agents.evaluate --policy PATH`` and the benchmark make the env the policy was trained
on.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import RecordConstructorArgs

from agents.common.envs import make_env
from agents.common.provenance import read_run_record
from park_env.checks import check_count, unknown_names

#: The observation options, the default first.
OBSERVATIONS: tuple[str, ...] = ("goal", "lidar")
DEFAULT_OBSERVATION = "goal"
#: The keys the ``"lidar"`` option adds.
RANGES_KEY = "ranges"
GEAR_KEY = "gear"
NEIGHBOURS_KEY = "neighbours"
#: The columns of ``"neighbours"`` (lengths in :data:`NEIGHBOUR_UNIT_M`).
NEIGHBOUR_FEATURES = ("present", "ahead", "left", "cos_2a", "sin_2a")
NEIGHBOUR_UNIT_M = 10.0
#: Speeds below this (m/s) leave the gear as it was.
GEAR_SPEED = 0.05
#: highway-env's goal observation (its ``ParkingEnv.PARKING_OBS``), the tuple's first part.
HIGHWAY_GOAL_OBSERVATION: Mapping[str, Any] = {
    "type": "KinematicsGoal",
    "features": ["x", "y", "vx", "vy", "cos_h", "sin_h"],
    "scales": [100, 100, 5, 5, 1, 1],
    "normalize": False,
}


@dataclass(frozen=True)
class Observation:
    """An observation option and its beams.

    Attributes:
        name: one of :data:`OBSERVATIONS`.
        beams: ``"lidar"``: number of beams (park_env) or angular sectors (highway-env),
            an int in [4, 1024].
        park_env_range_m: ``"lidar"``: park_env's beam range (m); ``None``: 4 x the car's
            length (park_env's own default).
        highway_range_m: ``"lidar"``: highway-env's lidar range (m); its lot is 70 m x 42 m.
        neighbours: ``"lidar"`` in highway-env: the nearest parked cars observed in the
            car's frame (``"neighbours"``; 0: none), an int in [0, 64].
    """

    name: str = DEFAULT_OBSERVATION
    beams: int = 32
    park_env_range_m: float | None = None
    highway_range_m: float = 30.0
    neighbours: int = 0

    def __post_init__(self) -> None:
        if self.name not in OBSERVATIONS:
            raise ValueError(f"unknown observation {self.name!r}; choose one of "
                             f"{', '.join(OBSERVATIONS)}")
        check_count(self, ("beams",), 4, 1024)
        check_count(self, ("neighbours",), 0, 64)
        if self.neighbours and self.name != "lidar":
            raise ValueError("neighbours are part of the 'lidar' observation")
        for name in ("park_env_range_m", "highway_range_m"):
            value = getattr(self, name)
            if value is not None and not (isinstance(value, int | float)
                                          and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number of metres, got {value!r}")

    @classmethod
    def from_record(cls, record: str | Mapping[str, Any] | None) -> Observation:
        """From a name or from :meth:`record`'s dict (``None``: the default).

        Raises:
            ValueError: an unknown name or field.
        """
        if record is None:
            return cls()
        if isinstance(record, str):
            return cls(record)
        problem = unknown_names(record, (f.name for f in fields(cls)), "observation field")
        if problem:
            raise ValueError(problem)
        return cls(**record)

    def record(self) -> dict[str, Any]:
        """The option as a JSON-able dict (what ``run.json`` holds)."""
        return asdict(self)

    def config(self, env_id: str, config: Mapping[str, Any] | None) -> dict[str, Any]:
        """The env config that gives this observation (``config`` as it is for ``"goal"``).

        Raises:
            ValueError: ``config`` already sets what the option sets (park_env's
                ``range_sensor_beams`` / ``range_sensor_max_range``, highway-env's
                ``observation``).
        """
        config = dict(config or {})
        if self.name == "goal":
            return config
        if is_park_env(env_id):
            if self.neighbours:
                raise ValueError("neighbours are highway-env's parked cars; park_env's "
                                 "obstacles are seen by its range beams alone")
            taken = [k for k in ("range_sensor_beams", "range_sensor_max_range") if k in config]
            if taken:
                raise ValueError(f"observation 'lidar' sets {', '.join(taken)} itself; "
                                 "leave it out of the config")
            config["range_sensor_beams"] = self.beams
            if self.park_env_range_m is not None:
                config["range_sensor_max_range"] = float(self.park_env_range_m)
            return config
        if "observation" in config:
            raise ValueError("observation 'lidar' sets highway-env's 'observation' config "
                             "itself; leave it out of the config")
        config["observation"] = {
            "type": "TupleObservation",
            "observation_configs": [
                dict(HIGHWAY_GOAL_OBSERVATION),
                {"type": "LidarObservation", "cells": self.beams,
                 "maximum_range": float(self.highway_range_m), "normalize": True},
            ],
        }
        return config

    def wrap(self, env: gym.Env, env_id: str, config: Mapping[str, Any] | None = None
             ) -> gym.Env:
        """``env`` (made with :meth:`config` of ``config``) as this option's observations
        show it."""
        if self.name == "goal":
            return env
        if not is_park_env(env_id):
            env = GoalLidarObservation(env)
            if self.neighbours:
                env = ParkedNeighbours(env, self.neighbours)
        scales = (config or {}).get("observation_scales", (100.0, 100.0, 5.0, 5.0, 1.0, 1.0))
        return LastGear(env, tuple(float(v) for v in scales))

    def make_env(self, env_id: str, config: Mapping[str, Any] | None = None,
                 **kwargs: Any) -> gym.Env:
        """:func:`~agents.common.envs.make_env` with this observation.

        The expert reads the env's internals, not its observations, so it drives a
        learner's env as it drives any other.

        Raises:
            ValueError: see :meth:`config`.
            EnvIdError, EnvConfigError: see :func:`~agents.common.envs.make_env`.
        """
        env = make_env(env_id, self.config(env_id, config), **kwargs)
        try:
            return self.wrap(env, env_id, config)
        except ValueError:
            env.close()
            raise


class LastGear(gym.Wrapper, RecordConstructorArgs):
    """Adds ``"gear"``, ``Box(-1, 1, (1,), float32)``: the direction the car last moved in
    (+1 forward, -1 reverse, 0 not yet this episode), from the signed speed along its
    heading in the goal dict's ``observation`` (``scales`` are its divisors of
    ``[x, y, vx, vy, cos_h, sin_h]``); speeds below :data:`GEAR_SPEED` keep the gear.

    At rest a memoryless policy cannot tell the start of a manoeuvre from a cusp (where
    the expert, having reversed, now drives forward from almost the same pose); the gear
    it last moved in tells them apart.
    """

    def __init__(self, env: gym.Env, scales: tuple[float, ...] = (100.0, 100.0, 5.0, 5.0,
                                                                    1.0, 1.0)) -> None:
        RecordConstructorArgs.__init__(self, scales=tuple(scales))
        gym.Wrapper.__init__(self, env)
        space = env.observation_space
        if not (isinstance(space, spaces.Dict) and "observation" in space.spaces):
            raise ValueError(f"LastGear needs a goal dict observation, got {space}")
        self.observation_space = spaces.Dict(
            {**space.spaces, GEAR_KEY: spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)})
        self._scales = np.asarray(scales, dtype=float)
        self._gear = 0.0

    def _with_gear(self, obs: Mapping[str, Any]) -> dict[str, Any]:
        o = np.asarray(obs["observation"], dtype=float) * self._scales
        speed = o[2] * o[4] + o[3] * o[5]  # along the heading (m/s)
        if abs(speed) >= GEAR_SPEED:
            self._gear = 1.0 if speed > 0 else -1.0
        return {**obs, GEAR_KEY: np.array([self._gear], dtype=np.float32)}

    def reset(self, **kwargs: Any) -> tuple[dict[str, Any], dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self._gear = 0.0
        return self._with_gear(obs), info

    def step(self, action: Any) -> tuple[dict[str, Any], Any, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._with_gear(obs), reward, terminated, truncated, info


def is_park_env(env_id: str) -> bool:
    """Whether ``env_id`` is one of park_env's (``ParkEnv/...``)."""
    return env_id.startswith("ParkEnv/")


class GoalLidarObservation(gym.ObservationWrapper, RecordConstructorArgs):
    """highway-env's ``(goal dict, lidar (cells, 2))`` tuple as one flat dict: the goal
    keys and ``"ranges"``, the lidar's distance column turned into the car's frame (see
    the module doc; the car's heading is read from the goal dict's ``cos_h``, ``sin_h``).

    Raises:
        ValueError: the env's observation space is not that tuple.
    """

    def __init__(self, env: gym.Env) -> None:
        RecordConstructorArgs.__init__(self)
        gym.ObservationWrapper.__init__(self, env)
        space = env.observation_space
        if not (isinstance(space, spaces.Tuple) and len(space.spaces) == 2
                and isinstance(space.spaces[0], spaces.Dict)
                and isinstance(space.spaces[1], spaces.Box)
                and len(space.spaces[1].shape) == 2):
            raise ValueError("GoalLidarObservation needs highway-env's TupleObservation of "
                             f"KinematicsGoal and LidarObservation, got {space}")
        goal, lidar = space.spaces
        keys: dict[str, spaces.Space] = dict(goal.spaces)
        keys[RANGES_KEY] = spaces.Box(0.0, 1.0, shape=(lidar.shape[0],), dtype=np.float32)
        self.observation_space = spaces.Dict(keys)

    def observation(self, observation: Any) -> dict[str, np.ndarray]:
        goal, lidar = observation
        out = dict(goal)
        world = np.clip(np.asarray(lidar, dtype=np.float32)[:, 0], 0.0, 1.0)
        features = np.asarray(goal["observation"], dtype=float)
        out[RANGES_KEY] = to_car_frame(world, math.atan2(features[5], features[4]))
        return out


def to_car_frame(world: np.ndarray, heading: float) -> np.ndarray:
    """Ranges of rays in world directions ``k * 2 pi / n`` as beams in the car's frame
    (beam ``j`` at ``heading + j * 2 pi / n``), linearly interpolated between the two
    world rays beside each beam."""
    n = len(world)
    position = (heading / (2.0 * math.pi) * n + np.arange(n)) % n
    below = np.floor(position).astype(int)
    weight = (position - below).astype(np.float32)
    return ((1.0 - weight) * world[below % n] + weight * world[(below + 1) % n]
            ).astype(np.float32)


def parked_poses(env: gym.Env) -> np.ndarray:
    """The poses ``(P, 3)`` ``[x, y, heading]`` (m, m, rad) of the vehicles on a
    highway-env road other than the ones the agent drives: ``parking-v0``'s parked cars."""
    base = env.unwrapped
    own = {id(v) for v in base.controlled_vehicles}
    return np.array([[*v.position, v.heading] for v in base.road.vehicles
                     if id(v) not in own], dtype=float).reshape(-1, 3)


def neighbour_features(kinematics: np.ndarray, parked: np.ndarray, count: int) -> np.ndarray:
    """The ``count`` parked cars (``parked`` poses (P, 3)) nearest to the car whose goal
    dict ``observation`` row is ``kinematics`` (highway-env's ``[x, y, vx, vy, cos_h,
    sin_h]`` divided by :data:`HIGHWAY_GOAL_OBSERVATION`'s scales), as ``(count, 5)``
    float32 rows of :data:`NEIGHBOUR_FEATURES` (see the module doc); nearest first, ties
    in ``parked``'s order."""
    row = (np.asarray(kinematics, dtype=np.float32).astype(float)
           * np.asarray(HIGHWAY_GOAL_OBSERVATION["scales"]))
    heading = math.atan2(row[5], row[4])
    c, s = math.cos(heading), math.sin(heading)
    offset = parked[:, :2] - row[:2]
    order = np.argsort(np.hypot(offset[:, 0], offset[:, 1]), kind="stable")[:count]
    relative = parked[order, 2] - heading
    out = np.zeros((count, len(NEIGHBOUR_FEATURES)), dtype=np.float32)
    d = offset[order]
    out[:len(order), 0] = 1.0
    out[:len(order), 1] = (c * d[:, 0] + s * d[:, 1]) / NEIGHBOUR_UNIT_M
    out[:len(order), 2] = (-s * d[:, 0] + c * d[:, 1]) / NEIGHBOUR_UNIT_M
    out[:len(order), 3] = np.cos(2 * relative)
    out[:len(order), 4] = np.sin(2 * relative)
    return out


class ParkedNeighbours(gym.ObservationWrapper, RecordConstructorArgs):
    """Adds ``"neighbours"``: the ``count`` nearest parked cars of a highway-env parking
    env in the car's frame (:func:`neighbour_features`; see the module doc).

    Raises:
        ValueError: the observation is not a goal dict, or the env has no road.
    """

    def __init__(self, env: gym.Env, count: int) -> None:
        RecordConstructorArgs.__init__(self, count=count)
        gym.ObservationWrapper.__init__(self, env)
        space = env.observation_space
        if not (isinstance(space, spaces.Dict) and "observation" in space.spaces):
            raise ValueError(f"ParkedNeighbours needs a goal dict observation, got {space}")
        if not hasattr(env.unwrapped, "road"):
            raise ValueError("ParkedNeighbours needs a highway-env env (its road's cars)")
        self.count = count
        self.observation_space = spaces.Dict({**space.spaces, NEIGHBOURS_KEY: spaces.Box(
            -np.inf, np.inf, shape=(count, len(NEIGHBOUR_FEATURES)), dtype=np.float32)})

    def observation(self, observation: Any) -> dict[str, np.ndarray]:
        return {**observation, NEIGHBOURS_KEY: neighbour_features(
            observation["observation"], parked_poses(self.env), self.count)}


def policy_observation(path: str | Path) -> Observation:
    """The observation a trained policy was trained with: ``"observation"`` of the
    ``run.json`` beside the model zip (or in the run folder); the default (``"goal"``)
    when there is none or it does not say.

    Raises:
        ValueError: the run.json names an unknown option.
    """
    return Observation.from_record(read_run_record(path).get("observation"))
