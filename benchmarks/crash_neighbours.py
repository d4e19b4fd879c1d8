"""Crashes against parked neighbours of the goal slot, from evaluation records.

Usage::

    python benchmarks/crash_neighbours.py RECORD.json [RECORD.json ...] [--radius 4.5]

Each record is an ``agents evaluate`` JSON of highway-env's ``parking-v0`` with its
``per_episode`` list. Every episode's scene is rebuilt from its seed (the env and config
of the record) and its parked cars counted whose centre lies within ``--radius`` (m) of
the goal's: highway-env's slots are 4 m apart, so 4.5 m counts the cars in the slots
either side. The table gives, per count, the episodes, their success and crash rates
and the crash rate's 95 % Wilson interval: whether a policy's crashes come with
neighbours at the goal.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np


def goal_neighbours(env, seed: int, radius: float) -> int:
    """The parked cars within ``radius`` (m) of the goal's centre in ``env`` (a
    highway-env parking env) reset with ``seed``."""
    from agents.common.observations import parked_poses

    env.reset(seed=seed)
    goal = np.asarray(env.unwrapped.vehicle.goal.position)
    return int(np.count_nonzero(np.hypot(*(parked_poses(env)[:, :2] - goal).T) < radius))


def table(episodes: list[tuple[int, bool, bool]]) -> str:
    """Markdown rows per neighbour count of ``(neighbours, success, crashed)`` episodes."""
    from agents.evaluation.summary import rate_interval

    lines = ["| parked neighbours of the goal | episodes | success | crashes | crash 95 % "
             "interval |", "|---|---|---|---|---|"]
    for count in sorted({n for n, _, _ in episodes}):
        group = [(s, c) for n, s, c in episodes if n == count]
        crashes = sum(c for _, c in group)
        low, high = rate_interval(crashes, len(group))
        success = sum(s for s, _ in group) / len(group)
        lines.append(f"| {count} | {len(group)} | {100 * success:.1f} % | "
                     f"{100 * crashes / len(group):.1f} % | {100 * low:.1f}–{100 * high:.1f} % |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    import gymnasium as gym
    import highway_env  # noqa: F401  (registers parking-v0)

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("records", nargs="+", help="agents evaluate JSON with per_episode")
    parser.add_argument("--radius", type=float, default=4.5,
                        help="a parked car this near the goal's centre (m) is a neighbour")
    args = parser.parse_args(argv)
    if not args.radius > 0:
        parser.error("--radius must be positive")
    episodes = []
    envs: dict[str, gym.Env] = {}
    for path in args.records:
        record = json.loads(Path(path).read_text())
        if record.get("env") != "parking-v0" or "per_episode" not in record:
            parser.error(f"{path}: not a parking-v0 evaluation with per_episode")
        key = json.dumps(record.get("config") or {}, sort_keys=True)
        if key not in envs:
            envs[key] = gym.make("parking-v0", config=record.get("config") or {})
        for episode in record["per_episode"]:
            episodes.append((goal_neighbours(envs[key], episode["seed"], args.radius),
                             bool(episode["success"]), bool(episode["crashed"])))
    print(f"{len(episodes)} episodes from {len(args.records)} record(s), neighbours within "
          f"{args.radius:g} m of the goal")
    print(table(episodes))
    return 0


if __name__ == "__main__":
    sys.exit(main())
