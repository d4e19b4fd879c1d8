"""The parking methods the benchmark compares: one registry entry each (:data:`METHODS`).

* ``scvx_linear`` — the SCvx expert (:class:`~agents.expert.policy.ExpertPolicy`)
  planning from the paper's straight-line initialisation.
* ``scvx_rs`` — the same expert with the Reeds–Shepp warm start (the default).
* ``rs_blind`` — the Reeds–Shepp path tracked without obstacle avoidance: the same
  planner, tracker and fallbacks, but every plan is made on the scene with its obstacles
  and bounds removed (:class:`ObstacleBlindPlanner`); obstacle-free SCvx from the
  Reeds–Shepp warm start reproduces the Reeds–Shepp optimum (the planner bench's
  ``free_rs`` suite). It shows what the obstacle constraints are for.
* ``sb3`` — the SB3 (SAC / TQC + HER) baseline written by :mod:`agents.learning.train_rl`.
* ``bc`` — behaviour cloning from the expert's data, written by
  :mod:`agents.learning.train_bc`.
* ``bc_lidar`` — behaviour cloning with the obstacle-aware ``"lidar"`` observation
  (:mod:`agents.common.observations`) on the expert's labelled episodes
  (:mod:`agents.learning.dagger` with ``beta = 1``: the expert drives every step).
* ``dagger`` — DAgger with the same observation (:mod:`agents.learning.dagger`).
* ``dagger_vote`` — fits of one DAgger run's labels voting by the median action
  (:mod:`agents.policies.ensemble`).
* ``sb3_lidar`` — the SB3 baseline retrained with the same observation, one run per scene
  (:mod:`agents.learning.train_rl` ``--observation lidar``).

Adding a method is adding one :class:`Method` to :data:`METHODS`. Learned methods load a
model zip (or a run folder holding one); their ``run.json`` says how many env steps of
training they used, and each runs with the observation its ``run.json`` names.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import gymnasium as gym

from agents.benchmark.scenes import Scene
from agents.common.provenance import run_record_path
from agents.expert.policy import ExpertPolicy
from agents.policies.contract import ParkingPolicy
from agents.policies.factory import EXPERT, make_policy
from park_env.scenario import Scenario
from planner import Plan, Planner, PlannerSettings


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
class ModelPaths:
    """Where the learned methods' models are.

    Attributes:
        sb3: the SB3 baseline: a model zip or an ``agents.train_rl`` run folder.
        bc: a folder of ``agents.train_bc`` runs, one per scene (:attr:`Scene.bc_folder`).
        bc_lidar: a folder of BC runs with the lidar observation, one per scene
            (:attr:`Scene.learned_folder`).
        dagger: a folder of ``agents.dagger`` runs, one per scene
            (:attr:`Scene.learned_folder`).
        sb3_lidar: a folder of ``agents.train_rl`` runs with the lidar observation, one
            per scene (:attr:`Scene.learned_folder`).
        dagger_vote: a folder of ensembles (``agents ensemble``) of DAgger fits, one per
            scene (:attr:`Scene.learned_folder`).
    """

    sb3: Path
    bc: Path
    bc_lidar: Path | None = None
    dagger: Path | None = None
    sb3_lidar: Path | None = None
    dagger_vote: Path | None = None


#: Makes a method's policy for an env, given the model it runs (``None`` for experts).
PolicyFactory = Callable[[gym.Env, "Path | None"], ParkingPolicy]


@dataclass(frozen=True)
class Method:
    """One benchmark method.

    Attributes:
        name: short name (table rows, ``--methods``).
        label: what the tables and plots call it.
        colour: its matplotlib colour in the plots.
        weight: relative run time, for scheduling (the heaviest tasks start first).
        make_policy: its policy for an env, given the model (every episode depends on its
            seed only).
        model: for a learned method, the model it runs on a scene; ``None`` for experts.
    """

    name: str
    label: str
    colour: str
    weight: int
    make_policy: PolicyFactory
    model: Callable[[Scene, ModelPaths], Path] | None = None

    @property
    def learned(self) -> bool:
        """A learned method: it runs a model and never says it is done."""
        return self.model is not None

    def model_for(self, scene: Scene, paths: ModelPaths) -> Path | None:
        """The model this method runs on ``scene`` (``None`` for the experts)."""
        return self.model(scene, paths) if self.model is not None else None


def _expert(init: str) -> PolicyFactory:
    def make(env: gym.Env, model: Path | None) -> ParkingPolicy:
        return make_policy(EXPERT, env, planner={"init": init})

    return make


def _obstacle_blind(env: gym.Env, model: Path | None) -> ParkingPolicy:
    settings = PlannerSettings(init="rs")
    return ExpertPolicy(env, settings, planner=ObstacleBlindPlanner(settings))


def _learned(env: gym.Env, model: Path | None) -> ParkingPolicy:
    if model is None:
        raise ValueError("a learned method needs a model path")
    return make_policy(model, env)


def _in(folder: Path | None, name: str, scene: Scene) -> Path:
    if folder is None:
        raise FileNotFoundError(f"no folder of {name} runs given")
    return folder / scene.learned_folder


#: Every method, in table order.
METHODS: tuple[Method, ...] = (
    Method("scvx_linear", "SCvx expert, straight-line init", "tab:blue", 3, _expert("linear")),
    Method("scvx_rs", "SCvx expert, Reeds–Shepp init", "tab:green", 2, _expert("rs")),
    Method("rs_blind", "Reeds–Shepp path, obstacles ignored", "tab:orange", 2, _obstacle_blind),
    Method("sb3", "SB3 baseline (HER)", "tab:red", 1, _learned,
           model=lambda scene, paths: paths.sb3),
    Method("bc", "Behaviour cloning", "tab:purple", 1, _learned,
           model=lambda scene, paths: paths.bc / scene.bc_folder),
    Method("bc_lidar", "Behaviour cloning, lidar", "tab:pink", 1, _learned,
           model=lambda scene, paths: _in(paths.bc_lidar, "bc_lidar", scene)),
    Method("dagger", "DAgger, lidar", "tab:brown", 1, _learned,
           model=lambda scene, paths: _in(paths.dagger, "dagger", scene)),
    Method("sb3_lidar", "SB3 baseline (HER), lidar", "tab:olive", 1, _learned,
           model=lambda scene, paths: _in(paths.sb3_lidar, "sb3_lidar", scene)),
    Method("dagger_vote", "DAgger, fits voting, lidar", "tab:cyan", 1, _learned,
           model=lambda scene, paths: _in(paths.dagger_vote, "dagger_vote", scene)),
)
METHOD_BY_NAME = {m.name: m for m in METHODS}
METHOD_NAMES = tuple(METHOD_BY_NAME)


def method(name: str) -> Method:
    """The method called ``name``.

    Raises:
        ValueError: no such method (the message lists them).
    """
    try:
        return METHOD_BY_NAME[name]
    except KeyError:
        raise ValueError(f"unknown method {name!r}; choose from "
                         f"{', '.join(METHOD_NAMES)}") from None


@dataclass(frozen=True)
class TrainingRecord:
    """What a learned method's ``run.json`` says about its training.

    Attributes:
        env_steps: env steps of interaction during training (0 for BC; for DAgger the
            steps its rollouts drove, each one labelled).
        expert_episodes: expert episodes it learned from (0 for RL; for DAgger its
            rollouts' episodes, driven by the learner, the expert or both).
        trained_on: env id it was trained on.
        wall_time_s: training wall time (s).
        expert_labels: states the expert labelled (BC: the transitions; 0 for RL).
    """

    env_steps: int
    expert_episodes: int
    trained_on: str
    wall_time_s: float
    expert_labels: int = 0


def training_record(path: str | Path) -> TrainingRecord:
    """Read the ``run.json`` beside a model zip (or in a run folder) of a learned method.

    Raises:
        FileNotFoundError: no run.json there (the message names the path).
    """
    run = run_record_path(path)
    if not run.is_file():
        raise FileNotFoundError(f"no run.json beside the model {path}")
    info = json.loads(run.read_text())
    env, wall = str(info.get("env") or ""), float(info.get("wall_time_s") or 0.0)
    if info.get("method") == "ensemble":  # agents ensemble: each label source's counts
        own = [training_record(run.parent / info["members"][i])
               for i in info.get("label_members", [])]
        return TrainingRecord(sum(r.env_steps for r in own), sum(r.expert_episodes for r in own),
                              env, wall, sum(r.expert_labels for r in own))
    if info.get("method") == "dagger":  # agents.dagger
        labels = int(info.get("labels") or 0)
        steps = 0 if all(b == 1.0 for b in info.get("beta", [])) else labels
        return TrainingRecord(steps, int(info["train_episodes"]), env, wall, labels)
    if "train_episodes" in info:  # agents.train_bc
        return TrainingRecord(0, int(info["train_episodes"]), env, wall,
                              int(info.get("transitions") or 0))
    return TrainingRecord(int(info.get("steps_done") or info.get("steps") or 0), 0, env, wall)
