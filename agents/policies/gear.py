"""A two-mode actor for imitation: the gear is a decision, not an average.

Where the expert's manoeuvre from a state at rest may start forward or in reverse (the
two sides of a cusp, or two plans of almost equal length), a deterministic policy fitted
by mean squared error averages the two labels: it accelerates neither way and stalls.
:class:`GearActor` is SB3's SAC actor with a second action head and a classifier: the
classifier picks the gear (forward or reverse) and that gear's head gives the action, so
each head only ever sees labels of one gear.

The gear of a label (:func:`label_gears`) is the direction the expert drives in from that
state: the car's own when it moves (a braking label in forward motion is a forward
label), the sign of the label's acceleration at rest.

:class:`GearSACPolicy` is SAC's policy with this actor, saved and loaded by SB3 as any
other (the model zip names the class, so this module must be importable to load it).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.sac.policies import LOG_STD_MAX, LOG_STD_MIN, Actor, SACPolicy
from torch import nn

from agents.common.observations import GEAR_SPEED


def label_gears(observation: np.ndarray, actions: np.ndarray,
                scales: Sequence[float]) -> np.ndarray:
    """Whether each label drives in reverse (bool, (N,)).

    Args:
        observation: the goal dict's ``observation`` rows, (N, 6) ``[x, y, vx, vy,
            cos_h, sin_h]`` divided by ``scales``.
        actions: the labels, (N, 2) ``[acceleration, steering]``.
        scales: the observation's divisors.

    A car moving at :data:`~agents.common.observations.GEAR_SPEED` (m/s) or faster is in
    the gear it moves in; slower, the label's acceleration decides (none: forward).
    """
    o = np.asarray(observation, dtype=float) * np.asarray(scales, dtype=float)
    speed = o[:, 2] * o[:, 4] + o[:, 3] * o[:, 5]  # along the heading (m/s)
    acceleration = np.asarray(actions, dtype=float)[:, 0]
    return np.where(np.abs(speed) >= GEAR_SPEED, speed < 0.0, acceleration < 0.0)


class GearActor(Actor):
    """SAC's actor with a reverse head and a gear classifier (see the module doc).

    ``mu`` (SAC's own) is the forward head, ``mu_reverse`` the reverse head and
    ``gear_logit`` the log-odds that the car should drive in reverse. The action is
    ``tanh`` of the chosen head's output; the stochastic action samples SAC's squashed
    Gaussian around it (the spread is not fitted by imitation).

    Raises:
        ValueError: with gSDE (``use_sde``), which this head does not support.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if self.use_sde:
            raise ValueError("GearActor does not support gSDE (use_sde)")
        width = self.net_arch[-1] if self.net_arch else self.features_dim
        self.mu_reverse = nn.Linear(width, self.mu.out_features)
        self.gear_logit = nn.Linear(width, 1)

    def heads(self, obs: Any) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(forward, reverse, reverse_logit, latent)``: both heads' pre-``tanh`` actions
        (B, A), the log-odds of reverse (B,) and the last hidden layer (B, W)."""
        latent = self.latent_pi(self.extract_features(obs, self.features_extractor))
        return (self.mu(latent), self.mu_reverse(latent),
                self.gear_logit(latent).squeeze(-1), latent)

    def get_action_dist_params(self, obs: Any
                               ) -> tuple[torch.Tensor, torch.Tensor, dict[str, torch.Tensor]]:
        forward, reverse, logit, latent = self.heads(obs)
        mean = torch.where((logit > 0.0).unsqueeze(-1), reverse, forward)
        log_std = torch.clamp(self.log_std(latent), LOG_STD_MIN, LOG_STD_MAX)
        return mean, log_std, {}


class GearSACPolicy(SACPolicy):
    """SAC's policy whose actor is a :class:`GearActor` (the critics are SAC's)."""

    def make_actor(self, features_extractor: BaseFeaturesExtractor | None = None) -> GearActor:
        if features_extractor is None:
            features_extractor = self.make_features_extractor()
        kwargs = {**self.actor_kwargs, "features_extractor": features_extractor,
                  "features_dim": features_extractor.features_dim}
        return GearActor(**kwargs).to(self.device)
