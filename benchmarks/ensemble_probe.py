"""Probe: several learned policies acting as one, by the median of their actions.

Usage::

    python benchmarks/ensemble_probe.py --env ParkEnv/Bay-v0 --seed 3000000 --episodes 200 \\
        out/dagger/fit0 out/dagger/fit1 out/dagger/fit2 [--json OUT.json]

Each member (a model zip or run folder, :func:`agents.policies.factory.make_policy`) is
asked for its action on every step and the ensemble takes the median of each action entry
(for three members: the middle one, which no single member can drag). The episodes are
``agents.evaluate``'s (seeded resets, ended at the env's success). Printed: success and
crash rates and the ensemble's CPU time a step (``time.process_time`` over the members'
calls, one torch thread): a fit's spread on the same labels is as large as the gap to
some targets, and this measures what voting over fits buys, and what it costs.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np


class MedianPolicy:
    """The per-entry median action of ``members`` (a :class:`ParkingPolicy`, memoryless)."""

    done = False
    planned_poses = None

    def __init__(self, members: Sequence[Any]) -> None:
        self.members = list(members)
        self.info = self.members[0].info
        self.cpu_s = 0.0
        self.calls = 0

    def reset(self) -> None:
        for member in self.members:
            member.reset()

    def __call__(self, observation: Any) -> np.ndarray:
        t0 = time.process_time()
        actions = np.stack([member(observation) for member in self.members])
        action = np.median(actions, axis=0).astype(np.float32)
        self.cpu_s += time.process_time() - t0
        self.calls += 1
        return action


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("members", nargs="+", help="model zips or run folders")
    parser.add_argument("--env", required=True, help="env id")
    parser.add_argument("--config", default="{}", help="env config (JSON)")
    parser.add_argument("--seed", type=int, default=3_000_000, help="first episode's seed")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--json", type=Path, help="write the report here")
    args = parser.parse_args(argv)

    import torch

    from agents.common.envs import rollout_config
    from agents.common.observations import policy_observation
    from agents.common.perturbations import Perturbations, make_perturbed_env
    from agents.evaluation.rollout import run_episode
    from agents.evaluation.summary import summarise
    from agents.policies.factory import make_policy

    torch.set_num_threads(1)
    config = json.loads(args.config)
    env = make_perturbed_env(args.env, rollout_config(args.env, config, True), Perturbations(),
                             policy_observation(args.members[0]))
    try:
        env.reset(seed=args.seed)
        policy = MedianPolicy([make_policy(member, env) for member in args.members])
        results = [run_episode(env, policy, args.seed + i, stop_at_success=True)
                   for i in range(args.episodes)]
    finally:
        env.close()
    summary = summarise(results).to_report()
    report = {"env": args.env, "config": config, "seed": args.seed,
              "episodes": args.episodes, "members": args.members,
              "success_rate": summary["success_rate"], "crash_rate": summary["crash_rate"],
              "cpu_ms_per_step": 1000.0 * policy.cpu_s / max(policy.calls, 1)}
    print(f"{len(args.members)} members on {args.env}, seeds {args.seed}.."
          f"{args.seed + args.episodes - 1}: success {report['success_rate']:.1%}, crashes "
          f"{report['crash_rate']:.1%}, {report['cpu_ms_per_step']:.2f} ms CPU a step")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
