"""Do straight-line guesses ever rescue a plan whose route-based guesses failed?

Usage::

    python benchmarks/linear_fallback.py [--tpcap DIR] [--lots 200] [--bays 100]
                                         [--kerbs 100] [--json out/linear_fallback.json]

Plans every scene with ``linear_fallback=True`` (the straight-line guesses tried after
the route-based ones, as before they were dropped) and counts the plans by status and by
the guess they came from (``Plan.init``: ``rs``, ``search`` or ``linear``). A converged
plan whose init is ``linear`` is a scene only the straight lines solved. The planner's
default (``linear_fallback=False``) returns the same converged plans for every scene
where that count is zero, since the straight lines come last.
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from tqdm import tqdm

from planner import Planner, PlannerSettings
from planner.tpcap_bench import BenchCase, scene_cases, tpcap_cases


def cases(tpcap: Path | None, lots: int, bays: int, kerbs: int) -> list[BenchCase]:
    """The TPCAP cases of ``tpcap`` (if given), then seeds 0.. of each scene family."""
    found = tpcap_cases(tpcap) if tpcap is not None else []
    for family, count in (("lot", lots), ("bay", bays), ("parallel", kerbs)):
        found += scene_cases(family, count) if count else []
    return found


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tpcap", type=Path, help="folder of TPCAP case CSVs")
    parser.add_argument("--lots", type=int, default=200)
    parser.add_argument("--bays", type=int, default=100)
    parser.add_argument("--kerbs", type=int, default=100)
    parser.add_argument("--json", type=Path, help="write the counts and plans here")
    args = parser.parse_args(argv)
    try:
        todo = cases(args.tpcap, args.lots, args.bays, args.kerbs)
    except ValueError as error:
        parser.error(str(error))
    planner = Planner(PlannerSettings(linear_fallback=True))
    plans = {}
    for case in tqdm(todo, unit="scene", file=sys.stderr):
        plan = planner.plan(case.load())
        plans[case.name] = {"status": plan.status, "init": plan.init}
    counts = collections.Counter((p["status"], p["init"]) for p in plans.values())
    only_linear = [n for n, p in plans.items() if p["status"] == "converged"
                   and p["init"] == "linear"]
    print(f"{len(plans)} scenes; by (status, init): "
          + ", ".join(f"{s} from {i}: {k}" for (s, i), k in sorted(counts.items())))
    print(f"converged only from a straight line: {len(only_linear)} {only_linear}")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"plans": plans, "only_linear": only_linear},
                                        indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
