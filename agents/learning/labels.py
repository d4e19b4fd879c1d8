"""The labels of a DAgger run: each round's Minari dataset, the label budget, and the
aggregation of rounds into one training set.

A run folder holds one folder per round (:func:`round_dir`), and in it the round's
episodes as a Minari dataset with id :data:`DATASET_ID` (:func:`dataset_path`; the
round folder is the datasets root). Its ``actions`` are the expert's labels, its
``infos`` say where each label came from (``label_source``) and how fast the car moved
(``label_speed``). :func:`keep_within_budget` keeps the episodes that fit in what is left
of the label budget, in seed order; :func:`aggregate` concatenates rounds ``0..i`` for a
fit, leaving out the labels of new plans made while the car moved fast
(:func:`moving_replans`) and computing the parked neighbours that labels stored without
them would have observed (:func:`derived_neighbours`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from agents.common.observations import (
    NEIGHBOUR_FEATURES,
    NEIGHBOURS_KEY,
    RANGES_KEY,
    neighbour_features,
    parked_poses,
)
from agents.expert.labeller import LABEL_SOURCES
from agents.learning.train_bc import load_transitions


class LabelStoreError(RuntimeError):
    """A round's dataset cannot give what is asked of it."""


#: The Minari id of each round's dataset, inside the round folder (a datasets root).
DATASET_ID = "labels-v0"


def keep_within_budget(episodes: Sequence[Any], budget: int) -> list[Any]:
    """The episodes (collect's ``EpisodeRecord``, in seed order) that fit in ``budget``
    labels: whole ones while they fit, then the one that crosses it cut to the budget
    (its last kept step marked truncated), then none."""
    kept: list[Any] = []
    left = budget
    for record in episodes:
        if left <= 0:
            break
        if record.steps <= left:
            kept.append(record)
            left -= record.steps
            continue
        kept.append(_cut(record, left))
        break
    return kept


def seed_order_prefix(done: Mapping[int, Any]) -> list[Any]:
    """The finished episodes of a round (by their index in the round) from the first on,
    up to the first one not finished yet: those whose labels the budget counts first."""
    prefix: list[Any] = []
    while len(prefix) in done:
        prefix.append(done[len(prefix)])
    return prefix


def _cut(record: Any, steps: int) -> Any:
    """The first ``steps`` steps of ``record`` (its last step then truncated)."""
    def head(value: Any, n: int) -> Any:
        if isinstance(value, Mapping):
            return {k: head(v, n) for k, v in value.items()}
        return np.asarray(value)[:n]

    truncations = np.array(record.truncations[:steps], copy=True)
    truncations[-1] = True
    terminations = np.asarray(record.terminations[:steps])
    outcome = {**record.outcome, "steps": steps, "cut_at_budget": True}
    if "learner_steps" in outcome:  # exact when one of the two drove all the steps
        outcome["learner_steps"] = min(outcome["learner_steps"], steps)
    return replace(record, observations=head(record.observations, steps + 1),
                   actions=np.asarray(record.actions)[:steps],
                   rewards=np.asarray(record.rewards)[:steps], terminations=terminations,
                   truncations=truncations, infos=head(record.infos, steps + 1),
                   outcome=outcome)


def round_dir(out: Path, round_index: int) -> Path:
    """The folder of round ``round_index``."""
    return out / f"round_{round_index:02d}"


def dataset_path(out: Path, round_index: int) -> Path:
    """The Minari dataset folder of round ``round_index``."""
    return round_dir(out, round_index) / DATASET_ID


def load_round(out: Path, round_index: int) -> Any:
    """Round ``round_index``'s dataset (a ``minari.MinariDataset``)."""
    from minari import MinariDataset

    return MinariDataset(dataset_path(out, round_index) / "data")


