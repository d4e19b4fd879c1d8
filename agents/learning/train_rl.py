"""Train the RL baseline: SB3 SAC or TQC with hindsight experience replay (HER).

    python -m agents.train_rl --algo tqc --env parking-v0 --steps 100000 --seed 0 \\
        --out out/rl/tqc_parking
    python -m agents.train_rl --algo sac --env parking-v0 --steps 20000 --seed 0 \\
        --net 256,256 --batch 256 --out out/rl/sac_parking
    python -m agents.train_rl --algo sac --env ParkEnv/Bay-v0 \\
        --config '{"max_episode_steps": 200}' --steps 50000 --seed 1 --out out/rl/sac_bay

Envs: highway-env's ``parking-v0`` family (``--config`` is its ``config`` dict) and the
``ParkEnv/...`` ids (``--config`` holds keyword arguments of ``gymnasium.make``), made by
:func:`agents.common.envs.make_env`. Both have Dict observations (``observation``,
``achieved_goal``, ``desired_goal``) and a batched ``compute_reward``, which
``HerReplayBuffer`` relabels with.

Defaults are the ``parking-v0`` entry of rl-baselines3-zoo's ``hyperparams/her.yml``
(TQC + HER), a file the zoo itself marks as no longer used; the zoo's live entry, in
``hyperparams/tqc.yml``, differs (batch 512, gamma 0.98, learning rate 1.5e-3, tau 0.005,
HER strategy ``episode``). The defaults here, unchanged, are: ``MultiInputPolicy``,
``net_arch=[512, 512, 512]``, ``n_critics=2``, ``batch_size=1024``,
``buffer_size=1e6``, ``learning_rate=1e-3``, ``gamma=0.95``, ``tau=0.05``, HER with
``goal_selection_strategy="future"`` and ``n_sampled_goal=4``, ``train_freq=1``,
``gradient_steps=1``, ``ent_coef="auto"``, 1e5 steps; TQC keeps sb3-contrib's
``n_quantiles=25`` and ``top_quantiles_to_drop_per_net=2``. SAC uses the same values.
``learning_starts`` defaults to the episode length + 1 (HER samples only finished
episodes; SB3's 100 fails on 500-step episodes): the length is ``env.spec.max_episode_steps``
or highway-env's ``duration * policy_frequency`` (500 steps for ``parking-v0``). The
buffer is capped at ``--steps`` transitions (it never fills, so learning is unchanged).

Writes into ``--out``:

* ``model.zip`` — the final model (``SAC.load`` / ``TQC.load``;
  :func:`agents.policies.sb3.load_policy`; ``agents.evaluate --policy`` once wired).
* ``eval.csv`` — success, strict-parking and crash rates, mean return and episode length
  of ``--eval-episodes`` deterministic episodes (seeds ``--eval-seed + i``, the same every
  time) at 0 steps, every ``--eval-freq`` env steps and at the end; ``eval.png`` plots
  the rates against env steps. The episodes run through the one evaluation path that
  ``agents.evaluate`` and the benchmark use (:func:`agents.evaluation.rollout.run_episode`
  to the env's own termination, :func:`agents.evaluation.summary.summarise`), so the
  rates mean the same there and here.
* ``tb/`` — TensorBoard logs (SB3's ``rollout/`` and ``train/`` plus ``eval/``).
* ``checkpoints/model_<steps>_steps.zip`` — every ``--checkpoint-freq`` env steps.
* ``run.json`` — the command, seed, steps, hyperparameters, wall time (s; with and
  without the evaluations), env steps per second, final evaluation, package versions
  and git commit; written at the start (``status: "running"``) and rewritten at the end
  (``"finished"``, or ``"interrupted"`` after Ctrl-C, when the model so far is saved too).

Training is deterministic given ``--seed`` (SB3's ``seed=``: Python, NumPy, torch and the
env) on the same machine, torch build and thread count.
"""

from __future__ import annotations

import argparse
import csv
import logging
import math
import shlex
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym

