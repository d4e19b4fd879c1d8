"""``python -m agents <command> [options]``: every agents command behind one entry point.

    python -m agents demo out/demo
    python -m agents evaluate --env ParkEnv/Bay-v0 --episodes 20
    python -m agents pool report_a.json report_b.json
    python -m agents collect --env ParkEnv/Bay-v0 --episodes 100 --out park/bay-expert-v0
    python -m agents train-rl --algo tqc --env parking-v0 --steps 100000 --out out/rl
    python -m agents train-bc --dataset park/bay-expert-v0 --out out/bc
    python -m agents dagger --env parking-v0 --rounds 5 --episodes 100 --out out/dagger
    python -m agents ensemble --out out/ensemble out/fit0 out/fit1 out/fit2
    python -m agents benchmark --quick --out out/benchmark_quick

``python -m agents <command> --help`` describes each; ``python -m agents.<command>``
(with ``_`` for ``-``) runs the same.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence

#: Command -> (module whose ``main(argv)`` runs it, one line about it).
COMMANDS = {
    "demo": ("agents.demo", "the planner's figures and the expert's recorded episodes"),
    "evaluate": ("agents.evaluation.evaluate", "a policy on seeded episodes: report, video"),
    "pool": ("agents.evaluation.pool", "one summary, with intervals, of several evaluations"),
    "collect": ("agents.learning.collect", "expert rollouts as a Minari dataset"),
    "train-rl": ("agents.learning.train_rl", "the SB3 SAC / TQC + HER baseline"),
    "train-bc": ("agents.learning.train_bc", "behaviour cloning from a Minari dataset"),
    "dagger": ("agents.learning.dagger", "DAgger: the learner drives, the expert labels"),
    "ensemble": ("agents.policies.ensemble", "several fits voting as one policy (a folder)"),
    "benchmark": ("agents.benchmark.run", "every method on the same seeded episodes"),
}


def usage() -> str:
    """The command list."""
    width = max(len(c) for c in COMMANDS)
    lines = ["usage: python -m agents <command> [options]", "", "commands:"]
    lines += [f"  {name:<{width}}  {about}" for name, (_, about) in COMMANDS.items()]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        print(usage())
        return 0 if args else 2
    command = args[0].replace("_", "-")
    if command not in COMMANDS:
        print(f"unknown command {args[0]!r}\n\n{usage()}", file=sys.stderr)
        return 2
    module = importlib.import_module(COMMANDS[command][0])  # only the command's imports
    return int(module.main(args[1:]) or 0)


if __name__ == "__main__":
    raise SystemExit(main())
