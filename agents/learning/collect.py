"""Record expert rollouts as a Minari dataset.

    python -m agents.collect --env ParkEnv/PaperReverse-v0 --episodes 100 --seed 0 \\
        --out park/paper-reverse-expert-v0
    python -m agents.collect --env parking-v0 --config '{"vehicles_count": 10}' \\
        --episodes 1000 --seed 0 --out highway/parking-parked-expert-v0 --workers 2
    python -m agents.collect --env ParkEnv/Bay-v0 --episodes 5000 --seed 0 \\
        --out park/bay-expert-v0 --ray auto          # on a running Ray cluster

Episode ``i`` is ``env.reset(seed=S + i)`` (after ``env.action_space.seed(S + i)``), driven
by :class:`~agents.expert.policy.ExpertPolicy` until the env ends it (``terminated`` or
``truncated``), exactly as Gymnasium defines the episode; park_env ends an episode at
highway-env's loose success by default, ``--config '{"success_termination": "is_parked"}'``
records until the strict parking test instead. Each step records the observation,
action, reward, termination, truncation and the env's ``info`` (numbers, booleans and
arrays; the reset's info is the first entry, as Minari's ``DataCollector`` does;
highway-env's ``info["action"]`` is left out, see :data:`SKIPPED_INFO_KEYS`).

A noisy world: ``--action-noise``, ``--obs-noise``, ``--obs-delay``, ``--steer-bias``,
``--steer-lag``, ``--wheelbase-error`` and ``--speed-lag``
(:mod:`agents.common.perturbations`, seeded by each episode's seed) perturb the env the
episodes are recorded in. The recorded observations are the perturbed ones the policy saw;
the recorded actions are the policy's commands (before the action noise), so that a
policy learned from them imitates the expert's correction of the noise, not the noise.
The perturbations are in the metadata (``perturbations``, every field).

Parallelism: episodes run in ``--workers`` worker processes (default: all cores; ``1``
runs in this process), or as Ray actors with ``--ray ADDRESS`` (``local`` starts a
local Ray instance, ``auto`` joins the cluster this machine belongs to; cluster nodes
need this package installed). Each worker builds one env and one expert and returns
whole episodes; a plan depends only on its scenario and settings (the planner keeps
no solver state between calls), so an episode depends only on its seed, and the parent
writes the episodes in seed order: the same seed gives the same dataset whatever the
number of workers (unless a planning call hits the planner's ``time_budget_s`` safety
net, whose firing the plan's status reports).

Nothing is lost, nothing half-written is left behind (:mod:`agents.learning.claims`):

* A run *claims* its dataset id (an exclusive ``flock`` in the datasets root,
  ``MINARI_DATASETS_PATH``, default ``~/.minari/datasets``) before any episode runs and
  holds it to the end: a second run for the same id is refused at once (exit 2), and
  the final rename never replaces a dataset (only ``--overwrite`` does, once the new one
  is complete).
* Episodes are kept in memory until all are done, then written into the claim's staging
  folder and renamed into place. A crash of a worker, an error or Ctrl-C removes the
  staging folder, and an existing dataset stays as it was.
* Ctrl-C is honoured at every phase (:class:`agents.common.interrupts.Interrupts`: a
  Ctrl-C that h5py's finalisers swallow is still seen): exit 130, nothing under the id.
  The rename is the commit: a Ctrl-C during it or after it says the dataset is complete.
* Staging folders left by a killed run (SIGKILL, power loss) are removed by the next run,
  only those whose owner is dead (its lock is free), with a warning.
* Worker processes die with this process (:mod:`agents.common.processes`).

Test hook: with ``PARK_COLLECT_PAUSE_AT=PHASE`` and ``PARK_COLLECT_PAUSE_FILE=PATH`` in
the environment, the run writes ``PATH`` (its pid) when it reaches ``PHASE`` and waits
until ``PATH`` is removed or a Ctrl-C comes (at most :data:`PAUSE_LIMIT_S`), so tests can
interrupt or kill it at a known point. Phases, in order (:data:`PAUSE_PHASES`):
``claimed`` (before any episode), ``results`` (the first episode is back), ``write``
(the staging folder holds part of the dataset), ``move`` (just before the rename) and
``moved`` (just after it).

Metadata: ``algorithm_name``, a ``description`` that ends with the settings as JSON,
``requirements``, and the custom key ``scvx_parking`` (the same settings JSON: env id
and config, seeds, the full planner / tracker / expert settings, package versions and
the git commit). Each episode's Minari metadata holds its ``seed`` and the expert's
outcome (``parked``, ``success``, ``crashed``, ``plan_status``, ``planner_calls``,
``replans``, ``corrections``, ``gave_up``). Wall-clock timings are in the command's
report, not in the dataset, so that the dataset is reproducible.

Minari is imported only to write; the rollouts need neither Minari nor JAX
(``minari[create]`` is needed only by Minari's own ``DataCollector``, which this module
does not use): the ``data`` extra installs ``minari[hdf5]`` and ``ray``.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import logging
import math
import os
import sys
import time
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from agents.common import cli
from agents.common.envs import check_env_config, make_env
from agents.common.extras import MissingExtraError, require
from agents.common.interrupts import Interrupts
from agents.common.perturbations import (
    Perturbations,
    add_perturbation_flags,
    make_perturbed_env,
    perturbations_from_args,
    perturbed_config,
)
from agents.common.processes import results_as_completed
from agents.common.provenance import git_commit, package_versions
from agents.expert.adapters import make_adapter
from agents.expert.policy import ExpertSettings
from agents.expert.tracking import TrackerSettings
from agents.learning.claims import (
    DatasetBusyError,
    DatasetClaim,
    move_into_place,
    remove_stale_staging,
)
from agents.policies.contract import ParkingPolicy, PolicyInfo
from agents.policies.factory import EXPERT, make_policy
from planner import PlannerSettings

log = logging.getLogger(__name__)

ALGORITHM_NAME = "scvx-parking expert: SCvx planner + LQR tracking controller"
#: Info keys not recorded: highway-env's ``info["action"]`` repeats the action just taken
#: (it is in ``actions``), and at reset it is a sample of an action space that
#: highway-env re-creates unseeded on every reset, so it would make datasets differ.
SKIPPED_INFO_KEYS = frozenset({"action"})
#: Episodes per Minari write call; a Ctrl-C during the write is acted on between calls.
WRITE_CHUNK_EPISODES = 20
#: The test hook's environment variables and phases (see the module doc).
PAUSE_AT_ENV = "PARK_COLLECT_PAUSE_AT"
PAUSE_FILE_ENV = "PARK_COLLECT_PAUSE_FILE"
PAUSE_PHASES = ("claimed", "results", "write", "move", "moved")
#: The longest the test hook waits (s).
PAUSE_LIMIT_S = 60.0


class CollectError(RuntimeError):
    """Collection failed (a worker raised or died, or the dataset cannot be written);
    no dataset was written."""


class DatasetExistsError(CollectError):
    """The output dataset exists and ``overwrite`` was not given."""


class InterruptedAfterWrite(KeyboardInterrupt):
    """Ctrl-C came as (or after) the dataset was renamed into place: it is complete, at
    :attr:`path`, and kept."""

    def __init__(self, path: Path) -> None:
        super().__init__(str(path))
        self.path = path


def pause_at(phase: str, interrupts: Interrupts | None = None) -> None:
    """The test hook (see the module doc): wait at ``phase`` if the environment asks to."""
    if os.environ.get(PAUSE_AT_ENV) != phase or not os.environ.get(PAUSE_FILE_ENV):
        return
    marker = Path(os.environ[PAUSE_FILE_ENV])
    marker.write_text(str(os.getpid()))
    deadline = time.monotonic() + PAUSE_LIMIT_S
    while marker.exists() and time.monotonic() < deadline:
        if interrupts is not None and interrupts.received:
            break
        time.sleep(0.01)


@dataclass(frozen=True)
class CollectSettings:
    """What to collect (all JSON-able, sent to every worker).

    Attributes:
        env_id: a park_env id (``ParkEnv/...``) or a highway-env id (``parking-v0``).
        episodes: number of episodes; episode ``i`` uses seed ``seed + i``.
        seed: seed of the first episode.
        config: env config (park_env: ``gym.make`` keywords; highway-env: ``config=``).
        planner: :class:`planner.PlannerSettings` fields that differ from the defaults.
        tracker: :class:`agents.expert.tracking.TrackerSettings` fields.
        expert: :class:`agents.expert.policy.ExpertSettings` fields.
        policy_factory: ``"module:callable"`` building the policy from the env instead
            of the expert (``callable(env) -> policy``; the policy is called as
            ``policy(obs)``); ``None``: the expert with the settings above.
        perturbations: :class:`agents.common.perturbations.Perturbations` fields that
            differ from the defaults (nothing perturbed).
    """

    env_id: str
    episodes: int
    seed: int = 0
    config: Mapping[str, Any] = field(default_factory=dict)
    planner: Mapping[str, Any] = field(default_factory=dict)
    tracker: Mapping[str, Any] = field(default_factory=dict)
    expert: Mapping[str, Any] = field(default_factory=dict)
    policy_factory: str | None = None
    perturbations: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {self.episodes}")
        for name in ("config", "planner", "tracker", "expert", "perturbations"):
            object.__setattr__(self, name, dict(getattr(self, name) or {}))
        # refuses unknown or bad fields, and what the env cannot simulate (ValueError)
        perturbed_config(self.env_id, self.config, Perturbations.from_dict(self.perturbations))

    def seeds(self) -> range:
        """Seed of every episode, in dataset order."""
        return range(self.seed, self.seed + self.episodes)


@dataclass(frozen=True)
class EpisodeRecord:
    """One recorded episode, as a worker returns it.

    ``observations`` and ``infos`` have one entry more than the steps (the reset's);
    ``outcome`` is the expert's episode summary (no timings); ``wall_s`` the rollout's
    wall time (s), reported but not written to the dataset.
    """

    index: int
    seed: int
    observations: Any
    actions: np.ndarray
    rewards: np.ndarray
    terminations: np.ndarray
    truncations: np.ndarray
    infos: dict[str, np.ndarray]
    outcome: dict[str, Any]
    wall_s: float

    @property
    def steps(self) -> int:
        return int(len(self.rewards))


# ---------------------------------------------------------------------------- rollouts
def stack_observations(items: Sequence[Any]) -> Any:
    """Stack a list of observations (arrays, or dicts / tuples of them) along axis 0."""
    first = items[0]
    if isinstance(first, Mapping):
        return {k: stack_observations([item[k] for item in items]) for k in first}
    if isinstance(first, tuple):
        return tuple(stack_observations([item[i] for item in items]) for i in range(len(first)))
    return np.stack([np.asarray(item) for item in items])


def _info_value(value: Any) -> np.ndarray | None:
    """An info entry as an array Minari can store (numbers, booleans, arrays), else None."""
    if isinstance(value, bool | np.bool_):
        return np.asarray(value, dtype=bool)
    if isinstance(value, int | float | np.number):
        return np.asarray(value)
    if isinstance(value, np.ndarray) and value.dtype.kind in "biuf":
        return value
    return None


def _stack_infos(infos: Sequence[Mapping[str, Any]]) -> dict[str, np.ndarray]:
    """Infos (reset's first) as a dict of arrays; keys missing from a step, or with
    values that are not numeric, are left out (logged once)."""
    keys = [k for k in infos[0]
            if k not in SKIPPED_INFO_KEYS and all(k in info for info in infos)]
    dropped = set().union(*(set(info) for info in infos)) - set(keys) - SKIPPED_INFO_KEYS
    out: dict[str, np.ndarray] = {}
    for key in keys:
        values = [_info_value(info[key]) for info in infos]
        if any(v is None for v in values) or len({v.shape for v in values}) > 1:
            dropped.add(key)
            continue
        out[key] = np.stack(values)
    if dropped:
        log.debug("info keys not recorded (missing on some steps or not numeric): %s",
                  sorted(dropped))
    return out


def _load_factory(spec: str) -> Callable[[gym.Env], ParkingPolicy]:
    module, sep, name = spec.partition(":")
    if not sep or not module or not name:
        raise ValueError(f"policy_factory must be 'module:callable', got {spec!r}")
    return getattr(importlib.import_module(module), name)


class Worker:
    """One env and one policy; :meth:`run` records the episode of a given index.

    Used in this process (``workers=1``), in each worker process, and as a Ray actor.
    """

    def __init__(self, settings: CollectSettings) -> None:
        self.settings = settings
        self.env = make_perturbed_env(settings.env_id, settings.config,
                                      Perturbations.from_dict(settings.perturbations))
        self.env.reset(seed=settings.seed)  # highway-env builds its road on reset
        if settings.policy_factory:
            self.policy = _load_factory(settings.policy_factory)(self.env)
        else:
            self.policy = make_policy(EXPERT, self.env, settings.planner, settings.tracker,
                                      settings.expert)
        self.adapter = make_adapter(self.env)

    def run(self, index: int) -> EpisodeRecord:
        """Roll out episode ``index`` (seed ``settings.seed + index``) to its end."""
        seed = self.settings.seed + index
        env, policy = self.env, self.policy
        t0 = time.perf_counter()
        env.action_space.seed(seed)
        obs, info = env.reset(seed=seed)
        policy.reset()
        observations, infos = [obs], [info]
        actions: list[np.ndarray] = []
        rewards: list[float] = []
        terminations: list[bool] = []
        truncations: list[bool] = []
        success = crashed = parked = False
        while True:
            action = np.asarray(policy(obs), dtype=env.action_space.dtype)
            obs, reward, terminated, truncated, info = env.step(action)
            observations.append(obs)
            infos.append(info)
            actions.append(action)
            rewards.append(float(reward))
            terminations.append(bool(terminated))
            truncations.append(bool(truncated))
            crashed = crashed or bool(info.get("crashed", False))
            success = success or (bool(info.get("is_success", False)) and not crashed)
            if terminated or truncated:
                break
        parked = bool(info["is_parked"]) if "is_parked" in info else self.adapter.is_parked()
        report = policy.info
        outcome: dict[str, Any] = {"steps": len(rewards), "success": success,
                                   "parked": parked and not crashed, "crashed": crashed}
        if report != PolicyInfo():  # a planning policy: what its planner did
            if report.plans:
                outcome["plan_status"] = report.plans[-1].status
            outcome.update(planner_calls=report.planner_calls, replans=report.replans,
                           corrections=report.corrections, gave_up=report.gave_up)
        return EpisodeRecord(
            index=index, seed=seed, observations=stack_observations(observations),
            actions=np.stack(actions), rewards=np.asarray(rewards, dtype=np.float64),
            terminations=np.asarray(terminations), truncations=np.asarray(truncations),
            infos=_stack_infos(infos), outcome=outcome, wall_s=time.perf_counter() - t0,
        )

    def close(self) -> None:
        self.env.close()


_PROCESS_WORKER: Worker | None = None


def _init_process(settings: CollectSettings) -> None:
    """Worker-process setup: build the worker (see :func:`agents.common.processes.init_worker`)."""
    global _PROCESS_WORKER
    _PROCESS_WORKER = Worker(settings)


def _run_in_process(index: int) -> EpisodeRecord:
    assert _PROCESS_WORKER is not None, "worker process not initialised"
    return _PROCESS_WORKER.run(index)


# ---------------------------------------------------------------------------- runners
def _run_here(settings: CollectSettings) -> Iterator[EpisodeRecord]:
    worker = Worker(settings)
    try:
        for index in range(settings.episodes):
            yield worker.run(index)
    finally:
        worker.close()


def _run_processes(settings: CollectSettings, workers: int) -> Iterator[EpisodeRecord]:
    """Episodes in ``workers`` spawned processes, yielded as they finish."""
    return results_as_completed(_run_in_process, range(settings.episodes), workers,
                                CollectError, _init_process, (settings,))


def _run_ray(settings: CollectSettings, address: str, workers: int | None
             ) -> Iterator[EpisodeRecord]:
    """Episodes on Ray actors (one env + expert each), yielded as they finish."""
    try:
        import ray
    except ImportError:
        raise CollectError("--ray needs ray: pip install 'scvx-parking[data]'") from None
    started = not ray.is_initialized()
    if started:
        if address == "local":
            ray.init(num_cpus=workers or os.cpu_count() or 1, include_dashboard=False,
                     logging_level=logging.WARNING, configure_logging=False)
        else:
            ray.init(address=address, logging_level=logging.WARNING, configure_logging=False)
    actors: list[Any] = []
    try:
        n = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        n = min(n, settings.episodes)
        remote_worker = ray.remote(num_cpus=1)(Worker)
        actors = [remote_worker.remote(settings) for _ in range(n)]
        queue = list(range(settings.episodes))
        running: dict[Any, Any] = {}
        for actor in actors:
            if queue:
                running[actor.run.remote(queue.pop(0))] = actor
        while running:
            ready, _ = ray.wait(list(running), num_returns=1)
            ref = ready[0]
            actor = running.pop(ref)
            try:
                record = ray.get(ref)
            except Exception as error:
                raise CollectError(f"a Ray worker failed: {error}") from error
            if queue:
                running[actor.run.remote(queue.pop(0))] = actor
            yield record
    finally:
        for actor in actors:
            with contextlib.suppress(Exception):
                ray.kill(actor)
        if started:
            ray.shutdown()


# ---------------------------------------------------------------------------- writing
def datasets_root() -> Path:
    """Minari's local datasets directory (``MINARI_DATASETS_PATH`` or
    ``~/.minari/datasets``)."""
    path = os.environ.get("MINARI_DATASETS_PATH")
    if path is not None:
        return Path(path)
    return Path.home() / ".minari" / "datasets"


def check_dataset_id(dataset_id: str, overwrite: bool = False) -> Path:
    """The directory ``dataset_id`` will occupy, after checking the id and that it is free.

    Raises:
        ValueError: the id is not Minari's ``(namespace/)name-vN``.
        DatasetExistsError: it exists and ``overwrite`` is false.
    """
    from minari.dataset.minari_dataset import parse_dataset_id

    try:
        _, _, version = parse_dataset_id(dataset_id)
    except (TypeError, ValueError):  # Minari 0.5 raises TypeError for a missing version
        version = None
    if version is None:
        raise ValueError(f"Malformed dataset ID {dataset_id!r}: Minari ids are "
                         "(namespace/)name-vN, e.g. 'park/paper-reverse-expert-v0'")
    path = datasets_root() / dataset_id
    if path.exists() and not overwrite:
        raise DatasetExistsError(
            f"dataset {dataset_id!r} already exists at {path}; choose another --out, "
            "or pass --overwrite to replace it"
        )
    return path


@contextlib.contextmanager
def minari_root(path: Path) -> Iterator[None]:
    """``MINARI_DATASETS_PATH`` set to ``path`` inside the block (Minari writes there)."""
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(path)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


#: The packages whose versions a dataset's metadata records.
DATASET_PACKAGES = ("scvx-parking", "gymnasium", "highway-env", "minari", "numpy", "cvxpy",
                    "clarabel")


def _versions() -> dict[str, str]:
    """Versions of Python and the installed :data:`DATASET_PACKAGES`."""
    return {k: v for k, v in package_versions(DATASET_PACKAGES).items() if v is not None}


def _git_commit() -> str | None:
    """``HEAD`` of the checkout this package runs from (``+dirty`` if modified), if any."""
    git = git_commit()
    return None if git is None else git["commit"] + ("+dirty" if git["dirty"] else "")


def settings_record(settings: CollectSettings) -> dict[str, Any]:
    """Everything that made the dataset, as written to its metadata (JSON-able)."""
    record: dict[str, Any] = {
        "env_id": settings.env_id, "env_config": dict(settings.config),
        "episodes": settings.episodes, "seed": settings.seed,
        "seeds": f"episode i uses env.reset(seed={settings.seed} + i)",
        "perturbations": Perturbations.from_dict(settings.perturbations).to_dict(),
    }
    if settings.policy_factory:
        record["policy_factory"] = settings.policy_factory
    else:
        record.update({
            "policy": "agents.expert.policy.ExpertPolicy",
            "planner_settings": asdict(PlannerSettings(**settings.planner)),
            "tracker_settings": asdict(TrackerSettings(**settings.tracker)),
            "expert_settings": asdict(ExpertSettings(**settings.expert)),
        })
    record["versions"] = _versions()
    record["git_commit"] = _git_commit()
    return json.loads(json.dumps(record, default=str))


def _buffers(records: Sequence[EpisodeRecord], first_id: int = 0) -> list[Any]:
    from minari.data_collector import EpisodeBuffer

    return [EpisodeBuffer(id=first_id + k, seed=r.seed, observations=r.observations,
                          actions=r.actions, rewards=r.rewards, terminations=r.terminations,
                          truncations=r.truncations, infos=r.infos)
            for k, r in enumerate(records)]


def write_dataset(dataset_id: str, records: Sequence[EpisodeRecord], env: gym.Env,
                  settings: CollectSettings, overwrite: bool = False,
                  author: str | None = None, author_email: str | None = None,
                  code_permalink: str | None = None, description: str | None = None,
                  record: dict[str, Any] | None = None, claim: DatasetClaim | None = None,
                  interrupts: Interrupts | None = None) -> Path:
    """Write ``records`` (in seed order) as the Minari dataset ``dataset_id``; atomic.

    The dataset is written into the staging folder of ``claim`` (the caller's claim on
    ``dataset_id``; claimed here and released at the end if not given) and renamed into
    place, never over an existing dataset unless ``overwrite``. ``interrupts`` is the
    caller's Ctrl-C handling (set up here if not given): a Ctrl-C during the write is
    acted on between chunks of :data:`WRITE_CHUNK_EPISODES` episodes, and never breaks
    into the rename. ``record`` is :func:`settings_record` of ``settings`` (computed here
    if not given).

    Returns the dataset's directory.

    Raises:
        DatasetExistsError: the dataset exists (and not ``overwrite``); it is untouched.
        DatasetBusyError: another run holds the claim (only when ``claim`` is not given).
        KeyboardInterrupt: Ctrl-C before the rename; nothing was written.
        InterruptedAfterWrite: Ctrl-C during or after the rename; the dataset is complete.
    """
    final = check_dataset_id(dataset_id, overwrite)
    record = record if record is not None else settings_record(settings)
    settings_json = json.dumps(record, sort_keys=True)
    text = (description or f"Expert rollouts of {ALGORITHM_NAME} in {settings.env_id}, "
            f"{settings.episodes} episodes, seeds {settings.seed}..."
            f"{settings.seed + settings.episodes - 1}.")
    text += f"\n\nsettings: {settings_json}"
    with contextlib.ExitStack() as stack:
        if interrupts is None:
            interrupts = stack.enter_context(Interrupts())
        if claim is None:
            claim = DatasetClaim.acquire(datasets_root(), dataset_id)
            stack.callback(_release, claim, interrupts)
        with interrupts.deferred():
            _write_staged(claim.staging, dataset_id, records, env, settings, text,
                          settings_json, author, author_email, code_permalink, interrupts)
            pause_at("move", interrupts)
            interrupts.check()
            try:
                move_into_place(claim.staging / dataset_id, final, overwrite)
            except FileExistsError:
                raise DatasetExistsError(
                    f"dataset {dataset_id!r} appeared at {final} while this run wrote "
                    "it; it is left as it is") from None
            pause_at("moved", interrupts)
        if interrupts.received:
            raise InterruptedAfterWrite(final)
    return final


def _write_staged(staging: Path, dataset_id: str, records: Sequence[EpisodeRecord],
                  env: gym.Env, settings: CollectSettings, text: str, settings_json: str,
                  author: str | None, author_email: str | None, code_permalink: str | None,
                  interrupts: Interrupts) -> None:
    """Write the dataset under ``staging`` (as Minari's datasets root), in chunks; a
    Ctrl-C (remembered by ``interrupts``) stops it between chunks."""
    import minari
    from minari.namespace import create_namespace, list_local_namespaces

    chunks = [records[i:i + WRITE_CHUNK_EPISODES]
              for i in range(0, len(records), WRITE_CHUNK_EPISODES)]
    interrupts.check()
    with minari_root(staging), warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=UserWarning, module=r"minari\..*")
        dataset = minari.create_dataset_from_buffers(
            dataset_id, _buffers(chunks[0]), env=env, algorithm_name=ALGORITHM_NAME,
            author=author, author_email=author_email, code_permalink=code_permalink,
            description=text, requirements=_requirements(settings.env_id),
        )
        pause_at("write", interrupts)
        for k, chunk in enumerate(chunks[1:], start=1):
            interrupts.check()
            dataset.update_dataset_from_buffer(_buffers(chunk, k * WRITE_CHUNK_EPISODES))
        interrupts.check()
        dataset.storage.update_metadata({"scvx_parking": settings_json})
        dataset.storage.update_episode_metadata([dict(r.outcome) for r in records])
    interrupts.check()
    namespace = dataset_id.rpartition("/")[0]
    if namespace and namespace not in list_local_namespaces():
        try:
            create_namespace(namespace)
        except ValueError:  # made meanwhile by a run writing another id in it
            if namespace not in list_local_namespaces():
                raise


def _release(claim: DatasetClaim, interrupts: Interrupts) -> None:
    """Give up ``claim`` (removing its staging folder) without a Ctrl-C breaking in."""
    with interrupts.deferred():
        claim.release()


def _requirements(env_id: str) -> list[str]:
    versions = _versions()
    out = [f"scvx-parking=={versions['scvx-parking']}"] if "scvx-parking" in versions else []
    if not env_id.startswith("ParkEnv/") and "highway-env" in versions:
        out.append(f"highway-env=={versions['highway-env']}")
    return out


# ---------------------------------------------------------------------------- main API
def collect(settings: CollectSettings, dataset_id: str, workers: int | None = None,
            ray_address: str | None = None, overwrite: bool = False, progress: bool = True,
            author: str | None = None, author_email: str | None = None,
            code_permalink: str | None = None, description: str | None = None
            ) -> dict[str, Any]:
    """Collect ``settings.episodes`` expert episodes and write them as ``dataset_id``.

    Args:
        settings: env, seeds and policy settings.
        dataset_id: Minari id ``(namespace/)name-vN``; refused if it exists, unless
            ``overwrite``.
        workers: worker processes (default ``os.cpu_count()``; 1: this process); with
            ``ray_address`` the number of Ray actors (default: the cluster's CPUs).
        ray_address: run on Ray: ``"local"`` starts a local instance, anything else is
            passed to ``ray.init(address=...)`` (e.g. ``"auto"``, ``"ray://host:10001"``).
        overwrite: replace an existing dataset (only once the new one is complete).
        progress: show a tqdm bar on stderr.
        author, author_email, code_permalink, description: Minari metadata.

    Returns:
        A report: ``dataset_id``, ``path``, ``episodes``, ``steps``, rates of
        ``success`` / ``parked`` / ``crashed``, ``workers``, ``backend``,
        ``rollout_wall_s``, ``episodes_per_s``, ``steps_per_s``, ``startup_s`` (until
        the first episode started: imports, env and expert construction),
        ``episodes_per_s_after_startup``, ``write_s``, ``mean_episode_wall_s``.

    Raises:
        DatasetExistsError: the dataset exists (checked before any episode runs).
        ValueError, TypeError: bad planner / tracker / expert settings (also checked
            before any episode runs).
        DatasetBusyError: another live run is writing ``dataset_id`` (checked before any
            episode runs); its files are untouched.
        CollectError: a worker failed or died; nothing was written.
        KeyboardInterrupt: interrupted; nothing was written.
        MissingExtraError: Minari (or, with ``ray_address``, Ray) is not installed: the
            ``data`` extra (checked before any episode runs).
        EnvIdError: an unknown env id or config key (checked before any episode runs).
        InterruptedAfterWrite: interrupted as the dataset was renamed into place; it is
            complete and kept.
    """
    require("agents.collect", "minari", *(("ray",) if ray_address else ()))
    check_env_config(settings.env_id, settings.config)
    check_dataset_id(dataset_id, overwrite)
    meta = settings_record(settings)  # also checks the settings before any worker starts
    root = datasets_root()
    remove_stale_staging(root)  # leftovers of killed runs (a warning each)
    with Interrupts() as interrupts:
        claim = DatasetClaim.acquire(root, dataset_id)
        try:
            check_dataset_id(dataset_id, overwrite)  # again, now that no one else can write it
            pause_at("claimed", interrupts)
            report = _collect_claimed(settings, dataset_id, workers, ray_address, overwrite,
                                      progress, author, author_email, code_permalink,
                                      description, meta, claim, interrupts)
        finally:
            _release(claim, interrupts)
        if interrupts.received:  # after the rename: the dataset is complete
            raise InterruptedAfterWrite(Path(report["path"]))
    return report


def _collect_claimed(settings: CollectSettings, dataset_id: str, workers: int | None,
                     ray_address: str | None, overwrite: bool, progress: bool,
                     author: str | None, author_email: str | None,
                     code_permalink: str | None, description: str | None,
                     meta: dict[str, Any], claim: DatasetClaim, interrupts: Interrupts
                     ) -> dict[str, Any]:
    """:func:`collect` once ``dataset_id`` is claimed: the episodes, then the write."""
    n_workers = workers if workers is not None else (None if ray_address else os.cpu_count())
    if n_workers is not None:
        n_workers = max(1, min(int(n_workers), settings.episodes))
    if ray_address:
        backend = f"ray ({ray_address})"
        stream = _run_ray(settings, ray_address, n_workers)
    elif n_workers == 1:
        backend = "this process"
        stream = _run_here(settings)
    else:
        assert n_workers is not None
        backend = f"{n_workers} processes"
        stream = _run_processes(settings, n_workers)
    records: dict[int, EpisodeRecord] = {}
    bar = tqdm(total=settings.episodes, desc=f"collect {settings.env_id}", unit="ep",
               disable=not progress, file=sys.stderr)
    t0 = time.perf_counter()
    startup_s = math.nan
    try:
        for record in stream:
            interrupts.check()  # a Ctrl-C that a finaliser swallowed
            if not records:  # worker start-up: imports, env and expert construction
                startup_s = max(0.0, time.perf_counter() - t0 - record.wall_s)
            records[record.index] = record
            bar.update(1)
            k = len(records)
            bar.set_postfix(parked=f"{sum(r.outcome['parked'] for r in records.values()) / k:.0%}",
                            crash=f"{sum(r.outcome['crashed'] for r in records.values()) / k:.0%}")
            if k == 1:
                pause_at("results", interrupts)
    finally:
        with interrupts.deferred():  # stop the workers, whatever comes
            bar.close()
            with contextlib.suppress(Exception):
                stream.close()
    interrupts.check()
    rollout_s = time.perf_counter() - t0
    missing = [i for i in range(settings.episodes) if i not in records]
    if missing:  # pragma: no cover - the runners raise before this
        raise CollectError(f"episodes {missing[:5]}... were not collected")
    ordered = [records[i] for i in range(settings.episodes)]
    with interrupts.deferred():  # from here on, a Ctrl-C is acted on at the checks only
        env = make_env(settings.env_id, settings.config)
        try:
            t1 = time.perf_counter()
            path = write_dataset(dataset_id, ordered, env, settings, overwrite, author,
                                 author_email, code_permalink, description, meta, claim,
                                 interrupts)
            write_s = time.perf_counter() - t1
        finally:
            env.close()
        return _report(settings, dataset_id, path, ordered, backend, n_workers, rollout_s,
                       startup_s, write_s)


def _report(settings: CollectSettings, dataset_id: str, path: Path,
            ordered: Sequence[EpisodeRecord], backend: str, n_workers: int | None,
            rollout_s: float, startup_s: float, write_s: float) -> dict[str, Any]:
    """The run's report (see :func:`collect`)."""
    steps = sum(r.steps for r in ordered)
    n = len(ordered)
    return {
        "dataset_id": dataset_id, "path": str(path), "env": settings.env_id,
        "config": dict(settings.config), "seed": settings.seed, "episodes": n,
        "steps": steps, "success_rate": sum(r.outcome["success"] for r in ordered) / n,
        "parked_rate": sum(r.outcome["parked"] for r in ordered) / n,
        "crash_rate": sum(r.outcome["crashed"] for r in ordered) / n,
        "backend": backend, "workers": n_workers, "rollout_wall_s": rollout_s,
        "episodes_per_s": n / max(rollout_s, 1e-9), "steps_per_s": steps / max(rollout_s, 1e-9),
        "startup_s": startup_s,
        "episodes_per_s_after_startup": n / max(rollout_s - startup_s, 1e-9),
        "mean_episode_wall_s": float(np.mean([r.wall_s for r in ordered])),
        "write_s": write_s,
    }


def format_report(report: dict[str, Any]) -> str:
    """A few lines for the terminal."""
    return "\n".join([
        f"wrote Minari dataset {report['dataset_id']} at {report['path']}",
        f"  {report['episodes']} episodes, {report['steps']} steps of {report['env']} "
        f"config={json.dumps(report['config'])} seeds {report['seed']}.."
        f"{report['seed'] + report['episodes'] - 1}",
        f"  success {report['success_rate']:.1%}   strict parked {report['parked_rate']:.1%}"
        f"   crashes {report['crash_rate']:.1%}",
        f"  rollouts on {report['backend']}: {report['rollout_wall_s']:.1f} s, "
        f"{report['episodes_per_s']:.2f} episodes/s ({report['steps_per_s']:.0f} steps/s; "
        f"{report['mean_episode_wall_s']:.2f} s per episode in a worker); "
        f"start-up {report['startup_s']:.1f} s, then {report['episodes_per_s_after_startup']:.2f}"
        f" episodes/s; written in {report['write_s']:.1f} s",
    ])


def _perturbation_changes(parser: Any, args: Any) -> dict[str, Any]:
    """The perturbation flags' fields that differ from the defaults (parser error if bad)."""
    try:
        chosen = perturbations_from_args(args).to_dict()
    except ValueError as error:
        parser.error(str(error))
    default = Perturbations().to_dict()
    return {k: v for k, v in chosen.items() if v != default[k]}


def main(argv: Sequence[str] | None = None) -> int:
    parser = cli.command_parser("agents.collect", __doc__)
    cli.add_episode_flags(parser)
    parser.add_argument("--out", required=True, default=argparse.SUPPRESS, metavar="DATASET_ID",
                        help="Minari dataset id, (namespace/)name-vN, written under "
                             "MINARI_DATASETS_PATH (if unset: ~/.minari/datasets)")
    cli.add_settings_flags(parser)
    add_perturbation_flags(parser)
    parser.add_argument("--policy-factory", metavar="MODULE:CALLABLE",
                        help="record this policy instead of the expert: CALLABLE(env) -> "
                             "agents.policies.contract.ParkingPolicy (None: the expert)")
    parser.add_argument("--workers", type=int,
                        help="worker processes (None: all cores; 1: no subprocess); "
                             "with --ray: Ray actors (None: the cluster's CPUs)")
    parser.add_argument("--ray", metavar="ADDRESS",
                        help="run episodes on Ray: 'local' starts a local instance, else "
                             "ray.init(address=ADDRESS), e.g. 'auto' (None: no Ray)")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing dataset")
    parser.add_argument("--author", help="Minari metadata: the dataset's author")
    parser.add_argument("--author-email", help="Minari metadata: the author's e-mail")
    parser.add_argument("--code-permalink", help="Minari metadata: a link to the code")
    parser.add_argument("--description",
                        help="text before the settings JSON (None: a sentence naming the "
                             "expert, env, episodes and seeds)")
    parser.add_argument("--report", type=Path,
                        help="write the run's report (JSON) here (None: only printed)")
    cli.add_logging_flags(parser)
    args = cli.parse_command_line(parser, argv)
    if args.workers is not None and args.workers < 1:
        parser.error("--workers must be >= 1")
    try:
        settings = CollectSettings(
            args.env, args.episodes, args.seed, cli.json_object(args.config, "config"),
            cli.json_object(args.planner, "planner"), cli.json_object(args.tracker, "tracker"),
            cli.json_object(args.expert, "expert"), args.policy_factory,
            perturbations=_perturbation_changes(parser, args),
        )
    except ValueError as error:  # a perturbation the env cannot simulate
        print(f"error: {error}", file=sys.stderr)
        return 2
    try:
        report = collect(settings, args.out, args.workers, args.ray, args.overwrite,
                         progress=not args.quiet, author=args.author,
                         author_email=args.author_email, code_permalink=args.code_permalink,
                         description=args.description)
    except (ValueError, TypeError, MissingExtraError) as error:  # bad id, settings, install
        print(f"error: {error}", file=sys.stderr)
        return 2
    except DatasetBusyError as error:
        print(f"error: {error}; no dataset written", file=sys.stderr)
        return 2
    except CollectError as error:
        print(f"error: {error}; no dataset written", file=sys.stderr)
        return 2 if isinstance(error, DatasetExistsError) else 1
    except InterruptedAfterWrite as error:
        print(f"interrupted after the dataset was complete: {args.out} kept at {error.path}",
              file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print("interrupted: no dataset written", file=sys.stderr)
        return 130
    try:
        print(format_report(report))
        if args.report is not None:
            args.report.parent.mkdir(parents=True, exist_ok=True)
            args.report.write_text(json.dumps(report, indent=2) + "\n")
    except KeyboardInterrupt:
        print(f"interrupted after the dataset was complete: {args.out} kept at "
              f"{report['path']}", file=sys.stderr)
        return 130
    return 0
