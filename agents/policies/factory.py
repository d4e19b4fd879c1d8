"""A policy by name: ``"expert"`` (the planner-based expert) or a learned model's path."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym

from agents.common.provenance import read_run_record
from agents.expert.policy import ExpertPolicy, ExpertSettings
from agents.expert.tracking import TrackerSettings
from agents.policies.contract import ParkingPolicy
from agents.policies.ensemble import is_ensemble, load_ensemble
from agents.policies.sb3 import load_policy, resolve_policy_path
from agents.policies.symmetric import symmetrised
from planner import PlannerSettings

#: The name :func:`make_policy` gives the planner-based expert.
EXPERT = "expert"


def model_path(path: str | Path) -> Path:
    """What :func:`make_policy` loads for a learned policy at ``path``: an ensemble folder
    as it is, else the model zip (the file, or ``model.zip`` / ``policy.zip`` in a folder).

    Raises:
        FileNotFoundError: nothing to load there (the message names the path).
    """
    return Path(path) if is_ensemble(path) else resolve_policy_path(path)


def make_policy(name: str | Path, env: gym.Env, planner: dict[str, Any] | None = None,
                tracker: dict[str, Any] | None = None,
                expert: dict[str, Any] | None = None,
                symmetrise: bool | None = None) -> ParkingPolicy:
    """``"expert"`` (its settings as plain dicts), or the path of a model zip or run folder
    written by ``agents.train_rl`` / ``agents.train_bc`` / ``agents.dagger`` (loaded with
    SB3, the ``rl`` extra), or an ensemble folder (:mod:`agents.policies.ensemble`).
    ``symmetrise``: the learned policy acts on the four images of each observation in
    ``parking-v0``'s lot (:mod:`agents.policies.symmetric`); ``None``: as the ``run.json``
    beside the model says (``"symmetrise"``; no record: not).

    Raises:
        FileNotFoundError / agents.policies.sb3.PolicyLoadError: the model cannot be loaded.
    """
    if str(name) != EXPERT:
        if is_ensemble(name):
            return load_ensemble(name, env, symmetrise)
        policy = load_policy(name, env)
        if symmetrise is None:
            symmetrise = bool(read_run_record(policy.path).get("symmetrise", False))
        return symmetrised(policy, env) if symmetrise else policy
    if symmetrise:
        raise ValueError("only a learned policy can be symmetrised, not the expert")
    return ExpertPolicy(
        env,
        planner_settings=PlannerSettings(**(planner or {})),
        tracker_settings=TrackerSettings(**(tracker or {})),
        settings=ExpertSettings(**(expert or {})),
    )
