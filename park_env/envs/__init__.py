"""Gymnasium environments of park_env and their registration.

Importing this package (``import park_env`` does) registers the ids in :data:`ENV_IDS`
with Gymnasium::

    import gymnasium as gym
    import park_env  # noqa: F401  (registers the ids)

    env = gym.make("ParkEnv/Bay-v0", render_mode="rgb_array")
    env = gym.make("ParkEnv/Scenario-v0", scenario="my_case.json")

Every id uses :class:`park_env.envs.parking.ParkingEnv`; keyword arguments of
``gym.make`` go to its constructor. The time limit (:data:`MAX_EPISODE_STEPS` actions)
is applied by Gymnasium's ``TimeLimit`` wrapper, so ``gym.make(id, max_episode_steps=n)``
changes it and ``env.spec.max_episode_steps`` reports it.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import gymnasium

from park_env.envs.parking import ParkingEnv, ParkingEnvConfig

#: Default time limit of the registered ids (actions; 60 s at 5 Hz).
MAX_EPISODE_STEPS = 300

_ENTRY_POINT = "park_env.envs.parking:ParkingEnv"

#: Registered id -> scene name (``None``: the caller passes ``scenario=``).
SCENE_OF_ID: Mapping[str, str | None] = MappingProxyType({
    "ParkEnv/PaperReverse-v0": "paper_reverse",
    "ParkEnv/PaperParallel-v0": "paper_parallel",
    "ParkEnv/Bay-v0": "bay",
    "ParkEnv/Parallel-v0": "parallel",
    "ParkEnv/HighwayLot-v0": "highway_lot",
    "ParkEnv/HighwayLotParked-v0": "highway_lot_parked",
    "ParkEnv/Lot-v0": "lot",
    "ParkEnv/Scenario-v0": None,
})

#: All ids registered by park_env.
ENV_IDS: tuple[str, ...] = tuple(SCENE_OF_ID)


def register_envs() -> None:
    """Register every id of :data:`ENV_IDS` with Gymnasium (idempotent)."""
    for env_id, scene in SCENE_OF_ID.items():
        if env_id in gymnasium.registry:
            continue
        # The env's own limit is switched off: TimeLimit applies the registered one.
        kwargs: dict[str, Any] = {"max_episode_steps": None}
        if scene is not None:
            kwargs["scene"] = scene
        gymnasium.register(
            id=env_id,
            entry_point=_ENTRY_POINT,
            max_episode_steps=MAX_EPISODE_STEPS,
            kwargs=kwargs,
        )


register_envs()

__all__ = ["ENV_IDS", "MAX_EPISODE_STEPS", "SCENE_OF_ID", "ParkingEnv", "ParkingEnvConfig",
           "register_envs"]
