"""Tests of the parking lot's mirror images (agents.learning.symmetry): an image of an
observation is what the env observes in the mirrored world, and labels turn with it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.common.observations import (
    GEAR_KEY,
    NEIGHBOURS_KEY,
    RANGES_KEY,
    GoalLidarObservation,
    Observation,
    neighbour_features,
    parked_poses,
)
from agents.learning.symmetry import IMAGES, KINEMATIC_KEYS, lot_images, mirrored

pytest.importorskip("highway_env")


def _lidar_wrapper(env) -> GoalLidarObservation:
    while not isinstance(env, GoalLidarObservation):
        env = env.env
    return env


def _turn_world(env, sx: float, sy: float) -> None:
    """Every vehicle and object of the env's road moved to its image under ``x -> sx x``,
    ``y -> sy y`` (the goal landmark and the walls included)."""
    road = env.unwrapped.road
    for thing in road.vehicles + road.objects:
        thing.position = np.array([sx * thing.position[0], sy * thing.position[1]])
        thing.heading = math.atan2(sy * math.sin(thing.heading), sx * math.cos(thing.heading))


@pytest.mark.parametrize(("sx", "sy"), IMAGES)
def test_an_image_is_what_the_env_observes_in_the_mirrored_lot(sx, sy) -> None:
    env = Observation("lidar", beams=32, neighbours=4).make_env("parking-v0",
                                                                {"vehicles_count": 10})
    try:
        env.reset(seed=11)
        ego = env.unwrapped.controlled_vehicles[0]
        ego.position = np.array([2.7, 4.3])  # off the spots' edges (a ray along one is a tie)
        ego.heading, ego.speed = 0.7, 2.0
        wrapper = _lidar_wrapper(env)
        observed = []
        for turn in (False, True):
            if turn:
                _turn_world(env, sx, sy)
            seen = wrapper.observation(env.unwrapped.observation_type.observe())
            seen[NEIGHBOURS_KEY] = neighbour_features(seen["observation"], parked_poses(env), 4)
            observed.append(seen)
        before, after = observed
    finally:
        env.close()
    batch = {k: np.asarray(v, dtype=np.float32)[None] for k, v in before.items()}
    image, _ = mirrored(batch, np.zeros((1, 2), np.float32), sx, sy)
    for key in KINEMATIC_KEYS:
        np.testing.assert_allclose(image[key][0], after[key], atol=1e-6)
    assert np.any(batch[RANGES_KEY][0] < 0.5)  # parked cars or walls within the beams
    np.testing.assert_allclose(image[RANGES_KEY][0], after[RANGES_KEY], atol=1e-5)
    if sx * sy < 0:  # a mirror swaps left and right: the ranges are not symmetric here
        assert not np.allclose(image[RANGES_KEY][0], batch[RANGES_KEY][0], atol=1e-2)
    # the parked neighbours, in the car's frame, keep their order
    np.testing.assert_allclose(image[NEIGHBOURS_KEY][0], after[NEIGHBOURS_KEY], atol=1e-5)
    assert np.any(np.abs(before[NEIGHBOURS_KEY][:, 2]) > 0.05)  # off the car's axis


def test_labels_steer_the_other_way_in_a_mirror_and_the_images_stack() -> None:
    rng = np.random.default_rng(0)
    obs = {"observation": rng.normal(size=(5, 6)).astype(np.float32),
           "achieved_goal": rng.normal(size=(5, 6)).astype(np.float32),
           "desired_goal": rng.normal(size=(5, 6)).astype(np.float32),
           RANGES_KEY: rng.uniform(size=(5, 8)).astype(np.float32),
           GEAR_KEY: np.ones((5, 1), np.float32)}
    labels = rng.uniform(-1, 1, size=(5, 2)).astype(np.float32)
    _, mirror = mirrored(obs, labels, -1.0, 1.0)
    _, half_turn = mirrored(obs, labels, -1.0, -1.0)
    np.testing.assert_array_equal(mirror, labels * [1, -1])
    np.testing.assert_array_equal(half_turn, labels)
    every, every_label = lot_images(obs, labels)
    assert every_label.shape == (20, 2) and every[RANGES_KEY].shape == (20, 8)
    np.testing.assert_array_equal(every["observation"][:5], obs["observation"])
    np.testing.assert_array_equal(every[GEAR_KEY], np.ones((20, 1)))
    twice, _ = mirrored(*mirrored(obs, labels, 1.0, -1.0), 1.0, -1.0)
    for key in obs:
        np.testing.assert_array_equal(twice[key], obs[key])
    with pytest.raises(ValueError, match="cannot mirror"):
        mirrored({**obs, "lanes": obs[GEAR_KEY]}, labels, -1.0, 1.0)
