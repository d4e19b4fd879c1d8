"""Observation standardisation inside an SB3 policy, so a saved policy carries it.

The parking observations are scaled by fixed factors (positions / 100 m), so a 10 cm
error is 0.001 at the network's input. Behaviour cloning learns much finer control when
each input is first standardised with the mean and standard deviation of the training
data. :class:`StandardisedExtractor` is SB3's ``CombinedExtractor`` after that fixed
affine map (the statistics are torch buffers, saved in the model zip and not trained),
given to SB3 as ``policy_kwargs={"features_extractor_class": StandardisedExtractor,
"features_extractor_kwargs": {"mean": ..., "std": ...}}``; SB3 then loads, runs and
fine-tunes the policy as any other.

:class:`EgoGoalExtractor` adds, after those features, the goal and the car's velocity in
the car's own frame (:func:`ego_goal_features`), computed inside the network from the
goal-conditioned keys.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, CombinedExtractor

#: A standard deviation below this is treated as this (constant inputs pass unscaled).
MIN_STD = 1e-6


class StandardisedExtractor(CombinedExtractor):
    """``(obs[key] - mean[key]) / std[key]`` for every key, then ``CombinedExtractor``.

    Args:
        observation_space: the Dict observation space.
        mean: per key, the mean of each input (same shape as the key's Box).
        std: per key, the standard deviation (floored at :data:`MIN_STD`).
    """

    def __init__(self, observation_space: spaces.Dict, mean: Mapping[str, Sequence[float]],
                 std: Mapping[str, Sequence[float]]) -> None:
        super().__init__(observation_space)
        if set(mean) != set(observation_space.spaces) or set(std) != set(mean):
            raise ValueError(f"standardisation keys {sorted(mean)} / {sorted(std)} do not "
                             f"match the observation keys {sorted(observation_space.spaces)}")
        self._keys = list(observation_space.spaces)
        for key in self._keys:
            shape = observation_space.spaces[key].shape
            m = torch.as_tensor(np.asarray(mean[key], dtype=np.float32).reshape(shape))
            s = torch.as_tensor(np.maximum(np.asarray(std[key], dtype=np.float32), MIN_STD)
                                .reshape(shape))
            self.register_buffer(f"mean_{key}", m)
            self.register_buffer(f"std_{key}", s)

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        scaled = {key: (observations[key] - getattr(self, f"mean_{key}"))
                  / getattr(self, f"std_{key}") for key in self._keys}
        return super().forward(scaled)


def statistics(observations: Mapping[str, np.ndarray]) -> dict[str, dict[str, list]]:
    """``{"mean": {key: [...]}, "std": {key: [...]}}`` of (N, ...) arrays per key."""
    return {
        "mean": {k: np.mean(v, axis=0).astype(float).tolist() for k, v in observations.items()},
        "std": {k: np.std(v, axis=0).astype(float).tolist() for k, v in observations.items()},
    }


#: What :func:`ego_goal_features` computes, in order (lengths in 10 m, speeds in 5 m/s).
EGO_GOAL_FEATURES = ("goal_ahead", "goal_left", "goal_cos", "goal_sin", "speed_ahead",
                     "speed_left", "goal_distance")
#: The observation scales of ``[x, y, vx, vy, cos_h, sin_h]`` in both env families.
DEFAULT_SCALES = (100.0, 100.0, 5.0, 5.0, 1.0, 1.0)


def ego_goal_features(observation: torch.Tensor, desired_goal: torch.Tensor,
                      scales: torch.Tensor) -> torch.Tensor:
    """The goal and the car's velocity in the car's frame, from the goal-conditioned
    observation (batched ``(B, 6)`` tensors ``[x, y, vx, vy, cos_h, sin_h]`` divided by
    ``scales``): :data:`EGO_GOAL_FEATURES`, ``(B, 7)``.

    Positions are in units of 10 m and speeds of 5 m/s; the goal's heading relative to the
    car is given by its cosine and sine.
    """
    o, g = observation * scales, desired_goal * scales
    c, s = o[:, 4], o[:, 5]
    dx, dy = g[:, 0] - o[:, 0], g[:, 1] - o[:, 1]
    ahead, left = c * dx + s * dy, -s * dx + c * dy
    gc, gs = g[:, 4], g[:, 5]
    v_ahead, v_left = o[:, 2] * c + o[:, 3] * s, -o[:, 2] * s + o[:, 3] * c
    distance = torch.sqrt(dx * dx + dy * dy)
    return torch.stack([ahead / 10.0, left / 10.0, gc * c + gs * s, gs * c - gc * s,
                        v_ahead / 5.0, v_left / 5.0, distance / 10.0], dim=1)


class EgoGoalExtractor(BaseFeaturesExtractor):
    """:class:`StandardisedExtractor`'s features followed by :func:`ego_goal_features`.

    The goal-conditioned keys stay as they are in the observation, so SB3's HER still
    relabels ``desired_goal`` and the ego features follow the relabelled goal (they are
    computed inside the network). A car's action depends on where the goal is *relative
    to the car*; in the world frame an MLP would have to learn that rotation from data.

    Args:
        observation_space: a Dict space with ``observation`` and ``desired_goal`` keys.
        mean, std: per key, as for :class:`StandardisedExtractor`.
        scales: the divisors of ``[x, y, vx, vy, cos_h, sin_h]`` in the observation.
    """

    def __init__(self, observation_space: spaces.Dict, mean: Mapping[str, Sequence[float]],
                 std: Mapping[str, Sequence[float]],
                 scales: Sequence[float] = DEFAULT_SCALES) -> None:
        standardised = StandardisedExtractor(observation_space, mean, std)
        super().__init__(observation_space,
                         standardised.features_dim + len(EGO_GOAL_FEATURES))
        missing = {"observation", "desired_goal"} - set(observation_space.spaces)
        if missing:
            raise ValueError(f"EgoGoalExtractor needs the keys {sorted(missing)}")
        if len(scales) != 6:
            raise ValueError(f"scales must hold 6 numbers, got {list(scales)}")
        self.standardised = standardised
        self.register_buffer("scales", torch.as_tensor(np.asarray(scales, dtype=np.float32)))

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        ego = ego_goal_features(observations["observation"], observations["desired_goal"],
                                self.scales)
        return torch.cat([self.standardised(observations), ego], dim=1)
