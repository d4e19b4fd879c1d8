"""Tests of the features the learned policies compute inside the network
(agents.policies.standardise): the ego-frame goal and velocity."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from gymnasium import spaces

from agents.policies.standardise import (
    DEFAULT_SCALES,
    EGO_GOAL_FEATURES,
    EgoGoalExtractor,
    ego_goal_features,
)


def _row(x: float, y: float, vx: float, vy: float, heading: float) -> list[float]:
    values = [x, y, vx, vy, math.cos(heading), math.sin(heading)]
    return [v / s for v, s in zip(values, DEFAULT_SCALES, strict=True)]


@pytest.mark.parametrize("heading", [0.0, math.pi / 2, -2.0])
def test_ego_goal_features_are_in_the_cars_frame(heading: float) -> None:
    # the goal 10 m ahead and 5 m to the left of the car, facing the car's way + 30 deg;
    # the car moving at 2 m/s straight ahead
    c, s = math.cos(heading), math.sin(heading)
    car = (3.0, -4.0)
    goal = (car[0] + 10 * c - 5 * s, car[1] + 10 * s + 5 * c)
    obs = torch.tensor([_row(*car, 2 * c, 2 * s, heading)])
    des = torch.tensor([_row(*goal, 0.0, 0.0, heading + math.radians(30))])
    features = ego_goal_features(obs, des, torch.tensor(DEFAULT_SCALES)).numpy()[0]
    assert len(features) == len(EGO_GOAL_FEATURES)
    expected = [1.0, 0.5, math.cos(math.radians(30)), math.sin(math.radians(30)), 0.4, 0.0,
                math.hypot(10, 5) / 10]
    assert np.allclose(features, expected, atol=1e-5)


def test_extractor_appends_the_features() -> None:
    box = spaces.Box(-np.inf, np.inf, (6,), np.float32)
    space = spaces.Dict({"observation": box, "achieved_goal": box, "desired_goal": box,
                         "ranges": spaces.Box(0, 1, (4,), np.float32)})
    stats = {k: [0.0] * sp.shape[0] for k, sp in space.spaces.items()}
    ones = {k: [1.0] * sp.shape[0] for k, sp in space.spaces.items()}
    extractor = EgoGoalExtractor(space, stats, ones)
    assert extractor.features_dim == 6 * 3 + 4 + len(EGO_GOAL_FEATURES)
    batch = {k: torch.zeros((2, sp.shape[0])) for k, sp in space.spaces.items()}
    batch["observation"][:, 4] = 1.0
    batch["desired_goal"][:, 4] = 1.0
    assert extractor(batch).shape == (2, extractor.features_dim)
    with pytest.raises(ValueError, match="desired_goal"):
        EgoGoalExtractor(spaces.Dict({"observation": box}), {"observation": [0.0] * 6},
                         {"observation": [1.0] * 6})