from agents.common.cli import (
    FieldFlag,
    add_field_flags,
    add_logging_flags,
    command_line,
    command_parser,
    field_values,
    json_object,
    parse_command_line,
)
from agents.common.envs import EnvIdError
from agents.common.extras import MissingExtraError, require
from agents.common.observations import DEFAULT_OBSERVATION, OBSERVATIONS, Observation
from agents.common.provenance import git_commit, machine_info, package_versions, write_json
from agents.evaluation.rollout import run_episode
from agents.evaluation.summary import EpisodeSummary, summarise
from agents.learning.flags import TRAINING_FLAGS
from agents.policies.sb3 import (
    ALGOS,
    SB3Policy,
    algo_class,
    check_spaces,
    copy_actor,
    extractor_kwargs,
    layer_widths,
    load_sb3_model,
)
from park_env.checks import check_count, check_in_range, check_optional_count, check_positive

if TYPE_CHECKING:
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

log = logging.getLogger(__name__)

EVAL_COLUMNS = ("env_steps", "wall_time_s", "episodes", "success_rate", "parked_rate",
                "crash_rate", "mean_return", "mean_episode_steps")


@dataclass(frozen=True)
class HyperParams:
    """Algorithm settings; the defaults are the ``parking-v0`` entry of the RL Zoo's
    retired ``her.yml`` (see the module doc)."""

    net_arch: tuple[int, ...] = (512, 512, 512)
    """Hidden layer widths of the actor and of each critic."""
    batch_size: int = 1024
    """Transitions per gradient step."""
    buffer_size: int = 1_000_000
    """Replay capacity (transitions; capped at the training steps)."""
    learning_rate: float = 1e-3
    """Adam step size of actor, critics and entropy coefficient."""
    gamma: float = 0.95
    """Discount per env step."""
    tau: float = 0.05
    """Soft target update rate."""
    n_critics: int = 2
    """Critic networks."""
    n_sampled_goal: int = 4
    """HER relabelled goals per real one (``future`` strategy)."""
    goal_selection_strategy: str = "future"
    """HER strategy (``future``, ``final`` or ``episode``)."""
    learning_starts: int | None = None
    """Env steps of random actions before learning; ``None`` = the episode length + 1
    (must exceed the episode length)."""
    train_freq: int = 1
    """Env steps between updates."""
    gradient_steps: int = 1
    """Gradient steps per update."""
    ent_coef: str | float = "auto"
    """Entropy coefficient (``"auto"``: learned)."""
    n_quantiles: int = 25
    """TQC quantiles per critic (TQC only)."""
    top_quantiles_to_drop_per_net: int = 2
    """TQC truncation (TQC only)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "net_arch", layer_widths(self.net_arch))
        check_count(self, ("batch_size", "buffer_size", "n_critics", "train_freq",
                           "gradient_steps", "n_quantiles"))
        check_count(self, ("n_sampled_goal", "top_quantiles_to_drop_per_net"), minimum=0)
        check_optional_count(self, ("learning_starts",), minimum=0)
        if self.goal_selection_strategy not in ("future", "final", "episode"):
            raise ValueError(
                f"goal_selection_strategy must be future, final or episode, "
                f"got {self.goal_selection_strategy!r}"
            )
        check_positive(self, ("learning_rate", "tau"))
        check_in_range(self, ("gamma",), 0.0, 1.0)


@dataclass(frozen=True)
class RunSettings:
    """What to train on and what to write.

    Attributes:
        algo: ``"sac"`` or ``"tqc"``.
        env_id: a Gymnasium id (``parking-v0``, ``ParkEnv/Bay-v0``, ...).
        out: output directory.
        steps: env steps of training.
        seed: seed of SB3 (Python, NumPy, torch, the training env).
        config: env config (highway-env ``config`` / park_env keywords).
        eval_freq: env steps between evaluations (0: only at the start and the end).
        eval_episodes: episodes per evaluation.
        eval_seed: evaluation episode ``i`` is ``reset(seed=eval_seed + i)``.
        checkpoint_freq: env steps between checkpoints (0: none).
        init: an SB3 zip (e.g. the BC policy) whose actor weights start the training.
        observation: what the policy observes (:mod:`agents.common.observations`: an
            :class:`~agents.common.observations.Observation` or its name; the goal dict, or
            with ``"lidar"`` the range beams too; HER relabels the goal keys alone);
            written to ``run.json``.
        progress: show a progress bar.
        tensorboard: write TensorBoard logs to ``out/tb``.
        device: torch device.
        threads: torch CPU threads (``None``: torch's default).
        overwrite: allow an ``out`` that already holds a run.
        verbose: SB3 verbosity (0, 1, 2).
    """

    algo: str
    env_id: str
    out: Path
    steps: int
    seed: int = 0
    config: dict[str, Any] = field(default_factory=dict)
    eval_freq: int = 10_000
    eval_episodes: int = 20
    eval_seed: int = 10_000
    checkpoint_freq: int = 25_000
    init: Path | None = None
    observation: Observation | str = DEFAULT_OBSERVATION
    progress: bool = True
    tensorboard: bool = True
    device: str = "cpu"
    threads: int | None = None
    overwrite: bool = False
    verbose: int = 0

    def __post_init__(self) -> None:
        if self.algo not in ALGOS:
            raise ValueError(f"unknown algo {self.algo!r}; choose one of {', '.join(ALGOS)}")
        object.__setattr__(self, "out", Path(self.out))
        if self.init is not None:
            object.__setattr__(self, "init", Path(self.init))
        if isinstance(self.observation, str):
            object.__setattr__(self, "observation", Observation.from_record(self.observation))
        check_count(self, ("steps", "eval_episodes"))
        check_count(self, ("eval_freq", "checkpoint_freq"), minimum=0)
        check_optional_count(self, ("threads",))


@dataclass(frozen=True)
class Evaluation:
    """One evaluation during training: the summary of the seeded episodes after
    ``env_steps`` env steps, ``wall_time_s`` (s) after the training started."""

    env_steps: int
    wall_time_s: float
    summary: EpisodeSummary

    def row(self) -> dict[str, Any]:
        """The ``eval.csv`` row (:data:`EVAL_COLUMNS`; NaN rates as ``None``)."""
        report = self.summary.to_report()
        return {"env_steps": self.env_steps, "wall_time_s": self.wall_time_s,
                **{key: report[key] for key in EVAL_COLUMNS[2:]}}


@dataclass(frozen=True)
class TrainResult:
    """What :func:`train` produced (paths, wall time in s, the last evaluation)."""

    model_path: Path
    eval_csv: Path
    run_json: Path
    steps_done: int
    wall_time_s: float
    final_eval: Evaluation | None
    status: str


def episode_length(env: gym.Env) -> int | None:
    """Steps in a full episode of ``env`` (its time limit), or ``None`` when unknown.

    ``env.spec.max_episode_steps`` first, then highway-env's
    ``config["duration"] * config["policy_frequency"]`` (duration in s, frequency in Hz),
    then park_env's own ``config.max_episode_steps``.
    """
    if env.spec is not None and env.spec.max_episode_steps:
        return int(env.spec.max_episode_steps)
    config = getattr(env.unwrapped, "config", None)
    if isinstance(config, dict) and "duration" in config and "policy_frequency" in config:
        return math.ceil(float(config["duration"]) * float(config["policy_frequency"]) - 1e-9)
    limit = getattr(config, "max_episode_steps", None)
    return int(limit) if limit else None


def resolve_learning_starts(hyper: HyperParams, env: gym.Env, env_id: str) -> tuple[int, int]:
    """``(learning_starts, episode_length)``: the default is the episode length + 1.

    Raises:
        ValueError: the episode length is unknown and no ``learning_starts`` was given, or
            the given one does not exceed the episode length (HER could not sample).
    """
    length = episode_length(env)
    if length is None:
        if hyper.learning_starts is None:
            raise ValueError(
                f"env {env_id} has no time limit to take learning_starts from; "
                "pass --learning-starts above its longest episode"
            )
        return hyper.learning_starts, -1
    if hyper.learning_starts is None:
        return length + 1, length
    if hyper.learning_starts <= length:
        raise ValueError(
            f"learning_starts={hyper.learning_starts} must exceed the episode length "
            f"{length} of {env_id}: HER samples only finished episodes"
        )
    return hyper.learning_starts, length


def make_model(algo: str, env: gym.Env, hyper: HyperParams, learning_starts: int, seed: int,
               buffer_size: int, tensorboard_log: str | None = None, device: str = "cpu",
               verbose: int = 0, extractor: dict[str, Any] | None = None) -> OffPolicyAlgorithm:
    """An SB3 SAC / TQC model with ``MultiInputPolicy`` and ``HerReplayBuffer`` on ``env``
    (``extractor``: the features-extractor policy kwargs of an ``--init`` model)."""
    from stable_baselines3 import HerReplayBuffer


    policy_kwargs: dict[str, Any] = {"net_arch": list(hyper.net_arch),
                                     "n_critics": hyper.n_critics, **(extractor or {})}
    extra: dict[str, Any] = {}
    if algo == "tqc":
        policy_kwargs["n_quantiles"] = hyper.n_quantiles
        extra["top_quantiles_to_drop_per_net"] = hyper.top_quantiles_to_drop_per_net
    return algo_class(algo)(
        "MultiInputPolicy", env,
        learning_rate=hyper.learning_rate, buffer_size=buffer_size,
        learning_starts=learning_starts, batch_size=hyper.batch_size, tau=hyper.tau,
        gamma=hyper.gamma, train_freq=hyper.train_freq, gradient_steps=hyper.gradient_steps,
        ent_coef=hyper.ent_coef,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": hyper.n_sampled_goal,
                              "goal_selection_strategy": hyper.goal_selection_strategy},
        policy_kwargs=policy_kwargs, tensorboard_log=tensorboard_log, seed=seed,
        device=device, verbose=verbose, **extra,
    )


def evaluate_model(model: OffPolicyAlgorithm, algo: str, env: gym.Env, episodes: int,
                   seed: int) -> EpisodeSummary:
    """The summary of ``episodes`` deterministic episodes (``reset(seed=seed + i)``).

    The one evaluation path: :func:`~agents.evaluation.rollout.run_episode` drives the
    model as an :class:`~agents.policies.sb3.SB3Policy` to the env's own termination (as
    ``agents.evaluate`` and the benchmark run learned policies), and
    :func:`~agents.evaluation.summary.summarise` takes the rates and means.
    """
    policy = SB3Policy(model, None, algo)
    return summarise([run_episode(env, policy, seed + i, stop_at_success=True)
                      for i in range(episodes)])


def _eval_callback(algo: str, env: gym.Env, freq: int, episodes: int, seed: int,
                   csv_path: Path, t0: float) -> Any:
    """An SB3 callback evaluating at the start, every ``freq`` steps and at the end."""
    from stable_baselines3.common.callbacks import BaseCallback

    class SeededEvalCallback(BaseCallback):
        """Evaluate on the same seeded episodes; write ``eval.csv`` and ``eval/`` scalars."""

        def __init__(self) -> None:
            super().__init__()
            self.last: Evaluation | None = None
            self.eval_time_s = 0.0  # wall time spent evaluating (s)
            self._last_step = -1

        def _evaluate(self) -> None:
            if self.num_timesteps == self._last_step:
                return
            self._last_step = self.num_timesteps
            start = time.perf_counter()
            summary = evaluate_model(self.model, algo, env, episodes, seed)
            self.eval_time_s += time.perf_counter() - start
            self.last = evaluation = Evaluation(self.num_timesteps, start - t0, summary)
            row = evaluation.row()
            with csv_path.open("a", newline="") as f:
                csv.writer(f).writerow(["" if row[k] is None else row[k] for k in EVAL_COLUMNS])
            for key in EVAL_COLUMNS[3:]:
                if row[key] is not None:
                    self.logger.record(f"eval/{key}", row[key])
            self.logger.dump(self.num_timesteps)
            log.info("eval at %d steps: success %.0f%%, crashes %.0f%%, return %.1f",
                     evaluation.env_steps, 100 * summary.success_rate,
                     100 * summary.crash_rate, summary.mean_return)

        def _on_training_start(self) -> None:
            self._evaluate()

        def _on_step(self) -> bool:
            if freq > 0 and self.num_timesteps % freq == 0:
                self._evaluate()
            return True

        def _on_training_end(self) -> None:
            self._evaluate()

    return SeededEvalCallback()


def plot_learning_curve(eval_csv: Path, png: Path, title: str = "") -> Path:
    """Plot success, strict-parking and crash rates against env steps from ``eval.csv``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with eval_csv.open() as f:
        rows = list(csv.DictReader(f))
    steps = [int(r["env_steps"]) for r in rows]
    fig, ax = plt.subplots(figsize=(6.0, 3.6), dpi=110)
    for key, label in (("success_rate", "success (env)"), ("parked_rate", "strict parked"),
                       ("crash_rate", "crashed")):
        values = [float(r[key]) if r[key] != "" else math.nan for r in rows]
        if any(math.isfinite(v) for v in values):
            ax.plot(steps, values, marker="o", markersize=3, label=label)
    ax.set_xlabel("env steps of training")
    ax.set_ylabel(f"rate over {rows[0]['episodes'] if rows else '?'} eval episodes")
    ax.set_ylim(-0.03, 1.03)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(png)
    plt.close(fig)
    return png


