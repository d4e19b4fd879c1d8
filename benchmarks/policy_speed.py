"""A learned policy's compute per step on one torch thread: wall and CPU time per call.

Usage::

    python benchmarks/policy_speed.py --policy benchmarks/baselines/dagger/parking_cars \\
        [--env parking-v0] [--config '{"vehicles_count": 10}'] [--calls 500] [--repeats 5] \\
        [--symmetrise]

The policy (:func:`agents.policies.factory.make_policy`) is called ``--calls`` times on the
first observation of a seeded episode (seed 0) of the env its ``run.json`` observes
(:func:`agents.common.observations.policy_observation`), after 50 warm-up calls; the
figures are medians over ``--repeats`` runs, in ms per call. The CPU time
(``time.process_time``) is what one core spends on a step whether or not other processes
share the machine; the wall time is that plus the waiting on a loaded machine.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", required=True, help="a model zip or run folder")
    parser.add_argument("--env", default="parking-v0", help="env id")
    parser.add_argument("--config", default='{"vehicles_count": 10}',
                        help="JSON object: env config")
    parser.add_argument("--calls", type=int, default=500, help="calls per repeat")
    parser.add_argument("--repeats", type=int, default=5, help="repeats (the median is shown)")
    parser.add_argument("--symmetrise", action=argparse.BooleanOptionalAction,
                        help="act on the lot's four images of each observation "
                             "(agents.policies.symmetric; None: as its run.json says)")
    args = parser.parse_args(argv)
    if args.calls < 1 or args.repeats < 1:
        parser.error("--calls and --repeats must be >= 1")
    import torch

    from agents.common.observations import policy_observation
    from agents.policies.factory import make_policy

    torch.set_num_threads(1)
    env = policy_observation(args.policy).make_env(args.env, json.loads(args.config))
    try:
        obs, _ = env.reset(seed=0)
        policy = make_policy(args.policy, env, symmetrise=args.symmetrise)
        for _ in range(50):
            policy(obs)
        wall, cpu = [], []
        for _ in range(args.repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            for _ in range(args.calls):
                policy(obs)
            wall.append((time.perf_counter() - t0) / args.calls * 1e3)
            cpu.append((time.process_time() - c0) / args.calls * 1e3)
    finally:
        env.close()
    print(f"{policy!r}: CPU {statistics.median(cpu):.3f} ms per call, wall "
          f"{statistics.median(wall):.3f} ms per call (medians of {args.repeats} x "
          f"{args.calls} calls, 1 torch thread)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
