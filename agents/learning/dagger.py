"""DAgger: the learner drives, the expert labels every state it visits, the labels of all
rounds are aggregated and the learner is trained again (Ross, Gordon & Bagnell, 2011).

    python -m agents dagger --env parking-v0 --config '{"vehicles_count": 10}' \\
        --rounds 6 --episodes 100 --out out/dagger/parking_cars
    python -m agents dagger --env parking-v0 --config '{"vehicles_count": 10}' \\
        --rounds 8 --episodes 100 --out out/dagger/parking_cars     # resume: two more rounds
    python -m agents dagger --env ParkEnv/Bay-v0 --beta-decay 1 --rounds 1 --episodes 500 \\
        --out out/bc_lidar/bay          # the expert drives every step: behaviour cloning

Round ``i`` = 0, 1, ...:

1. **Rollouts.** Episode ``k`` of round ``i`` is ``env.reset(seed=S + i * E + k)``
   (``S`` = ``--seed``, ``E`` = ``--episodes``), run until the env ends it or for
   ``--max-steps`` steps. At every state the expert gives its action
   (:class:`~agents.expert.labeller.ExpertLabeller`: it tracks its plan while the car
   stays in the plan's tube and replans from the state when it leaves it). The action
   executed is the expert's with probability ``beta_i`` and the learner's (the policy
   trained after round ``i - 1``) otherwise, a coin per step from a NumPy generator
   seeded by ``(S, i, k)``. ``beta_i = p ** i`` (:class:`BetaSchedule`, ``p`` =
   ``--beta-decay``, imitation's ``ExponentialBetaSchedule``): round 0 is the expert
   alone; ``p = 0`` lets the learner drive alone from round 1 (then round ``i + 1``'s
   rollouts measure policy ``i`` on seeds it has never seen); ``p = 1`` lets the expert
   drive always, which is behaviour cloning on the labeller's episodes. With
   ``--expert-noise σ`` the expert's executed action gets Gaussian noise of σ (in the
   normalised action's units, clipped to the action space; a generator seeded by
   ``(S, i, k, 1)``) while its label stays clean: the car is pushed off the plan and the
   labels show the expert bringing it back (DART, Laskey et al., 2017), at the cost of
   no extra labels. With ``--recoveries K`` a learner-driven episode that crashes at step
   ``c`` is followed by the expert's takeovers: for ``j = 0 .. K - 1`` the episode is
   replayed from its seed with its executed actions up to step ``c - j``, and from that
   state the expert drives to the end (no noise, no coin). A takeover that does not crash
   is kept as an episode of its own after the crashed one, holding the labels from the
   takeover state on (metadata ``takeover_step``, ``crash_step``): the states after a
   rescue, which a crash otherwise keeps the learner from ever showing the expert.
2. **Labels.** The round's episodes are kept in seed order until ``--label-budget``
   labels in all rounds are reached (takeovers count; the episode that crosses it is cut
   there, marked truncated); the round's rollouts stop there (the expert labels no state
   that the budget would leave out) and no round starts once the budget is spent.
3. **Dataset.** The kept episodes are a Minari dataset (written by
   :func:`agents.learning.collect.write_dataset`) in ``OUT/round_II/`` (a Minari datasets
   root; id :data:`~agents.learning.labels.DATASET_ID`, the label store of
   :mod:`agents.learning.labels`). Its ``actions`` are the expert's labels, what the
   learner is trained on; ``infos`` hold per step ``executed_action`` (the action the
   env was stepped with), ``learner_acted``, ``label_source`` (an index into
   :data:`~agents.expert.labeller.LABEL_SOURCES`; -1 at the reset entry, which has no
   label), ``label_speed`` (the car's speed at the labelled state, m/s; 0 at the reset
   entry), ``is_success`` and ``crashed``; the episode metadata the seed, ``beta`` and
   the episode's outcome.
4. **Training.** A fresh policy is fitted to the labels of rounds ``0..i``
   (:func:`agents.learning.train_bc.fit_policy`, the network and loss of behaviour
   cloning; ``--epochs`` etc.; the network also gets the goal and velocity in the car's
   frame, :class:`~agents.policies.standardise.EgoGoalExtractor`, unless
   ``--no-ego-goal``): ``OUT/round_II/policy.zip``, ``bc_loss.csv`` and
   ``round.json`` (the round's numbers). With ``--eval-episodes N`` the new policy is
   evaluated on ``N`` seeded episodes from ``--eval-seed`` (:mod:`agents.evaluation`)
   and ``OUT/curve.csv`` gets a row: labels so far against success and crashes.
   With ``--drop-replans-above V`` the fits leave out the labels of new plans made where
   the car moved faster than V m/s: a plan starts from rest, so those labels brake hard
   where the held plan's labels of like states drive on, and the learner would be
   taught both; ``--keep-near-replans F`` keeps those made where the lidar's shortest
   beam read at most F of its range, the braking next to an obstacle (in ``parking-v0``
   this made the fits worse; README). With ``--mirror-labels`` (``parking-v0`` only)
   each fit also takes the three mirror images of every label in the lot's symmetries
   (:mod:`agents.learning.symmetry`): four times the data from the same expert labels.
   With ``--symmetrise`` (``parking-v0`` only) the learner acts on the four images of
   each observation and takes their middle action
   (:class:`agents.policies.symmetric.SymmetrisedPolicy`): in the rollouts, the
   validation and as the returned policy (``run.json``'s ``"symmetrise"``).

At the end ``OUT/policy.zip`` is the last round's policy (``--select last``, the
``imitation`` package's convention) or, with ``--select best``, the round's policy that did
best on the validation episodes (Ross et al.'s Algorithm 3.1 returns the best policy on
validation): the most successes in ``--eval-episodes`` episodes from ``--eval-seed``, then
the fewest crashes, then the later round (:func:`best_round`); a finished round without
that evaluation is evaluated first. ``OUT/run.json`` describes the run and names that
round (``agents.evaluate --policy OUT`` and the benchmark read it, including the
observation option, :mod:`agents.common.observations`).

**Resume.** Run the same command again (``--rounds`` may be raised, and
``--label-budget``): rounds whose ``round.json`` says ``finished`` are kept, a round
interrupted before its dataset was written runs again, one interrupted while training
trains again. Every other setting must equal the one in ``OUT/dagger.json``.

**Refitting.** ``--refit-from DIR`` fits each round of this run on the round datasets of
the finished DAgger run in ``DIR`` (rounds ``0..i`` for round ``i``, its rollouts' numbers
copied into ``round.json``) instead of rolling out: the same labels, fitted with this
run's settings (another network or head, another ``--drop-replans-above``), with no
expert and no env, so a change to the fit is measured on exactly the labels it was
compared with. Later rounds' data still come from ``DIR``'s learners, not this run's. A
refit may observe the parked ``--neighbours`` that ``DIR``'s labels were stored without:
they are computed from each episode's scene, rebuilt from its seed, and the car's stored
pose (:func:`~agents.learning.labels.derived_neighbours`), the numbers the observation
shows online.

**Another driver.** ``--driver PATH`` lets a policy of the user's drive the learner's steps
of the rounds that this invocation rolls out, in place of the previous round's fit: for
instance the vote of several fits of the same labels (``python -m agents ensemble``), so
that the new labels are of the states where *that* policy goes (it acts symmetrised or not
as its own ``run.json`` says). Each round records the policy that drove it
(``round.json``'s ``learner``). Resuming with another driver, or none, changes only the
rounds still to roll out.

**Determinism.** An episode depends only on its seed, the round's ``beta`` and the
policy that drives the learner's steps (the previous round's fit, or ``--driver``);
plans depend only on the scene and the settings (the planner keeps no state between
calls); the fit is seeded. So the same command gives the same datasets and policies
whatever the number of ``--workers`` (processes; one env, expert and learner each), on
the same machine and torch build (unless a planning call hits the planner's
``time_budget_s`` safety net, whose firing the plan's status reports).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import math
import shutil
import sys
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from agents.common import cli
from agents.common.envs import EnvIdError, check_env_config
from agents.common.extras import MissingExtraError, require
from agents.common.observations import OBSERVATIONS, Observation, is_park_env
from agents.common.processes import results_as_completed
from agents.common.provenance import (
    csv_text,
    git_commit,
    machine_info,
    package_versions,
    write_json,
    write_text_atomic,
)
from agents.expert.labeller import LABEL_SOURCES, ExpertLabeller, LabelSettings
from agents.expert.policy import ExpertSettings
from agents.expert.tracking import TrackerSettings
from agents.learning.flags import (
    GEAR_HEAD_HELP,
    IMITATION_FLAGS,
    START_HEADS_HELP,
    TRAINING_FLAGS,
)
from agents.learning.labels import (
    DATASET_ID,
    LabelStoreError,
    aggregate,
    dataset_path,
    keep_within_budget,
    round_dir,
    seed_order_prefix,
)
from agents.learning.symmetry import SYMMETRIC_ENV, lot_images
from agents.learning.train_bc import FitSettings, fit_policy
from agents.policies.sb3 import ALGOS, PolicyLoadError
from park_env.checks import check_count, check_non_negative, check_optional_count
from planner import PlannerSettings

log = logging.getLogger(__name__)

#: Columns of ``curve.csv``.
CURVE_COLUMNS = ("round", "labels", "episodes", "eval_episodes", "success_rate",
                 "crash_rate", "mean_policy_ms_per_step")
#: Settings that may differ when a run is resumed.
RESUMABLE = ("rounds", "label_budget", "workers", "progress", "eval_episodes", "eval_seed",
             "select", "driver")
#: Which round's policy a run returns (see the module doc).
SELECTIONS = ("last", "best")


class DaggerError(RuntimeError):
    """DAgger cannot run or continue (a worker failed, or ``out`` holds another run)."""


@dataclass(frozen=True)
class BetaSchedule:
    """``beta_i = decay ** i``: the probability that the expert's action is executed at a
    step of round ``i`` (``beta_0 = 1``: round 0 is the expert's).

    Attributes:
        decay: in [0, 1]; 0: the learner drives alone from round 1, 1: the expert always.
    """

    decay: float = 0.5

    def __post_init__(self) -> None:
        if not (isinstance(self.decay, int | float) and 0.0 <= self.decay <= 1.0):
            raise ValueError(f"beta decay must be in [0, 1], got {self.decay!r}")

    def __call__(self, round_index: int) -> float:
        if round_index < 0:
            raise ValueError(f"round index must be >= 0, got {round_index}")
        return 1.0 if round_index == 0 else float(self.decay) ** round_index


@dataclass(frozen=True)
class DaggerSettings:
    """A DAgger run (see the module doc).

    Attributes:
        env_id: a park_env id (``ParkEnv/...``) or a highway-env id (``parking-v0``).
        out: the run folder.
        config: env config (park_env: ``gym.make`` keywords; highway-env: ``config=``).
        observation: what the learner observes (:class:`Observation`).
        rounds: rounds in all (a resumed run may raise it).
        episodes: episodes per round.
        seed: seed of round 0's first episode (see the module doc).
        beta: the mixing schedule.
        label_budget: most expert labels (states) over all rounds.
        max_steps: most steps per episode (``None``: the env's own limit).
        planner, tracker, expert: the expert's settings (fields of
            :class:`planner.PlannerSettings`, :class:`TrackerSettings`,
            :class:`ExpertSettings` that differ from the defaults).
        label: when the labeller replans (:class:`LabelSettings`).
        expert_noise: σ of the Gaussian noise added to the expert's executed actions
            (normalised action units; 0: none), not to its labels (see the module doc).
        recoveries: after a learner-driven episode crashes, the expert takes over at
            each of the last ``recoveries`` states before the crash (0: never; see the
            module doc).
        drop_replans_above: leave out of every fit the labels made by a new plan at a
            state where the car moved faster than this (m/s; ``None``: keep every label;
            see the module doc).
        keep_near_replans: with ``drop_replans_above``, keep those labels where the
            lidar's shortest beam read at most this fraction of its range (``None``: drop
            them all; see the module doc).
        mirror_labels: fit on every label and its three images in the lot's mirror
            symmetries (:func:`agents.learning.symmetry.lot_images`; ``parking-v0``
            only): the labels counted against the budget stay the expert's.
        symmetrise: the learner acts on the four images of each observation in the lot
            (:class:`agents.policies.symmetric.SymmetrisedPolicy`; ``parking-v0``
            only): in the rollouts, in the validation and as the returned policy
            (``run.json`` says so, and :func:`agents.policies.factory.make_policy` reads it).
        fit: how each round's policy is fitted (:class:`FitSettings`).
        refit_from: the folder of another DAgger run whose round datasets each round
            fits instead of rolling out its own (``None``: roll out): the same labels
            fitted another way (the module doc's "Refitting").
        driver: the policy (a model zip or run folder, :func:`make_policy`'s ``name``)
            that drives the learner's steps of the rounds rolled out now, in place of the
            previous round's fit (``None``: that fit; the module doc's "Another driver").
        eval_episodes: episodes each round's policy is evaluated on (0: none).
        eval_seed: seed of the first evaluation episode (keep it apart from the
            rollouts' seeds and from any test seeds).
        select: ``"last"``: the run returns the last round's policy; ``"best"``: the
            round's policy that did best on the evaluation episodes (needs
            ``eval_episodes``; :func:`best_round`).
        workers: rollout processes (1: this process).
        progress: progress bars on stderr.
    """

    env_id: str
    out: Path
    config: Mapping[str, Any] = field(default_factory=dict)
    observation: Observation = field(default_factory=lambda: Observation("lidar"))
    rounds: int = 5
    episodes: int = 100
    seed: int = 0
    beta: BetaSchedule = field(default_factory=BetaSchedule)
    label_budget: int = 50_000
    max_steps: int | None = 200
    planner: Mapping[str, Any] = field(default_factory=dict)
    tracker: Mapping[str, Any] = field(default_factory=dict)
    expert: Mapping[str, Any] = field(default_factory=dict)
    label: LabelSettings = field(default_factory=LabelSettings)
    expert_noise: float = 0.0
    recoveries: int = 0
    drop_replans_above: float | None = None
    keep_near_replans: float | None = None
    mirror_labels: bool = False
    symmetrise: bool = False
    fit: FitSettings = field(default_factory=lambda: FitSettings(ego_goal=True, threads=1))
    refit_from: Path | None = None
    driver: Path | None = None
    eval_episodes: int = 0
    eval_seed: int = 1_000_000
    select: str = "last"
    workers: int = 1
    progress: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", Path(self.out).absolute())  # Minari needs it absolute
        if self.refit_from is not None:
            object.__setattr__(self, "refit_from", Path(self.refit_from).absolute())
            if self.refit_from == self.out:
                raise ValueError("refit_from must be another run's folder than out")
        if self.driver is not None:
            if self.refit_from is not None:
                raise ValueError("driver drives rollouts, and refit_from rolls none out: "
                                 "give one of them")
            object.__setattr__(self, "driver", Path(self.driver).absolute())
            if not self.driver.exists():
                raise ValueError(f"driver {self.driver} does not exist")
        for name in ("config", "planner", "tracker", "expert"):
            object.__setattr__(self, name, dict(getattr(self, name) or {}))
        check_count(self, ("rounds", "episodes", "label_budget", "workers"))
        check_optional_count(self, ("max_steps",))
        check_count(self, ("eval_episodes", "recoveries"), minimum=0)
        if self.recoveries and self.refit_from is not None:
            raise ValueError("recoveries are rolled out, and refit_from rolls none out: "
                             "give one of them")
        check_non_negative(self, ("expert_noise",))
        for name in ("mirror_labels", "symmetrise"):
            if getattr(self, name) and self.env_id != SYMMETRIC_ENV:
                raise ValueError(f"{name} needs {SYMMETRIC_ENV}'s symmetric lot, not "
                                 f"{self.env_id!r}")
        if self.select not in SELECTIONS:
            raise ValueError(f"select must be one of {SELECTIONS}, got {self.select!r}")
        if self.select == "best" and self.eval_episodes == 0:
            raise ValueError("select='best' compares the rounds on validation episodes: "
                             "set eval_episodes (--eval-episodes) above 0")
        if self.drop_replans_above is not None:
            check_non_negative(self, ("drop_replans_above",))
        if self.keep_near_replans is not None:
            if self.drop_replans_above is None:
                raise ValueError("keep_near_replans keeps some of the replans that "
                                 "drop_replans_above drops: set drop_replans_above too")
            if not 0.0 <= self.keep_near_replans <= 1.0:
                raise ValueError("keep_near_replans is a fraction of the beam range, in "
                                 f"[0, 1]; got {self.keep_near_replans!r}")
        PlannerSettings(**self.planner)  # bad fields fail here, before any worker starts
        TrackerSettings(**self.tracker)
        ExpertSettings(**self.expert)

    def round_seeds(self, round_index: int) -> range:
        """Seeds of round ``round_index``'s episodes, in dataset order."""
        first = self.seed + round_index * self.episodes
        return range(first, first + self.episodes)

    def record(self) -> dict[str, Any]:
        """The settings as JSON (what ``dagger.json`` and the datasets' metadata hold)."""
        record = asdict(self)
        record["out"] = str(self.out)
        return json.loads(json.dumps(record, default=str))


# ---------------------------------------------------------------------------- rollouts
@dataclass(frozen=True)
class EpisodeTask:
    """One episode to roll out: its round, position in the round, seed, ``beta`` and
    the learner's policy zip (``None``: none yet, the expert drives)."""

    round_index: int
    index: int
    seed: int
    beta: float
    learner: str | None


@dataclass(frozen=True)
class LabelledEpisode:
    """One rolled-out episode.

    Attributes:
        record: the episode as :class:`agents.learning.collect.EpisodeRecord` (actions
            = the expert's labels; see the module doc for the infos).
        planning_time_s: wall time the expert spent planning (s), takeovers included.
        learner_time_s: wall time of the learner's calls (s).
        recoveries: the expert's takeovers of the episode's crash that did not crash
            (``--recoveries``), as records of the same kind, latest takeover first.
    """

    record: Any
    planning_time_s: float
    learner_time_s: float
    recoveries: tuple[Any, ...] = ()

    @property
    def outcome(self) -> dict[str, Any]:
        return self.record.outcome

    @property
    def records(self) -> tuple[Any, ...]:
        """The episode's record and then its takeovers', in dataset order."""
        return (self.record, *self.recoveries)

    @property
    def steps(self) -> int:
        """Labels of the episode and its takeovers."""
        return sum(r.steps for r in self.records)


def is_takeover(record: Any) -> bool:
    """Whether ``record`` is an expert's takeover of a crash (``--recoveries``), not a
    rollout."""
    return "takeover_step" in record.outcome


class RolloutWorker:
    """One env (with the learner's observation), one labeller and the current learner."""

    def __init__(self, settings: DaggerSettings) -> None:
        self.settings = settings
        self.env = settings.observation.make_env(settings.env_id, settings.config)
        self.env.reset(seed=settings.seed)  # highway-env builds its road on reset
        self.labeller = ExpertLabeller(
            self.env, PlannerSettings(**settings.planner), TrackerSettings(**settings.tracker),
            ExpertSettings(**settings.expert), settings.label)
        self._learner_path: str | None = None
        self._learner: Any = None

    def learner(self, path: str | None) -> Any:
        """The learner's policy loaded from ``path`` (kept until another path comes)."""
        if path is None:
            return None
        if path != self._learner_path:
            from agents.policies.factory import make_policy

            # a driver acts as its own run.json says; a round's fit as the settings say
            symmetrise = None if self.settings.driver is not None else self.settings.symmetrise
            self._learner = make_policy(path, self.env, symmetrise=symmetrise)
            self._learner_path = path
        return self._learner

    def run(self, task: EpisodeTask) -> LabelledEpisode:
        """Roll out ``task``, and the expert's takeovers of its crash (see the module doc)."""
        env = self.env
        t0 = time.perf_counter()
        env.action_space.seed(task.seed)
        obs, info = env.reset(seed=task.seed)
        record, planning, learner_time = self._drive(
            task, obs, info, self.learner(task.learner), steps_before=0, learner_arrived=False,
            expert_noise=self.settings.expert_noise, t0=t0)
        recoveries: list[Any] = []
        crashes = np.asarray(record.infos["crashed"])[1:]
        if self.settings.recoveries and crashes.any() and record.outcome["learner_steps"]:
            crash_step = int(np.argmax(crashes))
            for back in range(min(self.settings.recoveries, crash_step + 1)):
                takeover, spent = self._take_over(task, record, crash_step - back, crash_step)
                planning += spent
                if not takeover.outcome["crashed"]:
                    recoveries.append(takeover)
        return LabelledEpisode(record, planning, learner_time, tuple(recoveries))

    def _take_over(self, task: EpisodeTask, episode: Any, step: int,
                   crash_step: int) -> tuple[Any, float]:
        """``episode`` (the record of ``task``) replayed with its executed actions up to
        step ``step``, and from there driven by the expert to its end: the record of the
        labels from the takeover on, and the expert's planning time (s)."""
        t0 = time.perf_counter()
        self.env.action_space.seed(task.seed)
        obs, info = self.env.reset(seed=task.seed)
        for action in np.asarray(episode.infos["executed_action"])[1:step + 1]:
            obs, _, _, _, info = self.env.step(action)
        arrived = bool(episode.infos["learner_acted"][step])
        record, planning, _ = self._drive(task, obs, info, None, steps_before=step,
                                          learner_arrived=arrived, expert_noise=0.0, t0=t0)
        record.outcome.update(takeover_step=step, crash_step=crash_step)
        return record, planning

    def _drive(self, task: EpisodeTask, obs: Any, info: Mapping[str, Any], learner: Any,
               steps_before: int, learner_arrived: bool, expert_noise: float,
               t0: float) -> tuple[Any, float, float]:
        """Label every state from ``obs`` on while the expert (its actions with
        ``expert_noise``), or the learner with probability ``1 - beta``, drives to the
        episode's end; ``steps_before`` steps were taken before ``obs``, the last by the
        learner if ``learner_arrived`` (the labeller is told so). Returns the record,
        the expert's planning time and the learner's time (s)."""
        from agents.learning.collect import EpisodeRecord, stack_observations

        env, labeller = self.env, self.labeller
        labeller.reset()
        coin = np.random.default_rng([self.settings.seed, task.round_index, task.index])
        noise = np.random.default_rng([self.settings.seed, task.round_index, task.index, 1])
        low, high = env.action_space.low, env.action_space.high
        limit = self.settings.max_steps
        observations = [obs]
        labels: list[np.ndarray] = []
        executed: list[np.ndarray] = [np.zeros(env.action_space.shape, np.float32)]
        learner_acted = [learner_arrived]
        sources = [-1]
        speeds = [0.0]
        rewards: list[float] = []
        terminations: list[bool] = []
        truncations: list[bool] = []
        successes = [bool(info.get("is_success", False))]
        crashes = [bool(info.get("crashed", False))]
        planning = learner_time = 0.0
        while True:
            label = labeller.label(obs, learner_drove=learner_acted[-1])
            planning += label.planning_time_s
            expert_acts = learner is None or coin.random() < task.beta
            if expert_acts:
                action = label.action
                if expert_noise > 0.0:
                    action = np.clip(action + noise.normal(0.0, expert_noise,
                                                           action.shape), low, high
                                     ).astype(np.float32)
            else:
                t_call = time.perf_counter()
                action = np.asarray(learner(obs), dtype=np.float32).reshape(label.action.shape)
                learner_time += time.perf_counter() - t_call
            obs, reward, terminated, truncated, info = env.step(action)
            truncated = bool(truncated) or (
                limit is not None and steps_before + len(labels) + 1 >= limit)
            observations.append(obs)
            labels.append(label.action)
            executed.append(np.asarray(action, dtype=np.float32))
            learner_acted.append(not expert_acts)
            sources.append(LABEL_SOURCES.index(label.source))
            speeds.append(label.speed)
            rewards.append(float(reward))
            terminations.append(bool(terminated))
            truncations.append(truncated)
            successes.append(bool(info.get("is_success", False)))
            crashes.append(bool(info.get("crashed", False)))
            if terminated or truncated:
                break
        crashed = any(crashes)
        counts = {name: sources.count(k) for k, name in enumerate(LABEL_SOURCES)}
        outcome: dict[str, Any] = {
            "seed": task.seed, "round": task.round_index, "beta": task.beta,
            "steps": len(labels), "success": any(successes) and not crashed,
            "crashed": crashed, "learner_steps": int(sum(learner_acted[1:])), **counts,
        }
        record = EpisodeRecord(
            index=task.index, seed=task.seed, observations=stack_observations(observations),
            actions=np.stack(labels), rewards=np.asarray(rewards, dtype=np.float64),
            terminations=np.asarray(terminations), truncations=np.asarray(truncations),
            infos={"executed_action": np.stack(executed),
                   "learner_acted": np.asarray(learner_acted),
                   "label_source": np.asarray(sources, dtype=np.int8),
                   "label_speed": np.asarray(speeds, dtype=np.float32),
                   "is_success": np.asarray(successes), "crashed": np.asarray(crashes)},
            outcome=outcome, wall_s=time.perf_counter() - t0)
        return record, planning, learner_time

    def close(self) -> None:
        self.env.close()


_PROCESS_WORKER: RolloutWorker | None = None


def _init_process(settings: DaggerSettings) -> None:
    """Worker-process setup: one torch thread, then the worker."""
    global _PROCESS_WORKER
    import torch

    torch.set_num_threads(1)
    _PROCESS_WORKER = RolloutWorker(settings)


def _run_in_process(task: EpisodeTask) -> LabelledEpisode:
    assert _PROCESS_WORKER is not None, "worker process not initialised"
    return _PROCESS_WORKER.run(task)


def run_episodes(settings: DaggerSettings, tasks: Sequence[EpisodeTask]
                 ) -> Iterator[LabelledEpisode]:
    """The episodes of ``tasks``, as they finish (here or in ``settings.workers``
    spawned processes)."""
    workers = min(settings.workers, len(tasks))
    if workers <= 1:
        worker = RolloutWorker(settings)
        try:
            for task in tasks:
                yield worker.run(task)
        finally:
            worker.close()
        return
    yield from results_as_completed(_run_in_process, tasks, workers, DaggerError,
                                    _init_process, (settings,))


# ---------------------------------------------------------------------------- labels
def write_round_dataset(settings: DaggerSettings, round_index: int,
                        records: Sequence[Any]) -> Path:
    """Write a round's kept episodes as its Minari dataset (see the module doc)."""
    from agents.learning.collect import CollectSettings, minari_root, write_dataset

    seeds = settings.round_seeds(round_index)
    env_config = settings.observation.config(settings.env_id, settings.config)
    collect = CollectSettings(settings.env_id, len(records), seeds.start, env_config,
                              settings.planner, settings.tracker, settings.expert)
    record = {"dagger": settings.record(), "round": round_index,
              "beta": settings.beta(round_index), "observation": settings.observation.record(),
              "seeds": [seeds.start, seeds.stop - 1]}
    takeovers = sum(map(is_takeover, records))
    description = (f"DAgger round {round_index} in {settings.env_id}: "
                   f"{len(records) - takeovers} episodes (seeds {seeds.start}.."
                   f"{seeds.stop - 1}) and {takeovers} expert takeovers of their crashes, "
                   f"beta {settings.beta(round_index):g}; actions are the expert's labels.")
    env = settings.observation.make_env(settings.env_id, settings.config)
    root = round_dir(settings.out, round_index)
    try:
        with minari_root(root):
            return write_dataset(DATASET_ID, records, env, collect, overwrite=True,
                                 description=description, record=record)
    finally:
        env.close()


# ---------------------------------------------------------------------------- rounds
@dataclass(frozen=True)
class RoundResult:
    """What a round did (rates over its rollouts, which the round's ``beta`` mixes)."""

    round_index: int
    beta: float
    episodes: int
    labels: int
    labels_total: int
    success_rate: float
    crash_rate: float
    learner_fraction: float
    sources: dict[str, int]
    planning_time_s: float
    learner_ms_per_step: float
    rollout_wall_s: float
    train_wall_s: float
    final_loss: float
    eval: dict[str, Any] | None
    learner: str | None = None
    recoveries: int = 0
    recovery_labels: int = 0


def _check_out(settings: DaggerSettings) -> None:
    """Refuse an ``out`` that holds a run with other settings; record ours otherwise."""
    path = settings.out / "dagger.json"
    mine = settings.record()
    if path.is_file():
        theirs = _with_defaults(json.loads(path.read_text()).get("settings", {}),
                                DaggerSettings(settings.env_id, settings.out).record())
        differ = sorted(k for k in set(mine) | set(theirs)
                        if k not in RESUMABLE and k != "out" and mine.get(k) != theirs.get(k))
        if differ:
            raise DaggerError(
                f"{settings.out} holds a DAgger run with other settings ({', '.join(differ)}"
                f"); resume it with the same settings or choose another --out")
    settings.out.mkdir(parents=True, exist_ok=True)
    write_json(path, {"settings": mine, "updated": datetime.now(UTC).isoformat(timespec="seconds")})


def _with_defaults(recorded: Any, defaults: Any) -> Any:
    """``recorded`` settings with those it lacks (added since it was written) at their
    defaults, so that a run made before a setting existed can be resumed."""
    if not (isinstance(recorded, dict) and isinstance(defaults, dict)):
        return recorded
    return {**defaults, **{k: _with_defaults(v, defaults.get(k)) for k, v in recorded.items()}}


def _finished(out: Path, round_index: int) -> dict[str, Any] | None:
    path = round_dir(out, round_index) / "round.json"
    if not path.is_file():
        return None
    info = json.loads(path.read_text())
    return info if info.get("status") == "finished" else None


def run_round(settings: DaggerSettings, round_index: int, labels_before: int,
              learner: Path | None) -> RoundResult:
    """Roll out, label, write and train round ``round_index`` (see the module doc)."""
    folder = round_dir(settings.out, round_index)
    folder.mkdir(parents=True, exist_ok=True)
    beta = settings.beta(round_index)
    partial = folder / "rollouts.json"
    t0 = time.perf_counter()
    labelled = settings.refit_from or settings.out  # where the round datasets are
    if settings.refit_from is not None:
        info = _source_round(settings.refit_from, round_index)
        beta = info["beta"]
        log.info("round %d: fitting the labels of %s", round_index, settings.refit_from)
    elif dataset_path(settings.out, round_index).is_dir() and partial.is_file():
        info = json.loads(partial.read_text())  # rolled out before an interruption
        log.info("round %d: dataset already written, training only", round_index)
    else:
        info = _roll_out(settings, round_index, beta, labels_before, learner)
        write_json(partial, info)
    rollout_wall = info.get("rollout_wall_s", time.perf_counter() - t0)

    scenes = None
    if settings.observation.neighbours and settings.refit_from is not None:
        scenes = settings.observation.make_env(settings.env_id, settings.config)
    try:
        observations, labels, first = aggregate(labelled, round_index + 1,
                                                settings.drop_replans_above, scenes,
                                                settings.keep_near_replans)
        observation_space = (first.observation_space if scenes is None
                             else scenes.observation_space)
    finally:
        if scenes is not None:
            scenes.close()
    if settings.mirror_labels:
        observations, labels = lot_images(observations, labels)
    log.info("round %d: fitting on %d labels", round_index, len(labels))
    fitted = fit_policy(observation_space, first.action_space, observations, labels,
                        {}, np.zeros((0,) + labels.shape[1:], np.float32), settings.fit,
                        folder / "bc_loss.csv", settings.progress,
                        desc=f"round {round_index} fit",
                        scales=settings.config.get("observation_scales"))
    policy = folder / "policy.zip"
    fitted.model.save(policy)
    evaluation = None
    if settings.eval_episodes > 0:
        evaluation = evaluate_policy(settings, policy)
        write_json(folder / "eval.json", evaluation)
    result = RoundResult(
        round_index=round_index, beta=beta, episodes=info["episodes"], labels=info["labels"],
        labels_total=labels_before + info["labels"], success_rate=info["success_rate"],
        crash_rate=info["crash_rate"], learner_fraction=info["learner_fraction"],
        sources=info["sources"], planning_time_s=info["planning_time_s"],
        learner_ms_per_step=info["learner_ms_per_step"], rollout_wall_s=rollout_wall,
        train_wall_s=fitted.wall_time_s, final_loss=fitted.train_losses[-1],
        eval=_eval_summary(evaluation), learner=info.get("learner"),
        recoveries=info.get("recoveries", 0), recovery_labels=info.get("recovery_labels", 0))
    write_json(folder / "round.json", {"status": "finished", **asdict(result),
                                       "fit_transitions": int(len(labels)),
                                       "finished": datetime.now(UTC).isoformat(timespec="seconds")})
    partial.unlink(missing_ok=True)
    return result


def _source_round(source: Path, round_index: int) -> dict[str, Any]:
    """The rollout numbers of round ``round_index`` of the finished run in ``source``.

    Raises:
        DaggerError: ``source`` has no finished round ``round_index`` with a dataset.
    """
    info = _finished(source, round_index)
    if info is None or not dataset_path(source, round_index).is_dir():
        raise DaggerError(f"{source} has no finished round {round_index} to refit")
    return info


def _roll_out(settings: DaggerSettings, round_index: int, beta: float, labels_before: int,
              learner: Path | None) -> dict[str, Any]:
    seeds = settings.round_seeds(round_index)
    tasks = [EpisodeTask(round_index, k, seed, beta, str(learner) if learner else None)
             for k, seed in enumerate(seeds)]
    left = settings.label_budget - labels_before
    done: dict[int, LabelledEpisode] = {}
    bar = tqdm(total=len(tasks), desc=f"round {round_index} (beta {beta:.3g})", unit="ep",
               disable=not settings.progress, file=sys.stderr)
    t0 = time.perf_counter()
    stream = run_episodes(settings, tasks)
    try:
        for episode in stream:
            done[episode.record.index] = episode
            bar.update(1)
            outs = [e.outcome for e in done.values()]
            n = len(outs)
            bar.set_postfix(labels=sum(e.steps for e in done.values()),
                            success=f"{sum(o['success'] for o in outs) / n:.0%}",
                            crash=f"{sum(o['crashed'] for o in outs) / n:.0%}",
                            replans=sum(o["replanned"] for o in outs))
            if sum(e.steps for e in seed_order_prefix(done)) >= left:
                break  # the budget is in hand: every later episode would be cut away
    finally:
        bar.close()
        with contextlib.suppress(Exception):
            stream.close()
    wall = time.perf_counter() - t0
    ordered = seed_order_prefix(done)
    kept = keep_within_budget([r for e in ordered for r in e.records], left)
    if not kept:
        raise DaggerError(f"round {round_index}: the label budget is spent")
    shutil.rmtree(dataset_path(settings.out, round_index), ignore_errors=True)
    write_round_dataset(settings, round_index, kept)
    takeovers = [r for r in kept if is_takeover(r)]
    rollouts = [r.outcome for r in kept if not is_takeover(r)]
    ordered = ordered[:len(rollouts)]  # the episodes some of whose labels are kept
    steps = sum(r.steps for r in kept)
    learner_steps = sum(o["learner_steps"] for o in rollouts)
    learner_time = sum(e.learner_time_s for e in ordered)
    return {
        "episodes": len(rollouts), "episodes_run": len(done), "labels": steps,
        "recoveries": len(takeovers), "recovery_labels": sum(r.steps for r in takeovers),
        "success_rate": sum(o["success"] for o in rollouts) / len(rollouts),
        "crash_rate": sum(o["crashed"] for o in rollouts) / len(rollouts),
        "learner_fraction": learner_steps / max(steps, 1),
        "sources": {s: int(sum(r.outcome[s] for r in kept)) for s in LABEL_SOURCES},
        "planning_time_s": sum(e.planning_time_s for e in ordered),
        "learner_ms_per_step": 1e3 * learner_time / learner_steps if learner_steps else math.nan,
        "rollout_wall_s": wall, "learner": str(learner) if learner else None,
    }


def evaluate_policy(settings: DaggerSettings, policy: Path) -> dict[str, Any]:
    """``agents.evaluate`` of ``policy`` on ``settings.eval_episodes`` episodes (its report
    without the per-episode rows' bulk)."""
    from agents.evaluation.evaluate import evaluate

    return evaluate(settings.env_id, settings.eval_episodes, settings.eval_seed,
                    dict(settings.config), str(policy), stop_at_success=True,
                    progress=settings.progress, observation=settings.observation,
                    symmetrise=settings.symmetrise)


def _eval_summary(report: Mapping[str, Any] | None) -> dict[str, Any] | None:
    if report is None:
        return None
    return {"episodes": report["episodes"], "seed": report["seed"],
            "symmetrised": report["symmetrised"],
            "success_rate": report["success_rate"], "crash_rate": report["crash_rate"],
            "policy_ms_per_step": report["policy_ms_per_step"]}


def _curve_row(result: RoundResult) -> list[Any]:
    ev = result.eval or {}
    return [result.round_index, result.labels_total, result.episodes, ev.get("episodes", 0),
            ev.get("success_rate", ""), ev.get("crash_rate", ""),
            ev.get("policy_ms_per_step", "")]


def _write_curve(path: Path, results: Sequence[RoundResult]) -> None:
    """``curve.csv``: a row per round of ``results``, the file replaced all at once."""
    write_text_atomic(path, csv_text([CURVE_COLUMNS, *map(_curve_row, results)]))


# ---------------------------------------------------------------------------- the run
@dataclass(frozen=True)
class DaggerResult:
    """What :func:`dagger` produced: the rounds (finished earlier ones included), the final
    policy zip, ``run.json`` and the round whose policy that is."""

    rounds: tuple[RoundResult, ...]
    policy_path: Path
    run_json: Path
    selected_round: int


def dagger(settings: DaggerSettings, command: str | None = None) -> DaggerResult:
    """Run (or resume) DAgger; see the module doc.

    Raises:
        DaggerError: ``out`` holds a run with other settings, or a worker failed.
        EnvIdError: an unknown env id or config key (before any episode runs).
        ValueError: an observation option that clashes with the config.
        MissingExtraError: the ``rl`` or ``data`` extra is not installed.
    """
    require("agents.dagger", "torch", "stable_baselines3", "minari",
            *(("sb3_contrib",) if settings.fit.algo == "tqc" else ()))
    check_env_config(settings.env_id,
                     settings.observation.config(settings.env_id, settings.config))
    _check_out(settings)
    out = settings.out
    results: list[RoundResult] = []
    labels = 0
    learner: Path | None = None
    t0 = time.perf_counter()
    for i in range(settings.rounds):
        earlier = _finished(out, i)
        if earlier is not None:
            result = _round_from_json(earlier)
        else:
            if labels >= settings.label_budget:
                log.info("label budget of %d spent after %d rounds", settings.label_budget, i)
                break
            result = run_round(settings, i, labels, learner)
            _write_curve(out / "curve.csv", [*results, result])
        results.append(result)
        labels = result.labels_total
        learner = settings.driver or round_dir(out, i) / "policy.zip"
    if not results:
        raise DaggerError("no round was run")
    chosen = results[-1]
    if settings.select == "best":
        results = [_validated(settings, r) for r in results]
        chosen = best_round(results)
        log.info("round %d did best on the validation episodes", chosen.round_index)
        # rounds validated only now (finished before --select best) get their numbers
        _write_curve(out / "curve.csv", results)
    final = out / "policy.zip"
    shutil.copyfile(round_dir(out, chosen.round_index) / "policy.zip", final)
    run_json = out / "run.json"
    write_json(run_json, {
        "command": command or cli.command_line("agents.dagger", None), "status": "finished",
        "method": "dagger", "env": settings.env_id, "config": dict(settings.config),
        "observation": settings.observation.record(), "symmetrise": settings.symmetrise,
        "rounds": len(results),
        "train_episodes": sum(r.episodes for r in results), "labels": labels,
        "steps": labels, "beta": [r.beta for r in results],
        "select": settings.select, "selected_round": chosen.round_index,
        "settings": settings.record(), "round_results": [asdict(r) for r in results],
        "wall_time_s": sum(r.rollout_wall_s + r.train_wall_s for r in results),
        "this_invocation_wall_s": time.perf_counter() - t0,
        "finished": datetime.now(UTC).isoformat(timespec="seconds"),
        "versions": package_versions(), "git": git_commit(), "machine": machine_info(),
        "files": {"policy": "policy.zip", "rounds": [round_dir(out, r.round_index).name
                                                     for r in results]},
    })
    return DaggerResult(tuple(results), final, run_json, chosen.round_index)


def _validated(settings: DaggerSettings, result: RoundResult) -> RoundResult:
    """``result`` with its policy's evaluation on the settings' validation episodes,
    made now (and recorded in the round's ``eval.json`` and ``round.json``) if the
    round was not evaluated on exactly those, symmetrised as the settings say.

    Raises:
        DaggerError: the round's policy is not in its folder.
    """
    ev = result.eval
    if ev is not None and (ev["episodes"], ev["seed"], ev.get("symmetrised", False)) == (
            settings.eval_episodes, settings.eval_seed, settings.symmetrise):
        return result
    folder = round_dir(settings.out, result.round_index)
    if not (folder / "policy.zip").is_file():
        raise DaggerError(f"round {result.round_index} has no policy.zip in {folder} to "
                          "validate (--select best evaluates every round's policy)")
    report = evaluate_policy(settings, folder / "policy.zip")
    summary = _eval_summary(report)
    write_json(folder / "eval.json", report)
    info = json.loads((folder / "round.json").read_text())
    write_json(folder / "round.json", {**info, "eval": summary})
    return replace(result, eval=summary)


def best_round(results: Sequence[RoundResult]) -> RoundResult:
    """The round whose policy did best on its evaluation: the highest success rate, then
    the lowest crash rate, then the later round (more labels behind it).

    Raises:
        ValueError: a round has no evaluation.
    """
    missing = [r.round_index for r in results if r.eval is None]
    if missing:
        raise ValueError(f"rounds {missing} have no evaluation to compare")
    return max(results, key=lambda r: (r.eval["success_rate"], -r.eval["crash_rate"],
                                       r.round_index))


def _round_from_json(info: Mapping[str, Any]) -> RoundResult:
    names = {f for f in RoundResult.__dataclass_fields__}
    return RoundResult(**{k: v for k, v in info.items() if k in names})


def format_results(result: DaggerResult) -> str:
    """One line per round for the terminal."""
    lines = []
    for r in result.rounds:
        ev = r.eval
        evaluation = (f"; eval {ev['success_rate']:.1%} success, {ev['crash_rate']:.1%} "
                      f"crashes on {ev['episodes']}" if ev else "")
        takeovers = (f"{r.recoveries} takeovers ({r.recovery_labels} labels), "
                     if r.recoveries else "")
        lines.append(
            f"round {r.round_index}: beta {r.beta:.3g}, {r.episodes} episodes, {r.labels} "
            f"labels ({r.labels_total} in all; replanned {r.sources.get('replanned', 0)}, "
            f"no plan {r.sources.get('no_plan', 0)}), rollouts {r.success_rate:.1%} success "
            f"{r.crash_rate:.1%} crashes ({r.learner_fraction:.0%} learner steps), "
            f"{takeovers}{r.rollout_wall_s:.0f} s + fit {r.train_wall_s:.0f} s{evaluation}")
    lines.append(f"wrote {result.policy_path} (round {result.selected_round}'s policy) and "
                 f"{result.run_json}")
    return "\n".join(lines)


#: Options that set a field of each round's :class:`~agents.learning.train_bc.FitSettings`
#: (``--fit-seed`` is its own option: ``--seed`` seeds the rollouts).
FIT_FLAGS = (
    *TRAINING_FLAGS,
    *IMITATION_FLAGS,
    cli.FieldFlag("--epochs", "epochs", int, "passes over the aggregated labels per round"),
    cli.FieldFlag("--gradient-steps", "gradient_steps", int,
                  "minibatches per round's fit instead of --epochs (rounded up to whole "
                  "epochs; None: --epochs)"),
    cli.FieldFlag("--algo", "algo", str, "SB3 class of the policy", choices=ALGOS),
)


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface (see the module doc)."""
    d = DaggerSettings(env_id="", out=Path("."))
    f, lab = d.fit, d.label
    p = cli.command_parser("agents.dagger", __doc__)
    p.add_argument("--env", required=True, default=argparse.SUPPRESS,
                   help="env id, e.g. parking-v0 or ParkEnv/Bay-v0")
    p.add_argument("--out", type=Path, required=True, default=argparse.SUPPRESS,
                   help="run folder (a round folder per round)")
    p.add_argument("--observation", choices=OBSERVATIONS, default=d.observation.name,
                   help="what the learner observes (agents.common.observations)")
    p.add_argument("--beams", type=int, default=d.observation.beams,
                   help="beams of the lidar observation")
    p.add_argument("--lidar-range", type=float,
                   help="range of the lidar beams (m; None: park_env's 4 car lengths, "
                        f"highway-env's {d.observation.highway_range_m:g} m)")
    p.add_argument("--neighbours", type=int, default=d.observation.neighbours, metavar="K",
                   help="highway-env: the lidar observation also holds the K nearest parked "
                        "cars in the car's frame (agents.common.observations; a refit "
                        "computes them for labels stored without, from each episode's seed)")
    p.add_argument("--rounds", type=cli.positive_int, default=d.rounds, help="rounds in all")
    p.add_argument("--episodes", type=cli.positive_int, default=d.episodes,
                   help="episodes per round")
    p.add_argument("--seed", type=int, default=d.seed,
                   help="episode k of round i uses seed S + i * EPISODES + k")
    p.add_argument("--beta-decay", type=float, default=d.beta.decay,
                   help="beta_i = P ** i (0: the learner alone from round 1; 1: the expert "
                        "always, i.e. behaviour cloning)")
    p.add_argument("--label-budget", type=cli.positive_int, default=d.label_budget,
                   help="most expert labels over all rounds")
    p.add_argument("--max-steps", type=int, default=d.max_steps,
                   help="most steps per episode (0: the env's own limit)")
    cli.add_settings_flags(p)
    p.add_argument("--expert-noise", type=float, default=d.expert_noise,
                   help="σ of Gaussian noise on the expert's executed actions (normalised "
                        "units), not on its labels (DART; 0: none)")
    p.add_argument("--recoveries", type=int, default=d.recoveries, metavar="K",
                   help="after a learner-driven episode crashes, the expert takes over at "
                        "each of the last K states before the crash and its drives that "
                        "do not crash are labelled too (0: none)")
    p.add_argument("--tube", type=float, default=lab.tube_m,
                   help="lateral distance from the expert's plan (m) beyond which it replans")
    p.add_argument("--tube-deg", type=float, default=math.degrees(lab.tube_rad),
                   help="heading error (deg) beyond which it replans")
    p.add_argument("--rest-speed", type=float, default=lab.rest_speed,
                   help="the expert replans from every state where the learner's step left "
                        "the car at most this fast (m/s), inside the tube too (None: never)")
    p.add_argument("--keep-gear-speed", type=float, default=lab.keep_gear_speed, metavar="V",
                   help="label a car moving faster than V m/s with plans that begin in the "
                        "gear it moves in, also where it moves against the held plan's gear "
                        "(None: plans of either gear)")
    p.add_argument("--drop-replans-above", type=float, default=d.drop_replans_above,
                   metavar="V",
                   help="leave out of every fit the labels of new plans made where the car "
                        "moved faster than V m/s (None: keep all)")
    p.add_argument("--keep-near-replans", type=float, default=d.keep_near_replans,
                   metavar="F",
                   help="with --drop-replans-above: keep the moving replans made where the "
                        "lidar's shortest beam read at most F of its range (0.13: 4 m in "
                        "parking-v0), the braking next to an obstacle (None: drop all)")
    cli.add_field_flags(p, FIT_FLAGS, FitSettings)
    p.set_defaults(threads=f.threads)  # DAgger's own default: one core per process
    p.add_argument("--fit-seed", type=int, default=f.seed, help="seed of each round's fit")
    p.add_argument("--no-ego-goal", action="store_true",
                   help="feed the network the observation only (without it: also the goal "
                        "and velocity in the car's frame, computed in the network)")
    p.add_argument("--gear-head", action="store_true", help=GEAR_HEAD_HELP)
    p.add_argument("--start-heads", action="store_true", help=START_HEADS_HELP)
    p.add_argument("--mirror-labels", action="store_true",
                   help="fit on every label and its three mirror images in parking-v0's "
                        "symmetric lot (agents.learning.symmetry)")
    p.add_argument("--symmetrise", action="store_true",
                   help="the learner acts on the four images of each observation in "
                        "parking-v0's symmetric lot and takes their middle action, in the "
                        "rollouts, the validation and as the returned policy "
                        "(agents.policies.symmetric)")
    p.add_argument("--refit-from", type=Path, metavar="DIR",
                   help="fit each round on the round datasets of the DAgger run in DIR "
                        "instead of rolling out (the same labels, fitted with these "
                        "settings)")
    p.add_argument("--driver", type=Path, metavar="PATH",
                   help="a policy (model zip, run or ensemble folder) that drives the "
                        "learner's steps of the rounds rolled out now, in place of the "
                        "previous round's fit; it acts symmetrised as its run.json says")
    p.add_argument("--eval-episodes", type=int, default=d.eval_episodes,
                   help="episodes each round's policy is evaluated on (0: none)")
    p.add_argument("--eval-seed", type=int, default=d.eval_seed,
                   help="seed of the first evaluation episode")
    p.add_argument("--select", choices=SELECTIONS, default=d.select,
                   help="the policy the run returns: the last round's, or the round's that "
                        "did best on the --eval-episodes validation episodes (Ross et al.)")
    p.add_argument("--workers", type=cli.positive_int, default=d.workers,
                   help="rollout processes (1: this process)")
    cli.add_logging_flags(p)
    return p


def lidar_observation(env_id: str, name: str, beams: int, range_m: float | None,
                      neighbours: int = 0) -> Observation:
    """The observation option ``name`` with ``beams`` beams of ``range_m`` (m; ``None``:
    the option's default) for ``env_id``'s family, and ``neighbours`` parked cars."""
    family_range = "park_env_range_m" if is_park_env(env_id) else "highway_range_m"
    ranges = {} if range_m is None else {family_range: range_m}
    return Observation(name, beams=beams, neighbours=neighbours, **ranges)


def settings_from_args(args: argparse.Namespace) -> DaggerSettings:
    """:class:`DaggerSettings` from parsed arguments (ValueError on a bad value)."""
    return DaggerSettings(
        env_id=args.env, out=args.out, config=cli.json_object(args.config, "config"),
        observation=lidar_observation(args.env, args.observation, args.beams,
                                      args.lidar_range, args.neighbours),
        rounds=args.rounds,
        episodes=args.episodes, seed=args.seed, beta=BetaSchedule(args.beta_decay),
        label_budget=args.label_budget, max_steps=args.max_steps or None,
        planner=cli.json_object(args.planner, "planner"),
        tracker=cli.json_object(args.tracker, "tracker"),
        expert=cli.json_object(args.expert, "expert"),
        label=LabelSettings(tube_m=args.tube, tube_rad=math.radians(args.tube_deg),
                            rest_speed=args.rest_speed,
                            keep_gear_speed=args.keep_gear_speed),
        expert_noise=args.expert_noise, recoveries=args.recoveries,
        drop_replans_above=args.drop_replans_above, keep_near_replans=args.keep_near_replans,
        mirror_labels=args.mirror_labels, symmetrise=args.symmetrise,
        fit=FitSettings(seed=args.fit_seed, ego_goal=not args.no_ego_goal,
                        gear_head=args.gear_head, start_heads=args.start_heads,
                        **cli.field_values(args, FIT_FLAGS, FitSettings)),
        refit_from=args.refit_from, driver=args.driver,
        eval_episodes=args.eval_episodes, eval_seed=args.eval_seed, select=args.select,
        workers=args.workers,
        progress=not args.quiet)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = cli.parse_command_line(parser, argv)
    try:
        settings = settings_from_args(args)
    except (TypeError, ValueError) as error:
        parser.error(str(error))
    if settings.fit.threads is not None:
        import torch

        torch.set_num_threads(settings.fit.threads)
    try:
        result = dagger(settings, cli.command_line("agents.dagger", argv))
    except (MissingExtraError, EnvIdError, PolicyLoadError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except (DaggerError, LabelStoreError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted: finished rounds are kept; run the same command to resume",
              file=sys.stderr)
        return 130
    print(format_results(result))
    return 0
