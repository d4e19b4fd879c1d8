"""Making the parking envs by id: park_env's ``ParkEnv/...`` and highway-env's."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import highway_env  # noqa: F401  (registers parking-v0 and friends)

import park_env  # noqa: F401  (registers the ParkEnv/... ids)


class EnvIdError(ValueError):
    """An env id that Gymnasium cannot make (the message names it)."""


def make_env(env_id: str, config: dict[str, Any] | None = None, **kwargs: Any) -> gym.Env:
    """``gymnasium.make`` for park_env ids (config as keywords) and highway-env ids
    (``config=``).

    Raises:
        EnvIdError: the id is not registered (or Gymnasium refuses it otherwise).
    """
    config = dict(config or {})
    if env_id.startswith("ParkEnv/"):
        make_kwargs = {**config, **kwargs}
    else:
        make_kwargs = {"config": config, **kwargs} if config else dict(kwargs)
    try:
        return gym.make(env_id, **make_kwargs)
    except gym.error.Error as error:
        raise EnvIdError(f"cannot make env {env_id!r}: {error}") from error


def rollout_config(env_id: str, config: dict[str, Any] | None,
                   stop_at_success: bool) -> dict[str, Any]:
    """The config to make ``env_id`` with for :func:`~agents.evaluation.rollout.run_episode`.

    A rollout that does not stop at the env's success drives on past the loose success
    to measure the strict test. A park_env episode terminates there by default and
    park_env refuses ``step()`` after termination, so for park_env ids (unless
    ``config`` sets ``success_termination``) this adds ``success_termination="none"``:
    only the ``terminated`` flag at success changes, not the car, rewards or ``info``.
    Other ids, and ``stop_at_success``, get ``config`` unchanged (highway-env keeps
    simulating after its success termination).
    """
    config = dict(config or {})
    if not stop_at_success and env_id.startswith("ParkEnv/"):
        config.setdefault("success_termination", "none")
    return config