def train(run: RunSettings, hyper: HyperParams | None = None,
          command: str | None = None) -> TrainResult:
    """Train ``run.algo`` with HER on ``run.env_id``; see the module doc for the outputs.

    Args:
        run: what to train and where to write.
        hyper: algorithm settings (default: the RL Zoo's ``parking-v0`` entry).
        command: the command line recorded in run.json (default: this process's).

    Raises:
        EnvIdError: unknown env id.
        FileExistsError: ``run.out`` already holds a run and ``overwrite`` is false.
        FileNotFoundError / PolicyLoadError: a bad ``run.init``.
        ValueError: bad settings (e.g. ``learning_starts`` not above the episode length).
        MissingExtraError: the ``rl`` extra is not installed.
    """
    require(f"agents.train_rl --algo {run.algo}", "torch", "stable_baselines3",
            *(("sb3_contrib",) if run.algo == "tqc" else ()))
    if run.tensorboard:
        require("agents.train_rl's logs", "tensorboard", hint="or pass --no-tensorboard")
    import torch
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback

    hyper = hyper or HyperParams()
    out = run.out
    if (out / "run.json").exists() and not run.overwrite:
        raise FileExistsError(f"{out} already holds a run (run.json); pass --overwrite "
                              "or choose another --out")
    if run.threads is not None:
        torch.set_num_threads(run.threads)
    env = run.observation.make_env(run.env_id, run.config)
    eval_env = run.observation.make_env(run.env_id, run.config)
    try:
        learning_starts, length = resolve_learning_starts(hyper, env, run.env_id)
        if learning_starts >= run.steps:
            log.warning("learning_starts=%d >= steps=%d: no gradient step will be taken",
                        learning_starts, run.steps)
        buffer_size = min(hyper.buffer_size, run.steps)
        source = None
        if run.init is not None:

            source = load_sb3_model(run.init, device=run.device)
            check_spaces(f"--init {run.init}", source.observation_space, source.action_space,
                         env, run.env_id)
        model = make_model(run.algo, env, hyper, learning_starts, run.seed, buffer_size,
                           str(out / "tb") if run.tensorboard else None, run.device,
                           run.verbose, extractor_kwargs(source) if source else None)
        if source is not None:
            copy_actor(source, model, str(run.init))
            log.info("actor initialised from %s", run.init)
        out.mkdir(parents=True, exist_ok=True)
        for stale in ("eval.csv", "model.zip"):
            (out / stale).unlink(missing_ok=True)
        eval_csv, run_json, model_path = out / "eval.csv", out / "run.json", out / "model.zip"
        with eval_csv.open("w", newline="") as f:
            csv.writer(f).writerow(EVAL_COLUMNS)
        info: dict[str, Any] = {
            "command": command or _this_command(),
            "status": "running",
            "algo": run.algo, "env": run.env_id, "config": run.config, "seed": run.seed,
            "observation": run.observation.record(),
            "steps": run.steps, "init": run.init,
            "hyperparameters": {**asdict(hyper), "learning_starts": learning_starts,
                                "buffer_size": buffer_size},
            "episode_length": length,
            "eval": {"freq": run.eval_freq, "episodes": run.eval_episodes,
                     "seeds": [run.eval_seed, run.eval_seed + run.eval_episodes - 1]},
            "checkpoint_freq": run.checkpoint_freq,
            "started": datetime.now(UTC).isoformat(timespec="seconds"),
            "versions": package_versions(), "git": git_commit(), "machine": machine_info(),
        }
        write_json(run_json, info)

        t0 = time.perf_counter()
        eval_cb = _eval_callback(run.algo, eval_env, run.eval_freq, run.eval_episodes,
                                 run.eval_seed, eval_csv, t0)
        callbacks: list[Any] = [eval_cb]
        if run.checkpoint_freq > 0:
            callbacks.append(CheckpointCallback(save_freq=run.checkpoint_freq,
                                                save_path=str(out / "checkpoints"),
                                                name_prefix="model"))
        status = "finished"
        try:
            model.learn(total_timesteps=run.steps, callback=CallbackList(callbacks),
                        tb_log_name=run.algo, progress_bar=run.progress and _has_rich())
        except KeyboardInterrupt:
            status = "interrupted"
            log.warning("interrupted at %d steps; saving the model so far", model.num_timesteps)
        wall = time.perf_counter() - t0
        model.save(model_path)
        final = eval_cb.last
        try:
            plot_learning_curve(eval_csv, out / "eval.png",
                                f"{run.algo.upper()} + HER on {run.env_id}, seed {run.seed}")
        except Exception as error:  # noqa: BLE001 - the plot is a convenience
            log.warning("could not plot %s: %s", eval_csv, error)
        info.update({
            "status": status, "steps_done": int(model.num_timesteps),
            "wall_time_s": wall, "eval_time_s": eval_cb.eval_time_s,
            "steps_per_s": model.num_timesteps / max(wall, 1e-9),
            "train_steps_per_s": model.num_timesteps / max(wall - eval_cb.eval_time_s, 1e-9),
            "finished": datetime.now(UTC).isoformat(timespec="seconds"),
            "final_eval": final.row() if final is not None else None,
            "files": {"model": "model.zip", "eval": "eval.csv", "plot": "eval.png",
                      "tensorboard": "tb" if run.tensorboard else None,
                      "checkpoints": "checkpoints" if run.checkpoint_freq else None},
        })
        write_json(run_json, info)
    finally:
        env.close()
        eval_env.close()
    return TrainResult(model_path=model_path, eval_csv=eval_csv, run_json=run_json,
                       steps_done=int(model.num_timesteps), wall_time_s=wall,
                       final_eval=final, status=status)


