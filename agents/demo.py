"""``python -m agents.demo [OUT]``: the project's main job, end to end.

1. The planner's figures (``python -m planner figures OUT/figures``): the paper's
   figures from real runs and the whole car planned into a bay and a parallel gap.
2. The planner as an expert driving cars: the paper's reverse and parallel parking
   scenes in park_env and one episode of highway-env's ``parking-v0``, each evaluated
   and recorded as a GIF (``python -m agents.evaluate ... --video``) in OUT/expert.
It prints a summary of each step and exits non-zero if any step failed.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from agents.common import cli
from agents.evaluation import evaluate
from planner import cli as planner_cli

#: (name, env id, evaluate arguments) of the expert episodes the demo records.
EPISODES = (
    ("paper_reverse", "ParkEnv/PaperReverse-v0", ["--config", '{"randomize": false}']),
    ("paper_parallel", "ParkEnv/PaperParallel-v0", ["--config", '{"randomize": false}']),
    ("parking_v0", "parking-v0", ["--seed", "1000"]),
)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m agents.demo", description=__doc__,
                                     formatter_class=cli.HelpFormatter)
    parser.add_argument("out", nargs="?", default="out/demo", help="output folder")
    args = parser.parse_args(argv)
    out = Path(args.out)

    print("== planner figures")
    status = planner_cli.main(["figures", str(out / "figures")])
    for name, env_id, extra in EPISODES:
        print(f"== expert: {env_id}")
        status |= evaluate.main(["--policy", "expert", "--env", env_id, "--episodes", "1",
                                 "--quiet", "--video", str(out / "expert" / f"{name}.gif"),
                                 "--json", str(out / "expert" / f"{name}.json"), *extra])
    print(f"demo -> {out} ({'ok' if status == 0 else 'some step failed'})")
    return 0 if status == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
