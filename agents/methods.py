"""The parking methods the benchmark compares, each a policy made for an env.

* ``scvx_linear`` — the SCvx expert (:class:`~agents.expert.ExpertPolicy`) planning from
  the paper's straight-line initialisation.
* ``scvx_rs`` — the same expert with the Reeds–Shepp warm start (the default).
* ``rs_blind`` — the Reeds–Shepp path tracked without obstacle avoidance: the same
  planner, tracker and fallbacks, but every plan is made on the scene with its obstacles
  and bounds removed (:class:`ObstacleBlindPlanner`); obstacle-free SCvx from the
  Reeds–Shepp warm start reproduces the Reeds–Shepp optimum within 1 % (the planner
  bench's ``free_rs`` suite). It shows what the obstacle constraints are for.
* ``sb3`` — the SB3 (SAC / TQC + HER) baseline written by :mod:`agents.train_rl`.
* ``bc`` — behaviour cloning from the expert's data, written by :mod:`agents.train_bc`.

Learned methods load a model zip (or a run folder holding one); their ``run.json``
says how many env steps of training they used.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import gymnasium as gym

from park_env.scenario import Scenario
from planner import Planner, PlannerSettings
from planner.plan import Plan

#: Method names in table order.
METHODS = ("scvx_linear", "scvx_rs", "rs_blind", "sb3", "bc")
LABELS = {
    "scvx_linear": "SCvx expert, straight-line init",
    "scvx_rs": "SCvx expert, Reeds–Shepp init",
    "rs_blind": "Reeds–Shepp path, obstacles ignored",
    "sb3": "SB3 baseline (HER)",
    "bc": "Behaviour cloning",
}
LEARNED = ("sb3", "bc")


class ObstacleBlindPlanner(Planner):
    """A :class:`~planner.Planner` that plans every scene as if it were empty.

    Obstacles and bounds are dropped and the Reeds–Shepp warm start is used, so the
    plan is the shortest Reeds–Shepp manoeuvre made drivable (speed, steering limits).
    """

    def plan(self, scenario: Scenario, settings: PlannerSettings | None = None) -> Plan:
        """Plan ``scenario`` without its obstacles and bounds (see the class doc)."""
        empty = replace(scenario, obstacles=(), bounds=None)
        return super().plan(empty, (settings or self.settings).with_(init="rs"))


@dataclass(frozen=True)
class TrainingRecord:
    """What a learned method's ``run.json`` says about its training.

    Attributes:
        env_steps: env steps of interaction during training (0 for BC).
        expert_episodes: expert episodes it learned from (0 for RL).
        trained_on: env id it was trained on.
        wall_time_s: training wall time (s).
    """

    env_steps: int
    expert_episodes: int
    trained_on: str
    wall_time_s: float


def training_record(path: str | Path) -> TrainingRecord:
    """Read the ``run.json`` beside a model zip (or in a run folder) of a learned method.

    Raises:
        FileNotFoundError: no run.json there (the message names the path).
    """
    p = Path(path)
    run = (p if p.is_dir() else p.parent) / "run.json"
    if not run.is_file():
        raise FileNotFoundError(f"no run.json beside the model {p}")
    info = json.loads(run.read_text())
    if "train_episodes" in info:  # agents.train_bc
        return TrainingRecord(0, int(info["train_episodes"]), str(info.get("env") or ""),
                              float(info.get("wall_time_s") or 0.0))
    return TrainingRecord(int(info.get("steps_done") or info.get("steps") or 0), 0,
                          str(info.get("env") or ""), float(info.get("wall_time_s") or 0.0))


def make_method_policy(method: str, env: gym.Env, model: str | Path | None = None) -> Any:
    """A policy of ``method`` for ``env`` (``model``: the zip or run folder of a learned one).

    Raises:
        ValueError: unknown method, or a learned method without ``model``.
        FileNotFoundError / agents.bc_policy.PolicyLoadError: the model cannot be loaded.
    """
    from agents.evaluate import make_policy
    from agents.expert import ExpertPolicy

    if method == "scvx_linear":
        return make_policy("expert", env, planner={"init": "linear"})
    if method == "scvx_rs":
        return make_policy("expert", env, planner={"init": "rs"})
    if method == "rs_blind":
        settings = PlannerSettings(init="rs")
        return ExpertPolicy(env, settings, planner=ObstacleBlindPlanner(settings))
    if method in LEARNED:
        if model is None:
            raise ValueError(f"method {method!r} needs a model path")
        return make_policy(str(model), env)
    raise ValueError(f"unknown method {method!r}; choose from {', '.join(METHODS)}")