def _has_rich() -> bool:
    try:
        import rich  # noqa: F401
        import tqdm  # noqa: F401
    except ImportError:
        log.warning("no progress bar: it needs rich and tqdm (pip install -e '.[rl]')")
        return False
    return True


def _this_command() -> str:
    return shlex.join([Path(sys.executable).name, *sys.argv])


#: Options that set a field of :class:`HyperParams` or :class:`RunSettings`.
RL_FLAGS = (
    *TRAINING_FLAGS,
    FieldFlag("--seed", "seed", int, "seed of SB3 (Python, NumPy, torch) and the env"),
    FieldFlag("--buffer-size", "buffer_size", int, "replay buffer size (capped at --steps)"),
    FieldFlag("--gamma", "gamma", float, "discount factor"),
    FieldFlag("--tau", "tau", float, "target network update rate"),
    FieldFlag("--n-sampled-goal", "n_sampled_goal", int,
              "HER: relabelled goals per transition"),
    FieldFlag("--learning-starts", "learning_starts", int,
              "random steps before learning (None: episode length + 1)"),
    FieldFlag("--eval-freq", "eval_freq", int,
              "env steps between evaluations (0: start and end only)"),
    FieldFlag("--eval-episodes", "eval_episodes", int, "episodes per evaluation"),
    FieldFlag("--eval-seed", "eval_seed", int, "evaluation episode i uses seed EVAL_SEED + i"),
    FieldFlag("--checkpoint-freq", "checkpoint_freq", int,
              "env steps between checkpoints (0: none)"),
    FieldFlag("--init", "init", Path, "SB3 zip (e.g. a BC policy.zip) to start the actor "
              "from; same --net (None: a fresh actor)"),
    FieldFlag("--verbose", "verbose", int, "SB3 verbosity 0-2"),
    FieldFlag("--observation", "observation", str,
              "what the policy observes (agents.common.observations)", choices=OBSERVATIONS),
)


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface (see the module doc)."""
    p = command_parser("agents.train_rl", __doc__)
    p.add_argument("--algo", required=True, default=argparse.SUPPRESS, choices=ALGOS,
                   help="SB3 algorithm")
    p.add_argument("--env", required=True, default=argparse.SUPPRESS,
                   help="env id, e.g. parking-v0 or ParkEnv/Bay-v0")
    p.add_argument("--config", default="{}",
                   help="JSON object: env config (park_env: gym.make keywords; highway-env: "
                        "its config dict)")
    p.add_argument("--steps", type=int, required=True, default=argparse.SUPPRESS,
                   help="env steps of training")
    p.add_argument("--out", type=Path, required=True, default=argparse.SUPPRESS,
                   help="output directory")
    add_field_flags(p, RL_FLAGS, HyperParams, RunSettings)
    p.add_argument("--no-tensorboard", action="store_true", help="write no TensorBoard logs")
    p.add_argument("--overwrite", action="store_true", help="replace a run in --out")
    add_logging_flags(p, "INFO")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parse_command_line(parser, argv)
    config = json_object(args.config, "config")
    try:
        hyper = HyperParams(**field_values(args, RL_FLAGS, HyperParams))
        run = RunSettings(algo=args.algo, env_id=args.env, out=args.out, steps=args.steps,
                          config=config, progress=not args.quiet,
                          tensorboard=not args.no_tensorboard, overwrite=args.overwrite,
                          **field_values(args, RL_FLAGS, RunSettings))
    except ValueError as error:
        parser.error(str(error))
    command = command_line("agents.train_rl", argv)
    try:
        result = train(run, hyper, command=command)
    except MissingExtraError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except (EnvIdError, FileExistsError, FileNotFoundError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    final = result.final_eval
    print(f"{result.status}: {result.steps_done} steps in {result.wall_time_s:.0f} s "
          f"({result.steps_done / max(result.wall_time_s, 1e-9):.1f} steps/s)")
    if final is not None:
        summary = final.summary
        print(f"final eval ({summary.episodes} episodes): success {summary.success_rate:.0%}, "
              f"crashes {summary.crash_rate:.0%}, mean return {summary.mean_return:.1f}")
    print(f"wrote {result.model_path}, {result.eval_csv}, {result.run_json}")
    return 130 if result.status == "interrupted" else 0
