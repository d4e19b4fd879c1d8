"""Making the parking envs by id: park_env's ``ParkEnv/...`` and highway-env's."""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import highway_env  # noqa: F401  (registers parking-v0 and friends)
from highway_env.envs.common.abstract import AbstractEnv

import park_env  # noqa: F401  (registers the ParkEnv/... ids)
from park_env.checks import unknown_names
from park_env.envs.parking import ParkingEnv


class EnvIdError(ValueError):
    """An env id that Gymnasium cannot make (the message names it)."""


class EnvConfigError(EnvIdError):
    """A config key the env does not take: the message names it, the closest valid key
    and every valid one. An :class:`EnvIdError`, so every command reports it as one."""


def _make_keywords() -> tuple[str, ...]:
    """The keywords ``gymnasium.make`` takes itself (``max_episode_steps``, ...)."""
    return tuple(p.name for p in inspect.signature(gym.make).parameters.values()
                 if p.kind is inspect.Parameter.KEYWORD_ONLY
                 or (p.kind is inspect.Parameter.POSITIONAL_OR_KEYWORD and p.name != "id"))


def _check_park_env_config(env_id: str, config: Mapping[str, Any]) -> None:
    valid = dict.fromkeys((*ParkingEnv.keywords(), *_make_keywords()))
    message = unknown_names(config, valid, "config key")
    if message:
        raise EnvConfigError(f"{env_id}: {message}")


def _check_highway_config(env_id: str, env: gym.Env, config: Mapping[str, Any]) -> None:
    unwrapped = env.unwrapped
    if not isinstance(unwrapped, AbstractEnv):
        return
    message = unknown_names(config, type(unwrapped).default_config(), "config key")
    if message:
        raise EnvConfigError(f"{env_id}: {message}")


def check_env_config(env_id: str, config: Mapping[str, Any] | None) -> None:
    """Refuse an unknown ``env_id`` or a key of ``config`` the env does not take.

    park_env ids are checked against :meth:`ParkingEnv.keywords` and ``gym.make``'s own
    keywords without making the env; highway-env ids against the env's
    ``default_config()`` (the env is made and closed).

    Raises:
        EnvIdError: the id is not registered.
        EnvConfigError: an unknown config key (with the closest valid one).
    """
    if env_id.startswith("ParkEnv/"):
        if env_id not in gym.registry:
            make_env(env_id)  # raises EnvIdError naming the id
        _check_park_env_config(env_id, dict(config or {}))
    else:
        make_env(env_id, config).close()


def make_env(env_id: str, config: dict[str, Any] | None = None, **kwargs: Any) -> gym.Env:
    """``gymnasium.make`` for park_env ids (config as keywords) and highway-env ids
    (``config=``).

    Raises:
        EnvIdError: the id is not registered (or Gymnasium refuses it otherwise).
        EnvConfigError: a key of ``config`` the env does not take (highway-env would
            ignore it without a word).
    """
    config = dict(config or {})
    if env_id.startswith("ParkEnv/"):
        if env_id in gym.registry:
            _check_park_env_config(env_id, config)
        make_kwargs = {**config, **kwargs}
    else:
        make_kwargs = {"config": config, **kwargs} if config else dict(kwargs)
    try:
        env = gym.make(env_id, **make_kwargs)
    except gym.error.Error as error:
        raise EnvIdError(f"cannot make env {env_id!r}: {error}") from error
    if config and not env_id.startswith("ParkEnv/"):
        try:
            _check_highway_config(env_id, env, config)
        except EnvConfigError:
            env.close()
            raise
    return env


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