def aggregate(out: Path, rounds: int, drop_replans_above: float | None = None,
              scenes: Any = None, keep_near_replans: float | None = None
              ) -> tuple[dict[str, np.ndarray], np.ndarray, Any]:
    """(observations, labels) of rounds ``0..rounds-1`` concatenated in round order, and
    round 0's dataset (for its spaces); without the labels that a new plan made at a
    state where the car moved faster than ``drop_replans_above`` m/s (``None``: all),
    except those made where the lidar's shortest beam read at most ``keep_near_replans``
    (a fraction of the beam range; ``None``: none kept), the braking next to an obstacle.

    ``scenes``: an env of the run's observation (a ``gym.Env``) whose keys the datasets
    lack are computed from each episode's scene, rebuilt from its seed in that env
    (:func:`derived_neighbours`); ``None``: the datasets' keys as they are.
    """
    parts = [load_round(out, i) for i in range(rounds)]
    obs_parts: list[dict[str, np.ndarray]] = []
    act_parts: list[np.ndarray] = []
    for dataset in parts:
        obs, act = load_transitions(dataset, np.arange(dataset.total_episodes))
        if scenes is not None and NEIGHBOURS_KEY in scenes.observation_space.spaces \
                and NEIGHBOURS_KEY not in obs:
            obs[NEIGHBOURS_KEY] = derived_neighbours(dataset, obs, scenes)
        if drop_replans_above is not None:
            keep = ~moving_replans(dataset, drop_replans_above)
            if keep_near_replans is not None:
                if RANGES_KEY not in obs:
                    raise LabelStoreError(f"{dataset.id}: keeping the replans near obstacles "
                                          f"needs the lidar's {RANGES_KEY!r} key")
                keep |= obs[RANGES_KEY].min(axis=1) <= keep_near_replans
            obs, act = {k: v[keep] for k, v in obs.items()}, act[keep]
        obs_parts.append(obs)
        act_parts.append(act)
    keys = list(obs_parts[0])
    observations = {k: np.concatenate([p[k] for p in obs_parts]) for k in keys}
    return observations, np.concatenate(act_parts), parts[0]


def derived_neighbours(dataset: Any, obs: Mapping[str, np.ndarray], env: Any) -> np.ndarray:
    """The ``"neighbours"`` key of every label of ``dataset`` (``obs`` in
    :func:`load_transitions` order), as ``env``'s observation would have shown them: each
    episode's parked cars from ``env.reset(seed=...)`` with the seed its metadata holds,
    and the car's pose from the stored ``observation`` rows, so the numbers are those the
    wrapper computes online (:class:`~agents.common.observations.ParkedNeighbours`).

    Raises:
        LabelStoreError: the episodes' metadata do not account for every label.
    """
    count = env.observation_space[NEIGHBOURS_KEY].shape[0]
    rows = obs["observation"]
    parts, start = [], 0
    for meta in dataset.storage.get_episode_metadata(dataset.episode_indices):
        steps = int(meta["steps"])
        env.reset(seed=int(meta["seed"]))
        parked = parked_poses(env)
        parts += [neighbour_features(row, parked, count) for row in rows[start:start + steps]]
        start += steps
    if start != len(rows):
        raise LabelStoreError(f"{dataset.id}: its episodes' metadata count {start} labels, "
                          f"its data {len(rows)}")
    return (np.stack(parts) if parts
            else np.zeros((0, count, len(NEIGHBOUR_FEATURES)), np.float32))


def moving_replans(dataset: Any, speed: float) -> np.ndarray:
    """Per label of ``dataset`` (in :func:`load_transitions` order): made by a new plan at
    a state where the car moved faster than ``speed`` (m/s).

    Raises:
        LabelStoreError: the dataset was written before labels recorded the car's speed.
    """
    replanned = LABEL_SOURCES.index("replanned")
    masks = []
    for episode in dataset.iterate_episodes(dataset.episode_indices):
        if "label_speed" not in episode.infos:
            raise LabelStoreError(f"{dataset.id}: written before labels recorded the car's "
                              "speed; roll this round out again to drop moving replans")
        n = len(episode.actions)  # info k + 1 is that of label k (info 0: the reset)
        source = np.asarray(episode.infos["label_source"])[1:n + 1]
        moving = np.abs(np.asarray(episode.infos["label_speed"])[1:n + 1]) > speed
        masks.append((source == replanned) & moving)
    return np.concatenate(masks) if masks else np.zeros(0, bool)
