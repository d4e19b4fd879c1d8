"""Tests of the learners' observation option (agents.common.observations) in both env
families: keys, shapes, bounds, the goal keys HER needs, and the clear refusals."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from agents.common.observations import (
    GEAR_KEY,
    NEIGHBOUR_FEATURES,
    NEIGHBOURS_KEY,
    OBSERVATIONS,
    RANGES_KEY,
    GoalLidarObservation,
    Observation,
    neighbour_features,
    parked_poses,
    policy_observation,
)

GOAL_KEYS = {"observation", "achieved_goal", "desired_goal"}


@pytest.mark.parametrize("env_id, config", [("ParkEnv/Bay-v0", {}),
                                            ("parking-v0", {"vehicles_count": 10})])
def test_lidar_adds_ranges_to_the_goal_dict(env_id: str, config: dict) -> None:
    env = Observation("lidar", beams=16).make_env(env_id, config)
    try:
        assert set(env.observation_space.spaces) == GOAL_KEYS | {RANGES_KEY, GEAR_KEY}
        assert env.observation_space[RANGES_KEY].shape == (16,)
        obs, _ = env.reset(seed=3)
        for _ in range(2):
            assert set(obs) == GOAL_KEYS | {RANGES_KEY, GEAR_KEY}
            ranges = obs[RANGES_KEY]
            assert ranges.shape == (16,) and ranges.dtype == np.float32
            assert np.all((ranges >= 0.0) & (ranges <= 1.0))
            assert ranges.min() < 1.0  # a wall or a parked car is in range somewhere
            for key in GOAL_KEYS:
                assert obs[key].shape == (6,)
            obs, *_ = env.step(np.zeros(2, dtype=np.float32))
        # HER's reward recomputation still works through the wrapper
        reward = env.unwrapped.compute_reward(obs["achieved_goal"], obs["desired_goal"], {})
        assert np.isfinite(reward)
    finally:
        env.close()


@pytest.mark.parametrize("env_id", ["ParkEnv/PaperReverse-v0", "parking-v0"])
def test_goal_is_the_env_as_it_is(env_id: str) -> None:
    env = Observation().make_env(env_id)
    try:
        assert set(env.observation_space.spaces) == GOAL_KEYS
        assert not isinstance(env, GoalLidarObservation)
    finally:
        env.close()


def test_park_env_lidar_is_its_range_sensor() -> None:
    config = Observation("lidar", beams=8, park_env_range_m=12.0).config("ParkEnv/Bay-v0", {})
    assert config == {"range_sensor_beams": 8, "range_sensor_max_range": 12.0}


def test_highway_lidar_is_its_own_observation_type() -> None:
    config = Observation("lidar").config("parking-v0", {"vehicles_count": 10})
    assert config["vehicles_count"] == 10
    types = [c["type"] for c in config["observation"]["observation_configs"]]
    assert config["observation"]["type"] == "TupleObservation"
    assert types == ["KinematicsGoal", "LidarObservation"]


@pytest.mark.parametrize("env_id, config, taken", [
    ("ParkEnv/Bay-v0", {"range_sensor_beams": 4}, "range_sensor_beams"),
    ("parking-v0", {"observation": {"type": "KinematicsGoal"}}, "'observation'"),
])
def test_a_clashing_config_is_refused(env_id: str, config: dict, taken: str) -> None:
    with pytest.raises(ValueError, match=taken):
        Observation("lidar").config(env_id, config)


def test_bad_options_are_refused() -> None:
    with pytest.raises(ValueError, match="unknown observation 'radar'"):
        Observation("radar")
    with pytest.raises(ValueError, match="beams"):
        Observation("lidar", beams=2)
    with pytest.raises(ValueError, match="highway_range_m"):
        Observation("lidar", highway_range_m=float("nan"))
    with pytest.raises(ValueError, match="unknown observation field"):
        Observation.from_record({"name": "lidar", "cells": 3})
    with pytest.raises(ValueError, match="neighbours"):
        Observation("lidar", neighbours=-1)
    with pytest.raises(ValueError, match="part of the 'lidar' observation"):
        Observation("goal", neighbours=2)
    with pytest.raises(ValueError, match="highway-env's parked cars"):
        Observation("lidar", neighbours=2).config("ParkEnv/Bay-v0", {})
    assert OBSERVATIONS[0] == "goal"


def test_the_option_travels_in_run_json(tmp_path) -> None:
    run = tmp_path / "run"
    run.mkdir()
    assert policy_observation(run / "policy.zip") == Observation()  # no run.json
    option = Observation("lidar", beams=24)
    (run / "run.json").write_text(json.dumps({"observation": option.record()}))
    assert policy_observation(run / "policy.zip") == option
    assert policy_observation(run) == option
    (run / "run.json").write_text(json.dumps({"observation": "lidar"}))
    assert policy_observation(run) == Observation("lidar")


def test_world_rays_turn_into_the_cars_frame() -> None:
    from agents.common.observations import to_car_frame

    world = np.array([0.1, 0.2, 0.3, 0.4], dtype=np.float32)  # rays to +x, +y, -x, -y
    assert np.allclose(to_car_frame(world, 0.0), world)
    assert np.allclose(to_car_frame(world, np.pi / 2), [0.2, 0.3, 0.4, 0.1])  # facing +y
    assert np.allclose(to_car_frame(world, -np.pi / 4), [0.25, 0.15, 0.25, 0.35])


def test_highway_beam_zero_looks_ahead_of_the_car() -> None:
    env = Observation("lidar", beams=64).make_env("parking-v0")  # walls only
    try:
        env.reset(seed=1)
        lidar = env
        while not isinstance(lidar, GoalLidarObservation):
            lidar = lidar.env
        car = env.unwrapped.vehicle
        obs = None
        for heading in (0.0, np.pi / 2, 2.5):  # face a wall at a known distance
            car.heading = heading
            obs = env.unwrapped.observation_type.observe()
            ranges = lidar.observation(obs)[RANGES_KEY]
            ahead = 30.0 * ranges[0]
            # walls at x = +-35 and y = +-21 (1 m thick): the ray ahead ends on the first
            c, s = np.cos(heading), np.sin(heading)
            hits = [(34.5 - car.position[0]) / c if c > 1e-9 else np.inf,
                    (20.5 - car.position[1]) / s if s > 1e-9 else np.inf,
                    (-34.5 - car.position[0]) / c if c < -1e-9 else np.inf]
            assert ahead == pytest.approx(min(min(hits), 30.0), abs=1.0)
    finally:
        env.close()


@pytest.mark.parametrize("env_id", ["ParkEnv/Bay-v0", "parking-v0"])
def test_gear_is_the_direction_last_moved_in(env_id: str) -> None:
    env = Observation("lidar", beams=8).make_env(env_id)
    try:
        obs, _ = env.reset(seed=0)
        gears = [float(obs[GEAR_KEY][0])]
        for action in [[1.0, 0.0]] * 3 + [[-1.0, 0.0]] * 8:  # forward, brake, reverse
            obs, *_ = env.step(np.array(action, dtype=np.float32))
            gears.append(float(obs[GEAR_KEY][0]))
        assert gears[0] == 0.0 and gears[1:4] == [1.0, 1.0, 1.0] and gears[-1] == -1.0
        obs, _ = env.reset(seed=1)
        assert obs[GEAR_KEY][0] == 0.0
    finally:
        env.close()


def test_neighbours_are_the_nearest_parked_cars_in_the_cars_frame() -> None:
    pytest.importorskip("highway_env")
    env = Observation("lidar", neighbours=3).make_env("parking-v0", {"vehicles_count": 10})
    try:
        obs, _ = env.reset(seed=4)
        ego = env.unwrapped.vehicle
        parked = parked_poses(env)
    finally:
        env.close()
    assert parked.shape == (10, 3)
    rows = obs[NEIGHBOURS_KEY]
    assert rows.shape == (3, len(NEIGHBOUR_FEATURES)) and np.all(rows[:, 0] == 1.0)
    # by hand: the nearest car's centre in the car's frame, its heading doubled
    nearest = parked[np.argmin(np.linalg.norm(parked[:, :2] - ego.position, axis=1))]
    c, s = math.cos(ego.heading), math.sin(ego.heading)
    dx, dy = nearest[:2] - ego.position
    expected = [1.0, (c * dx + s * dy) / 10, (-s * dx + c * dy) / 10,
                math.cos(2 * (nearest[2] - ego.heading)), math.sin(2 * (nearest[2] - ego.heading))]
    np.testing.assert_allclose(rows[0], expected, atol=1e-5)
    distances = np.hypot(rows[:, 1], rows[:, 2])
    assert np.all(np.diff(distances) >= 0)  # nearest first


def test_fewer_parked_cars_than_neighbours_leave_rows_of_zeros() -> None:
    pytest.importorskip("highway_env")
    env = Observation("lidar", neighbours=2).make_env("parking-v0", {"vehicles_count": 1})
    try:
        obs, _ = env.reset(seed=0)
        after, *_ = env.step(np.zeros(2, dtype=np.float32))
    finally:
        env.close()
    for o in (obs, after):
        assert o[NEIGHBOURS_KEY][0, 0] == 1.0
        assert np.all(o[NEIGHBOURS_KEY][1] == 0.0)
    assert neighbour_features(np.zeros(6), np.zeros((0, 3)), 2).tolist() == [[0.0] * 5] * 2
