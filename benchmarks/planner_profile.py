"""Where a warm plan's time goes: a profile of one bench suite's seeded scenes.

Usage::

    python benchmarks/planner_profile.py --suite parallel_kerb_rs [--seeds 30] [--top 15]

One :class:`planner.Planner` with the suite's settings (:data:`planner.planner_bench.SUITES`)
plans seed 0 once to warm up, then seeds ``0..N-1`` under :mod:`cProfile`. The table gives
each part's share of the planning calls' time: Clarabel's interior-point solve, its set-up
(making the solver object: equilibration, the KKT matrix, its ordering and symbolic
factorisation, redone for every subproblem), the warm starts (the obstacle-aware search
included), the merit of candidate paths, the assembly of the cone programs, the
discretisation and the correction onto the dynamics. Parts overlap where one calls
another (the correction's own Clarabel call is counted in both). The profiler slows
Python code more than compiled code, so the Python parts' shares are upper bounds;
compare shares within one run, and time plans with ``python -m planner bench``.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
from collections.abc import Sequence

#: (part, file name ending, function name, "cumulative" or "own" time).
PARTS = (
    ("Clarabel solve", "~", "<method 'solve' of 'builtins.DefaultSolver' objects>", "own"),
    ("Clarabel set-up", "planner/solvers.py", "_clarabel", "own"),
    ("warm starts", "planner/planner.py", "_guesses", "cumulative"),
    ("merit", "planner/scvx.py", "evaluate", "cumulative"),
    ("assembly", "planner/conic.py", "assemble", "cumulative"),
    ("discretisation", "planner/discretisation.py", "discretise", "cumulative"),
    ("correction", "planner/correction.py", "dynamics_correction", "cumulative"),
)


def part_times(stats: pstats.Stats) -> tuple[float, dict[str, float]]:
    """The planning calls' total time and each part's (s), from ``stats``."""
    table = stats.stats  # {(file, line, function): (calls, primitive, own, cumulative, callers)}

    def seconds(file_end: str, function: str, kind: str) -> float:
        return sum(own if kind == "own" else cumulative
                   for (file, _, name), (_, _, own, cumulative, _) in table.items()
                   if file.replace("\\", "/").endswith(file_end) and name == function)

    total = seconds("planner/planner.py", "plan", "cumulative")
    return total, {part: seconds(file_end, function, kind)
                   for part, file_end, function, kind in PARTS}


def main(argv: Sequence[str] | None = None) -> int:
    from planner.planner import Planner
    from planner.planner_bench import SUITES

    suites = {suite.name: suite for suite in SUITES}
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", default="parallel_kerb_rs", choices=list(suites),
                        help="a suite of python -m planner bench")
    parser.add_argument("--seeds", type=int, default=30, help="seeds 0..N-1 are planned")
    parser.add_argument("--top", type=int, default=15,
                        help="functions listed by their own time (0: none)")
    args = parser.parse_args(argv)
    if args.seeds < 1 or args.top < 0:
        parser.error("--seeds must be >= 1 and --top >= 0")
    suite = suites[args.suite]
    planner = Planner(suite.planner_settings())
    scenes = [suite.make(seed) for seed in range(args.seeds)]
    planner.plan(scenes[0])  # warm-up: imports and first calls
    profile = cProfile.Profile()
    profile.enable()
    converged = sum(planner.plan(scene).status == "converged" for scene in scenes)
    profile.disable()
    total, parts = part_times(pstats.Stats(profile))
    print(f"{args.suite}: {args.seeds} plans ({converged} converged), "
          f"{1e3 * total / args.seeds:.1f} ms a plan under the profiler")
    print("| part | ms a plan | share |\n|---|---|---|")
    for part, seconds in parts.items():
        print(f"| {part} | {1e3 * seconds / args.seeds:.1f} | {seconds / total:.0%} |")
    if args.top:
        print()
        pstats.Stats(profile, stream=sys.stdout).sort_stats("tottime").print_stats(args.top)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
