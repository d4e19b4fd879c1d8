"""Behaviour cloning from a Minari expert dataset into an SB3 policy.

    python -m agents.train_bc --dataset parking/expert-v0 --env parking-v0 --out out/bc/parking
    python -m agents.train_bc --dataset parking/expert-v0 --episodes 200 --epochs 50 \\
        --out out/bc/parking_200

The dataset is read with ``minari.load_dataset(DATASET_ID)`` from the folder named by the
``MINARI_DATASETS_PATH`` environment variable (default ``~/.minari/datasets``). The policy
is the actor of an SB3 ``SAC`` (or sb3-contrib ``TQC``, ``--algo``) ``MultiInputPolicy``
built for the dataset's spaces; its deterministic action ``tanh(mu(obs))`` is fitted to the
expert's actions (scaled to [-1, 1]) by mean squared error with Adam, on minibatches of
(observation dict, action) pairs. No env is stepped during training.

``--episodes N`` uses only the first N episodes (in the dataset's order; for success
against the amount of expert data). A validation loss is computed on the last
``--val-fraction`` of the dataset's episodes, never on training episodes (fewer when the
first N reach into them; none for tiny datasets).

``--env ENV_ID [--config JSON]`` names the env the policy is for: the dataset must have
been recorded on that id (its Minari ``env_spec``) and with observation and action spaces
of the same keys and shapes, or :class:`DatasetEnvMismatchError` names both.

Writes into ``--out``:

* ``policy.zip`` — an SB3 model zip: ``SAC.load(path)`` restores it (critics untrained),
  :func:`agents.policies.sb3.load_policy` runs it, ``agents.train_rl --init`` fine-tunes it.
* ``bc_loss.csv`` — per epoch: training and validation MSE (per action component, in
  the squared units of the [-1, 1] actions) and the wall time (s).
* ``run.json`` — the command, dataset, episodes and transitions used, settings, losses,
  wall time, versions.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import math
import os
import shlex
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, fields
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from tqdm import tqdm

from agents.common import cli
from agents.common.cli import FieldFlag
from agents.common.envs import EnvIdError
from agents.common.extras import MissingExtraError, require
from agents.common.observations import OBSERVATIONS, RANGES_KEY, Observation
from agents.common.provenance import git_commit, machine_info, package_versions, write_json
from agents.learning.flags import (
    GEAR_HEAD_HELP,
    IMITATION_FLAGS,
    LR_DECAYS,
    START_HEADS_HELP,
    TRAINING_FLAGS,
)
from agents.policies.sb3 import (
    ALGOS,
    PolicyLoadError,
    layer_widths,
    make_offline_model,
    space_signature,
)
from park_env.checks import (
    check_count,
    check_non_negative,
    check_optional_count,
    check_positive,
)

if TYPE_CHECKING:
    from minari import MinariDataset

log = logging.getLogger(__name__)

LOSS_COLUMNS = ("epoch", "train_loss", "val_loss", "wall_time_s")


class DatasetNotFoundError(FileNotFoundError):
    """No Minari dataset with that id in the datasets folder."""


class DatasetEnvMismatchError(ValueError):
    """A dataset recorded on another env than the one the policy is for."""


@dataclass(frozen=True)
class FitSettings:
    """How the policy is fitted to (observation, action) pairs: the network, the optimiser
    and the seeds. Shared by :func:`train_bc` and DAgger (:mod:`agents.learning.dagger`).

    Attributes:
        epochs: passes over the training transitions.
        gradient_steps: when given, train for this many minibatches instead (rounded up
            to whole epochs, at least one), whatever the number of transitions.
        algo: SB3 class of the saved model (``"sac"`` or ``"tqc"``).
        net_arch: hidden layer widths of the actor (and of the untrained critics).
        batch_size: transitions per gradient step.
        learning_rate: Adam step size.
        lr_decay: ``"none"`` (the step size stays ``learning_rate``) or ``"cosine"``
            (it falls from ``learning_rate`` to 0 along a half cosine over the fit's
            gradient steps, so the last steps refine rather than jitter around a minimum).
        weight_decay: Adam L2 penalty.
        standardise: standardise each observation input with the training data's mean
            and standard deviation inside the policy
            (:class:`agents.policies.standardise.StandardisedExtractor`; Dict observations only).
        ego_goal: also give the network the goal and the car's velocity in the car's frame
            (:class:`agents.policies.standardise.EgoGoalExtractor`; needs ``standardise``
            and the goal-conditioned keys).
        gear_head: fit a two-mode actor (:class:`agents.policies.gear.GearActor`): the
            gear classified, the action regressed for that gear (SAC, Dict observations).
        gear_weight: weight of the gear classifier's cross-entropy beside the action's
            mean squared error.
        start_heads: with ``gear_head``, a car at rest takes its action from heads of
            its own, one per gear, fitted to the labels at rest only (see
            :mod:`agents.policies.gear`).
        near_weight: a label whose shortest range beam (the ``"ranges"`` key of the
            ``lidar`` observation) reads at most ``near_range`` counts ``1 +
            near_weight`` times in the loss: the few labels close to an obstacle, where
            an error is a crash, weigh more (0: every label alike).
        near_range: that reading, as a fraction of the beam range (the key's own unit).
        seed: seed of torch, NumPy (shuffling) and the model.
        device: torch device.
        threads: torch CPU threads (``None``: torch's default).
    """

    epochs: int = 50
    gradient_steps: int | None = None
    algo: str = "sac"
    net_arch: tuple[int, ...] = (256, 256)
    batch_size: int = 256
    learning_rate: float = 1e-3
    lr_decay: str = "none"
    weight_decay: float = 0.0
    standardise: bool = True
    ego_goal: bool = False
    gear_head: bool = False
    gear_weight: float = 0.1
    start_heads: bool = False
    near_weight: float = 0.0
    near_range: float = 0.1
    seed: int = 0
    device: str = "cpu"
    threads: int | None = None

    def batches_for(self, transitions: int) -> int:
        """Minibatches in one epoch over ``transitions`` pairs."""
        return max(1, math.ceil(transitions / self.batch_size))

    def epochs_for(self, transitions: int) -> int:
        """Epochs to train on ``transitions`` pairs (see ``gradient_steps``)."""
        if self.gradient_steps is None:
            return self.epochs
        return max(1, math.ceil(self.gradient_steps / self.batches_for(transitions)))

    def __post_init__(self) -> None:
        object.__setattr__(self, "net_arch", layer_widths(self.net_arch))
        if self.ego_goal and not self.standardise:
            raise ValueError("ego_goal needs standardise")
        if self.lr_decay not in LR_DECAYS:
            raise ValueError(f"unknown lr_decay {self.lr_decay!r}; choose one of "
                             f"{', '.join(LR_DECAYS)}")
        if self.algo not in ALGOS:
            raise ValueError(f"unknown algo {self.algo!r}; choose one of {', '.join(ALGOS)}")
        if self.gear_head and (self.algo != "sac" or not self.standardise):
            raise ValueError("gear_head needs algo 'sac' and standardise")
        if self.start_heads and not self.gear_head:
            raise ValueError("start_heads needs gear_head")
        check_count(self, ("epochs", "batch_size"))
        check_optional_count(self, ("gradient_steps", "threads"))
        check_positive(self, ("learning_rate",))
        check_non_negative(self, ("weight_decay", "gear_weight", "near_weight"))
        if not 0.0 <= self.near_range <= 1.0:  # also refuses NaN
            raise ValueError(f"near_range must be a fraction of the beam range in [0, 1], "
                             f"got {self.near_range!r}")

    def label_weights(self, obs: Any) -> np.ndarray | None:
        """Each label's weight in the loss (see ``near_weight``), or None when all are 1.

        Raises:
            ValueError: ``near_weight`` is set but the observation has no range beams.
        """
        if self.near_weight == 0.0:
            return None
        if not isinstance(obs, dict) or RANGES_KEY not in obs:
            raise ValueError(f"near_weight needs the range beams of the lidar observation "
                             f"(key {RANGES_KEY!r})")
        near = np.min(obs[RANGES_KEY], axis=1) <= self.near_range
        return np.where(near, 1.0 + self.near_weight, 1.0).astype(np.float32)


@dataclass(frozen=True)
class FitResult:
    """What :func:`fit_policy` produced: the model (an SB3 SAC / TQC whose actor was
    fitted), the per-epoch MSE losses (NaN validation losses without validation data)
    and the wall time (s)."""

    model: Any
    train_losses: tuple[float, ...]
    val_losses: tuple[float, ...]
    wall_time_s: float


@dataclass(frozen=True, kw_only=True)
class BCSettings(FitSettings):
    """Behaviour-cloning settings: how to fit (the fields of :class:`FitSettings`), and
    on what.

    Attributes:
        dataset_id: Minari dataset id.
        out: output directory.
        episodes: use only the first N episodes (``None``: all but the validation ones).
        env_id: the env the policy is for (checked against the dataset); ``None``: the
            dataset's own env, unchecked.
        config: env config for ``env_id`` (highway-env ``config`` / park_env keywords).
        observation: the observation option the dataset was recorded with
            (:class:`agents.common.observations.Observation` or its name; ``None``: the
            one its metadata names, else ``"goal"``); written to ``run.json``, so
            evaluation makes the same env.
        val_fraction: fraction of the dataset's episodes (its last ones) held out.
        progress: show a progress bar over epochs.
        overwrite: allow an ``out`` that already holds a run.
    """

    dataset_id: str
    out: Path
    episodes: int | None = None
    env_id: str | None = None
    config: dict[str, Any] = field(default_factory=dict)
    observation: Observation | str | None = None
    val_fraction: float = 0.1
    progress: bool = True
    overwrite: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "out", Path(self.out))
        if isinstance(self.observation, str):
            object.__setattr__(self, "observation", Observation.from_record(self.observation))
        check_optional_count(self, ("episodes",))
        if not 0.0 <= self.val_fraction < 1.0:
            raise ValueError(f"val_fraction must be in [0, 1), got {self.val_fraction!r}")

    @property
    def fit(self) -> FitSettings:
        """The fitting fields alone, as :class:`FitSettings`."""
        return FitSettings(**{f.name: getattr(self, f.name) for f in fields(FitSettings)})


@dataclass(frozen=True)
class BCResult:
    """What :func:`train_bc` produced (losses are MSE; wall time in s)."""

    policy_path: Path
    loss_csv: Path
    run_json: Path
    train_episodes: int
    val_episodes: int
    transitions: int
    train_losses: tuple[float, ...]
    val_losses: tuple[float, ...]
    wall_time_s: float


def load_minari_dataset(dataset_id: str) -> MinariDataset:
    """``minari.load_dataset(dataset_id)`` with an error that names the id and the folder.

    Raises:
        DatasetNotFoundError: no such dataset in ``MINARI_DATASETS_PATH``.
        MissingExtraError: Minari (the ``data`` extra) is not installed.
    """
    require("behaviour cloning", "minari")
    import minari
    from minari.storage import get_dataset_path

    try:
        return minari.load_dataset(dataset_id)
    except (FileNotFoundError, ValueError) as error:
        root = get_dataset_path()
        try:
            known = sorted(minari.list_local_datasets())
        except Exception:  # noqa: BLE001 - listing is only a hint
            known = []
        hint = f"; local datasets: {', '.join(known)}" if known else "; it holds no datasets"
        source = "MINARI_DATASETS_PATH" if os.environ.get("MINARI_DATASETS_PATH") else "default"
        raise DatasetNotFoundError(
            f"Minari dataset {dataset_id!r} not found in {root} ({source} folder){hint}"
        ) from error


def dataset_env_id(dataset: MinariDataset) -> str | None:
    """The id of the env the dataset was recorded on (``None`` if it has no env spec)."""
    spec = dataset.env_spec
    return spec.id if spec is not None else None


def check_dataset_env(dataset: MinariDataset, env_id: str, env: gym.Env) -> None:
    """Raise :class:`DatasetEnvMismatchError` unless ``dataset`` fits ``env_id`` / ``env``.

    The recorded env id must equal ``env_id`` and the observation and action spaces must
    have the same keys and shapes; differing env keyword arguments only log a warning.
    """
    recorded = dataset_env_id(dataset)
    if recorded is not None and recorded != env_id:
        raise DatasetEnvMismatchError(
            f"dataset {dataset.id!r} was recorded on env {recorded!r}, not {env_id!r}"
        )
    for kind, ours, theirs in (("observation", dataset.observation_space,
                                env.observation_space),
                               ("action", dataset.action_space, env.action_space)):
        if space_signature(ours) != space_signature(theirs):
            raise DatasetEnvMismatchError(
                f"dataset {dataset.id!r} (env {recorded or 'unknown'}) has the {kind} space "
                f"{space_signature(ours)} but env {env_id!r} has {space_signature(theirs)}"
            )
    if recorded is not None and env.spec is not None:
        ours_kw, theirs_kw = dict(dataset.env_spec.kwargs), dict(env.spec.kwargs)
        if ours_kw != theirs_kw:
            log.warning("dataset %s was recorded with env kwargs %s, the target env has %s",
                        dataset.id, ours_kw, theirs_kw)


def split_episodes(total: int, episodes: int | None,
                   val_fraction: float) -> tuple[np.ndarray, np.ndarray]:
    """Positions of the training episodes (the first N) and validation episodes (the last).

    Raises:
        ValueError: more episodes asked for than the dataset holds.
    """
    if total < 1:
        raise ValueError("the dataset holds no episodes")
    n_val = round(val_fraction * total)
    if episodes is None:
        n_train = max(total - n_val, 1)
    else:
        if episodes > total:
            raise ValueError(f"--episodes {episodes} but the dataset holds {total} episodes")
        n_train = episodes
    if n_train + n_val > total:
        log.warning("validation uses %d episodes instead of %d (the first %d train)",
                    total - n_train, n_val, n_train)
    n_val = min(n_val, total - n_train)
    return np.arange(n_train), np.arange(total - n_val, total)


def load_transitions(dataset: MinariDataset,
                     positions: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """(observations, actions) of the episodes at ``positions`` of ``dataset``.

    Observations are the ones the actions were taken in (the final observation of each
    episode is dropped), as float32; a Box observation space gives the key ``"obs"``.

    Raises:
        ValueError: non-finite actions or observations, or an unsupported space.
    """
    if len(positions) == 0:
        return {}, np.zeros((0,) + dataset.action_space.shape, dtype=np.float32)
    space = dataset.observation_space
    if isinstance(space, spaces.Dict):
        keys = list(space.spaces)
        if not all(isinstance(s, spaces.Box) for s in space.spaces.values()):
            raise ValueError(f"only Dict observations of Boxes are supported, got {space}")
    elif isinstance(space, spaces.Box):
        keys = ["obs"]
    else:
        raise ValueError(f"unsupported observation space {space}")
    if not isinstance(dataset.action_space, spaces.Box):
        raise ValueError(f"behaviour cloning needs a Box action space, got {dataset.action_space}")
    indices = dataset.episode_indices[positions]
    obs_parts: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    act_parts: list[np.ndarray] = []
    for episode in dataset.iterate_episodes(indices):
        n = len(episode.actions)
        observations = episode.observations if isinstance(space, spaces.Dict) \
            else {"obs": episode.observations}
        for k in keys:
            obs_parts[k].append(np.asarray(observations[k][:n], dtype=np.float32))
        act_parts.append(np.asarray(episode.actions, dtype=np.float32).reshape(n, -1))
    obs = {k: np.concatenate(v) for k, v in obs_parts.items()}
    actions = np.concatenate(act_parts)
    for name, arr in [("actions", actions), *obs.items()]:
        if not np.isfinite(arr).all():
            raise ValueError(f"dataset {dataset.id!r}: non-finite values in {name}")
    return obs, actions


def fit_policy(observation_space: gym.Space, action_space: gym.Space,
               train_obs: dict[str, np.ndarray], train_act: np.ndarray,
               val_obs: dict[str, np.ndarray], val_act: np.ndarray,
               settings: FitSettings, loss_csv: Path | None = None, progress: bool = True,
               desc: str = "BC", scales: Sequence[float] | None = None) -> FitResult:
    """Fit a fresh SB3 actor's deterministic action ``tanh(mu(obs))`` to ``train_act`` (env
    actions, scaled to [-1, 1] by the policy) by mean squared error with Adam (with
    ``settings.gear_head``: a :class:`~agents.policies.gear.GearActor`, see
    :func:`agents.policies.gear.label_gears`).

    ``train_obs`` / ``val_obs`` are dicts of (N, ...) arrays as :func:`load_transitions`
    returns them (key ``"obs"`` for a Box space); the validation loss is NaN without
    validation pairs. With ``loss_csv`` each epoch's losses and wall time are written
    there (:data:`LOSS_COLUMNS`). ``scales`` are the observation's divisors of
    ``[x, y, vx, vy, cos_h, sin_h]`` for ``settings.ego_goal`` (default: both env
    families' defaults).

    Raises:
        ValueError: no training pairs.
        MissingExtraError: the ``rl`` extra is not installed.
    """
    require("behaviour cloning", "torch", "stable_baselines3",
            *(("sb3_contrib",) if settings.algo == "tqc" else ()))
    import torch

    n = len(train_act)
    if n == 0:
        raise ValueError("no training transitions")
    if settings.threads is not None:
        torch.set_num_threads(settings.threads)
    torch.manual_seed(settings.seed)
    from agents.policies.standardise import (  # torch
        DEFAULT_SCALES,
        EgoGoalExtractor,
        StandardisedExtractor,
        statistics,
    )

    divisors = [float(v) for v in (scales or DEFAULT_SCALES)]
    extractor = None
    if settings.standardise and isinstance(observation_space, spaces.Dict):
        stats = statistics(train_obs)
        if settings.ego_goal:
            extractor = {"features_extractor_class": EgoGoalExtractor,
                         "features_extractor_kwargs": {**stats, "scales": divisors}}
        else:
            extractor = {"features_extractor_class": StandardisedExtractor,
                         "features_extractor_kwargs": stats}
    elif settings.ego_goal:
        raise ValueError("ego_goal needs a Dict observation with the goal-conditioned keys")
    policy_class, policy_kwargs = None, {}
    if settings.gear_head:
        if not (isinstance(observation_space, spaces.Dict)
                and "observation" in observation_space.spaces):
            raise ValueError("gear_head needs a goal dict observation (its 'observation' key)")
        from agents.policies.gear import GearSACPolicy, label_gears  # torch

        policy_class = GearSACPolicy
        if settings.start_heads:
            policy_kwargs = {"start_heads": True, "scales": divisors}
    model = make_offline_model(observation_space, action_space, settings.algo,
                               settings.net_arch, settings.seed, settings.device, extractor,
                               policy_class=policy_class, policy_kwargs=policy_kwargs)
    t_obs_train: Any = train_obs
    t_obs_val: Any = val_obs
    if not isinstance(observation_space, spaces.Dict):
        t_obs_train, t_obs_val = train_obs.get("obs"), val_obs.get("obs")
    policy, actor = model.policy, model.actor
    device = model.device

    def tensors(obs: Any, act: np.ndarray) -> tuple[Any, torch.Tensor, torch.Tensor | None,
                                                    torch.Tensor | None]:
        if isinstance(obs, dict):
            t_obs = {k: torch.as_tensor(v, device=device) for k, v in obs.items()}
        else:
            t_obs = torch.as_tensor(obs, device=device)
        target = np.clip(policy.scale_action(act), -1.0, 1.0).astype(np.float32)
        reverse = None
        if settings.gear_head:
            reverse = torch.as_tensor(label_gears(obs["observation"], act, divisors),
                                      device=device)
        weights = settings.label_weights(obs)
        if weights is not None:
            weights = torch.as_tensor(weights, device=device)
        return t_obs, torch.as_tensor(target, device=device), reverse, weights

    t_train_obs, t_train_act, t_train_rev, t_train_w = tensors(t_obs_train, train_act)
    has_val = len(val_act) > 0
    t_val_obs, t_val_act, t_val_rev, t_val_w = (tensors(t_obs_val, val_act) if has_val
                                                else (None, None, None, None))

    def take(obs: Any, idx: torch.Tensor) -> Any:
        return {k: v[idx] for k, v in obs.items()} if isinstance(obs, dict) else obs[idx]

    def picked(value: torch.Tensor | None, idx: torch.Tensor) -> torch.Tensor | None:
        return None if value is None else value[idx]

    def loss_of(obs: Any, target: torch.Tensor, reverse: torch.Tensor | None,
                weights: torch.Tensor | None) -> torch.Tensor:
        """Mean squared error of the action; with the gear head, of the label's gear's
        head, plus the weighted cross-entropy of the gear. With ``weights`` each label's
        terms count by its weight (a weighted mean)."""
        def mean(per_entry: torch.Tensor) -> torch.Tensor:
            if weights is None:  # as before weights existed, to the bit
                return torch.mean(per_entry)
            if per_entry.ndim > 1:
                per_entry = torch.mean(per_entry, dim=-1)
            return torch.sum(weights * per_entry) / torch.sum(weights)

        if reverse is None:
            return mean((actor(obs, deterministic=True) - target) ** 2)
        forward, backward, logit, _ = actor.heads(obs)
        chosen = torch.tanh(torch.where(reverse.unsqueeze(-1), backward, forward))
        gear = torch.nn.functional.binary_cross_entropy_with_logits(
            logit, reverse.float(), reduction="none" if weights is not None else "mean")
        return mean((chosen - target) ** 2) + settings.gear_weight * mean(gear)

    if loss_csv is not None:
        with loss_csv.open("w", newline="") as f:
            csv.writer(f).writerow(LOSS_COLUMNS)
    optimizer = torch.optim.Adam(actor.parameters(), lr=settings.learning_rate,
                                 weight_decay=settings.weight_decay)
    epochs = settings.epochs_for(n)
    scheduler = None
    if settings.lr_decay == "cosine":
        steps = epochs * settings.batches_for(n)
        scheduler = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=steps)
    generator = torch.Generator().manual_seed(settings.seed)
    train_losses: list[float] = []
    val_losses: list[float] = []
    t0 = time.perf_counter()
    bar = tqdm(range(1, epochs + 1), desc=desc, unit="epoch",
               disable=not progress, file=sys.stderr)
    for epoch in bar:
        actor.set_training_mode(True)
        order = torch.randperm(n, generator=generator)
        total = 0.0
        for start in range(0, n, settings.batch_size):
            idx = order[start:start + settings.batch_size]
            loss = loss_of(take(t_train_obs, idx), t_train_act[idx],
                           picked(t_train_rev, idx), picked(t_train_w, idx))
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            if scheduler is not None:
                scheduler.step()
            total += float(loss.detach()) * len(idx)
        train_losses.append(total / n)
        actor.set_training_mode(False)
        val = math.nan
        if has_val:
            with torch.no_grad():
                val = float(loss_of(t_val_obs, t_val_act, t_val_rev, t_val_w))
        val_losses.append(val)
        if loss_csv is not None:
            with loss_csv.open("a", newline="") as f:
                csv.writer(f).writerow([epoch, train_losses[-1],
                                        "" if math.isnan(val) else val,
                                        time.perf_counter() - t0])
        postfix = {"loss": f"{train_losses[-1]:.4g}"}
        if has_val:
            postfix["val"] = f"{val:.4g}"
        bar.set_postfix(postfix)
    bar.close()
    return FitResult(model=model, train_losses=tuple(train_losses),
                     val_losses=tuple(val_losses), wall_time_s=time.perf_counter() - t0)


def dataset_observation(dataset: MinariDataset) -> Observation:
    """The observation option a dataset's metadata names (its ``scvx_parking`` settings
    record, key ``"observation"``); ``"goal"`` when it names none."""
    raw = dataset.storage.metadata.get("scvx_parking")
    try:
        record = json.loads(raw) if isinstance(raw, str) else None
    except json.JSONDecodeError:
        record = None
    value = record.get("observation") if isinstance(record, dict) else None
    return Observation.from_record(value)


def train_bc(settings: BCSettings, command: str | None = None) -> BCResult:
    """Behaviour-clone ``settings.dataset_id`` (see the module doc for the outputs).

    Raises:
        DatasetNotFoundError: unknown dataset id.
        DatasetEnvMismatchError: the dataset was recorded for another env than
            ``settings.env_id``.
        FileExistsError: ``settings.out`` holds a run and ``overwrite`` is false.
        ValueError: bad settings or data.
        MissingExtraError: the ``rl`` or ``data`` extra is not installed.
    """
    require("agents.train_bc", "torch", "stable_baselines3", "minari",
            *(("sb3_contrib",) if settings.algo == "tqc" else ()))
    out = settings.out
    if (out / "run.json").exists() and not settings.overwrite:
        raise FileExistsError(f"{out} already holds a run (run.json); pass --overwrite "
                              "or choose another --out")
    dataset = load_minari_dataset(settings.dataset_id)
    recorded_env = dataset_env_id(dataset)
    observation = settings.observation or dataset_observation(dataset)
    if settings.env_id is not None:
        env = observation.make_env(settings.env_id, settings.config)
        try:
            check_dataset_env(dataset, settings.env_id, env)
        finally:
            env.close()
    train_pos, val_pos = split_episodes(dataset.total_episodes, settings.episodes,
                                        settings.val_fraction)
    train_obs, train_act = load_transitions(dataset, train_pos)
    val_obs, val_act = load_transitions(dataset, val_pos)
    n = len(train_act)
    if n == 0:
        raise ValueError(f"dataset {settings.dataset_id!r}: the training episodes hold no steps")
    log.info("BC on %d transitions of %d episodes (%d validation episodes)", n,
             len(train_pos), len(val_pos))

    out.mkdir(parents=True, exist_ok=True)
    loss_csv, run_json, policy_path = out / "bc_loss.csv", out / "run.json", out / "policy.zip"
    policy_path.unlink(missing_ok=True)
    if settings.threads is not None:
        import torch

        torch.set_num_threads(settings.threads)  # before machine_info reads it
    info: dict[str, Any] = {
        "command": command or shlex.join([Path(sys.executable).name, *sys.argv]),
        "status": "running",
        "dataset": settings.dataset_id, "dataset_path": str(dataset.storage.data_path),
        "dataset_episodes": dataset.total_episodes, "dataset_steps": dataset.total_steps,
        "env": settings.env_id or recorded_env, "dataset_env": recorded_env,
        "config": settings.config, "observation": observation.record(),
        "train_episodes": len(train_pos), "val_episodes": len(val_pos),
        "train_episode_positions": [int(train_pos[0]), int(train_pos[-1])],
        "transitions": n, "val_transitions": len(val_act),
        "settings": {k: v for k, v in asdict(settings).items() if k not in ("out",)},
        "started": datetime.now(UTC).isoformat(timespec="seconds"),
        "versions": package_versions(), "git": git_commit(), "machine": machine_info(),
    }
    write_json(run_json, info)
    fitted = fit_policy(dataset.observation_space, dataset.action_space, train_obs, train_act,
                        val_obs, val_act, settings.fit, loss_csv, settings.progress,
                        desc=f"BC {settings.dataset_id}",
                        scales=settings.config.get("observation_scales"))
    fitted.model.save(policy_path)
    train_losses, val_losses, wall = fitted.train_losses, fitted.val_losses, fitted.wall_time_s
    info.update({
        "status": "finished", "wall_time_s": wall, "epochs": settings.epochs_for(n),
        "final_train_loss": train_losses[-1], "final_val_loss": val_losses[-1],
        "finished": datetime.now(UTC).isoformat(timespec="seconds"),
        "files": {"policy": "policy.zip", "loss": "bc_loss.csv"},
    })
    write_json(run_json, info)
    return BCResult(policy_path=policy_path, loss_csv=loss_csv, run_json=run_json,
                    train_episodes=len(train_pos), val_episodes=len(val_pos), transitions=n,
                    train_losses=train_losses, val_losses=val_losses, wall_time_s=wall)


#: Options that set a field of :class:`BCSettings`.
BC_FLAGS = (
    *TRAINING_FLAGS,
    *IMITATION_FLAGS,
    FieldFlag("--seed", "seed", int, "seed of torch, NumPy (shuffling) and the model"),
    FieldFlag("--epochs", "epochs", int, "passes over the training transitions"),
    FieldFlag("--episodes", "episodes", int,
              "use only the first N episodes (None: all but the validation ones)"),
    FieldFlag("--algo", "algo", str, "SB3 class of the saved model", choices=ALGOS),
    FieldFlag("--weight-decay", "weight_decay", float, "Adam L2 penalty"),
    FieldFlag("--val-fraction", "val_fraction", float,
              "fraction of the episodes (the last ones) held out for validation"),
    FieldFlag("--observation", "observation", str,
              "observation option the dataset was recorded with (agents.common.observations; "
              "None: the dataset's metadata says)", choices=OBSERVATIONS),
)


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface (see the module doc)."""
    p = cli.command_parser("agents.train_bc", __doc__)
    p.add_argument("--dataset", required=True, default=argparse.SUPPRESS,
                   help="Minari dataset id (in MINARI_DATASETS_PATH)")
    p.add_argument("--out", type=Path, required=True, default=argparse.SUPPRESS,
                   help="output directory")
    p.add_argument("--env", help="env id the policy is for, checked against the dataset "
                                 "(None: the dataset's env)")
    p.add_argument("--config", default="{}", help="JSON object: env config for --env")
    cli.add_field_flags(p, BC_FLAGS, BCSettings)
    p.add_argument("--no-standardise", action="store_true",
                   help="feed the raw observations (without it: standardised in the policy)")
    p.add_argument("--ego-goal", action="store_true",
                   help="also feed the goal and velocity in the car's frame (computed in "
                        "the network from the goal keys)")
    p.add_argument("--gear-head", action="store_true", help=GEAR_HEAD_HELP)
    p.add_argument("--start-heads", action="store_true", help=START_HEADS_HELP)
    p.add_argument("--overwrite", action="store_true", help="replace a run in --out")
    cli.add_logging_flags(p, "INFO")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = cli.parse_command_line(parser, argv)
    try:
        settings = BCSettings(
            dataset_id=args.dataset, out=args.out, env_id=args.env,
            config=cli.json_object(args.config, "config"),
            standardise=not args.no_standardise, ego_goal=args.ego_goal,
            gear_head=args.gear_head, start_heads=args.start_heads,
            progress=not args.quiet, overwrite=args.overwrite,
            **cli.field_values(args, BC_FLAGS, BCSettings),
        )
    except ValueError as error:
        parser.error(str(error))
    command = cli.command_line("agents.train_bc", argv)
    try:
        result = train_bc(settings, command=command)
    except MissingExtraError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except (DatasetNotFoundError, DatasetEnvMismatchError, EnvIdError, FileExistsError,
            PolicyLoadError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    val = result.val_losses[-1]
    print(f"BC on {result.transitions} transitions ({result.train_episodes} episodes) in "
          f"{result.wall_time_s:.0f} s: loss {result.train_losses[0]:.4g} -> "
          f"{result.train_losses[-1]:.4g}" + ("" if math.isnan(val) else f", val {val:.4g}"))
    print(f"wrote {result.policy_path}, {result.loss_csv}, {result.run_json}")
    return 0
