"""Observation standardisation inside an SB3 policy, so a saved policy carries it.

The parking observations are scaled by fixed factors (positions / 100 m), so a 10 cm
error is 0.001 at the network's input. Behaviour cloning learns much finer control when
each input is first standardised with the mean and standard deviation of the training
data. :class:`StandardisedExtractor` is SB3's ``CombinedExtractor`` after that fixed
affine map (the statistics are torch buffers, saved in the model zip and not trained),
given to SB3 as ``policy_kwargs={"features_extractor_class": StandardisedExtractor,
"features_extractor_kwargs": {"mean": ..., "std": ...}}``; SB3 then loads, runs and
fine-tunes the policy as any other.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import CombinedExtractor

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
