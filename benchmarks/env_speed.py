"""Environment steps per second: every park_env id against highway-env's parking-v0.

Usage::

    python benchmarks/env_speed.py [--steps 3000] [--highway-steps 1000] [--repeats 3]
                                   [--seed 0] [--json out/env_speed.json]

Each env is made with ``gymnasium.make`` (default wrappers: order enforcing, passive
checker, time limit), rendering off, and stepped with the same seeded uniform random
actions in [-1, 1]^2; it is reset (seeded once, then unseeded) whenever an episode ends,
and resets count in the time. The figure is the median over ``--repeats`` runs of
steps / wall time on one core; the table also shows the ratio to highway-env's
``parking-v0`` measured in the same run.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

import park_env  # noqa: F401  (registers the ParkEnv ids)
from park_env.envs import ENV_IDS
from park_env.scenes import make_scene

HIGHWAY_ID = "parking-v0"


@dataclass(frozen=True)
class SpeedResult:
    """Steps per second of one env id (median, min and max over repeats)."""

    env_id: str
    steps: int
    repeats: int
    steps_per_s: float
    min_steps_per_s: float
    max_steps_per_s: float
    episodes: int


def make_env(env_id: str) -> gym.Env:
    """Make an env for timing; Scenario-v0 gets the bay scene's default instance."""
    if env_id == HIGHWAY_ID:
        import highway_env  # noqa: F401  (registers parking-v0)

        return gym.make(HIGHWAY_ID)
    if env_id == "ParkEnv/Scenario-v0":
        return gym.make(env_id, scenario=make_scene("bay"))
    return gym.make(env_id)


def time_env(env_id: str, steps: int, repeats: int, seed: int) -> SpeedResult:
    """Median steps/s of ``env_id`` over ``repeats`` runs of ``steps`` random actions."""
    actions = np.random.default_rng(seed).uniform(-1.0, 1.0, size=(steps, 2)).astype(np.float32)
    rates, episodes = [], 0
    env = make_env(env_id)
    for repeat in range(repeats):
        env.reset(seed=seed + repeat)
        episodes = 1
        start = time.perf_counter()
        for action in actions:
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
                episodes += 1
        rates.append(steps / (time.perf_counter() - start))
    env.close()
    return SpeedResult(
        env_id=env_id, steps=steps, repeats=repeats, steps_per_s=statistics.median(rates),
        min_steps_per_s=min(rates), max_steps_per_s=max(rates), episodes=episodes,
    )


def _package_version(name: str) -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(name)
    except PackageNotFoundError:
        return "unknown"


def format_table(results: Sequence[SpeedResult], reference: SpeedResult | None) -> str:
    """A plain-text table with the ratio to the reference (highway-env) speed."""
    lines = [f"{'env':<30} {'steps/s':>9} {'min':>9} {'max':>9} {'episodes':>8} {'x highway':>9}"]
    lines.append("-" * len(lines[0]))
    for r in results:
        ratio = f"{r.steps_per_s / reference.steps_per_s:9.1f}" if reference else f"{'-':>9}"
        lines.append(f"{r.env_id:<30} {r.steps_per_s:9.0f} {r.min_steps_per_s:9.0f} "
                     f"{r.max_steps_per_s:9.0f} {r.episodes:8d} {ratio}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=3000, help="steps per run (park_env ids)")
    parser.add_argument("--highway-steps", type=int, default=1000,
                        help="steps per run for highway-env (about 170 steps/s)")
    parser.add_argument("--repeats", type=int, default=3, help="runs per env (median taken)")
    parser.add_argument("--seed", type=int, default=0, help="seed of actions and resets")
    parser.add_argument("--ids", nargs="+", default=list(ENV_IDS), help="park_env ids to time")
    parser.add_argument("--no-highway", action="store_true", help="skip highway-env")
    parser.add_argument("--json", type=Path, default=None, help="write the results here")
    args = parser.parse_args(argv)
    if args.steps < 1 or args.highway_steps < 1 or args.repeats < 1:
        parser.error("--steps, --highway-steps and --repeats must be positive")

    results = []
    for env_id in args.ids:
        print(f"timing {env_id} ...", file=sys.stderr, flush=True)
        results.append(time_env(env_id, args.steps, args.repeats, args.seed))
    reference = None
    if not args.no_highway:
        print(f"timing {HIGHWAY_ID} (highway-env) ...", file=sys.stderr, flush=True)
        reference = time_env(HIGHWAY_ID, args.highway_steps, args.repeats, args.seed)
    print(format_table(results + ([reference] if reference else []), reference))

    if args.json is not None:
        import highway_env

        args.json.parent.mkdir(parents=True, exist_ok=True)
        payload = {
            "command": " ".join(sys.argv),
            "python": platform.python_version(),
            "machine": platform.machine(),
            "processor": platform.processor(),
            "versions": {"gymnasium": gym.__version__, "numpy": np.__version__,
                         "highway_env": getattr(highway_env, "__version__", "unknown"),
                         "scvx-parking": _package_version("scvx-parking")},
            "seed": args.seed,
            "results": [asdict(r) for r in results],
            "highway_env": asdict(reference) if reference else None,
        }
        args.json.write_text(json.dumps(payload, indent=2))
        print(f"wrote {args.json}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
