"""A two-mode actor for imitation: the gear is a decision, not an average.

Where the expert's manoeuvre from a state at rest may start forward or in reverse (the
two sides of a cusp, or two plans of almost equal length), a deterministic policy fitted
by mean squared error averages the two labels: it accelerates neither way and stalls.
:class:`GearActor` is SB3's SAC actor with a second action head and a classifier: the
classifier picks the gear (forward or reverse) and that gear's head gives the action, so
each head only ever sees labels of one gear.

With ``start_heads`` a car at rest (slower than
:data:`~agents.common.observations.GEAR_SPEED`) takes its action from a third and a fourth
head, one per gear, that see only the labels of cars at rest. Without them a gear's head
fits, a few cm/s apart, the labels that brake the car to a stop in that gear and those
that start it from rest in that gear, of opposite signs: their average is no
acceleration, and a learner that stops there stays stopped (the stall of DAgger's
learners at a cusp).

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
from agents.policies.standardise import DEFAULT_SCALES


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
    speed = signed_speed(np.asarray(observation, dtype=float), np.asarray(scales, dtype=float))
    acceleration = np.asarray(actions, dtype=float)[:, 0]
    return np.where(np.abs(speed) >= GEAR_SPEED, speed < 0.0, acceleration < 0.0)


def signed_speed(observation: Any, scales: Any) -> Any:
    """The car's speed along its heading (m/s, (B,)) from the goal dict's ``observation``
    rows ``[x, y, vx, vy, cos_h, sin_h]`` divided by ``scales`` (NumPy arrays or torch
    tensors, both of one kind)."""
    o = observation * scales
    return o[:, 2] * o[:, 4] + o[:, 3] * o[:, 5]


class GearActor(Actor):
    """SAC's actor with a reverse head and a gear classifier (see the module doc).

    ``mu`` (SAC's own) is the forward head, ``mu_reverse`` the reverse head and
    ``gear_logit`` the log-odds that the car should drive in reverse. The action is
    ``tanh`` of the chosen head's output; the stochastic action samples SAC's squashed
    Gaussian around it (the spread is not fitted by imitation).

    Args:
        start_heads: a car at rest takes its action from ``mu_start`` (forward) or
            ``mu_start_reverse`` (see the module doc).
        scales: the observation's divisors of ``[x, y, vx, vy, cos_h, sin_h]``, to read
            the car's speed with ``start_heads``.

    Raises:
        ValueError: with gSDE (``use_sde``), which this head does not support.
    """

    def __init__(self, *args: Any, start_heads: bool = False,
                 scales: Sequence[float] = DEFAULT_SCALES, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if self.use_sde:
            raise ValueError("GearActor does not support gSDE (use_sde)")
        width = self.net_arch[-1] if self.net_arch else self.features_dim
        self.mu_reverse = nn.Linear(width, self.mu.out_features)
        self.gear_logit = nn.Linear(width, 1)
        self.start_heads = start_heads
        if start_heads:
            self.mu_start = nn.Linear(width, self.mu.out_features)
            self.mu_start_reverse = nn.Linear(width, self.mu.out_features)
            self.register_buffer("scales", torch.as_tensor(np.asarray(scales, np.float32)))

    def heads(self, obs: Any) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(forward, reverse, reverse_logit, latent)``: both gears' pre-``tanh`` actions
        (B, A) (with ``start_heads``, a car at rest's from the start heads), the log-odds
        of reverse (B,) and the last hidden layer (B, W)."""
        return self.heads_of(self.extract_features(obs, self.features_extractor), obs)

    def heads_of(self, features: torch.Tensor, obs: Any
                 ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """:meth:`heads` from the features extractor's output ``features`` of ``obs``."""
        latent = self.latent_pi(features)
        forward, reverse = self.mu(latent), self.mu_reverse(latent)
        if self.start_heads:
            at_rest = (signed_speed(obs["observation"], self.scales).abs()
                       < GEAR_SPEED).unsqueeze(-1)
            forward = torch.where(at_rest, self.mu_start(latent), forward)
            reverse = torch.where(at_rest, self.mu_start_reverse(latent), reverse)
        return forward, reverse, self.gear_logit(latent).squeeze(-1), latent

    def mean_of(self, features: torch.Tensor, obs: Any) -> torch.Tensor:
        """The chosen gear's pre-``tanh`` action (B, A) from ``features`` of ``obs``."""
        return self._chosen(*self.heads_of(features, obs)[:3])

    @staticmethod
    def _chosen(forward: torch.Tensor, reverse: torch.Tensor, logit: torch.Tensor
                ) -> torch.Tensor:
        return torch.where((logit > 0.0).unsqueeze(-1), reverse, forward)

    def get_action_dist_params(self, obs: Any
                               ) -> tuple[torch.Tensor, torch.Tensor, dict[str, torch.Tensor]]:
        forward, reverse, logit, latent = self.heads(obs)
        log_std = torch.clamp(self.log_std(latent), LOG_STD_MIN, LOG_STD_MAX)
        return self._chosen(forward, reverse, logit), log_std, {}


class GearSACPolicy(SACPolicy):
    """SAC's policy whose actor is a :class:`GearActor` (the critics are SAC's);
    ``start_heads`` and ``scales`` go to the actor."""

    def __init__(self, *args: Any, start_heads: bool = False,
                 scales: Sequence[float] = DEFAULT_SCALES, **kwargs: Any) -> None:
        # set before SACPolicy's __init__, which builds the actor
        object.__setattr__(self, "_gear_kwargs",
                           {"start_heads": start_heads, "scales": tuple(scales)})
        super().__init__(*args, **kwargs)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), **self._gear_kwargs}

    def make_actor(self, features_extractor: BaseFeaturesExtractor | None = None) -> GearActor:
        if features_extractor is None:
            features_extractor = self.make_features_extractor()
        kwargs = {**self.actor_kwargs, **self._gear_kwargs,
                  "features_extractor": features_extractor,
                  "features_dim": features_extractor.features_dim}
        return GearActor(**kwargs).to(self.device)
