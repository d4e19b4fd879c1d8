"""``python -m agents pool REPORT.json ...``: one summary of several evaluations of one
policy, with intervals.

Two sets of 200 seeds of the same policy are 400 episodes: their pooled rates, and the
95 % intervals on them (:func:`~agents.evaluation.summary.rate_interval`), say more than
either set alone. The reports (``agents.evaluate --json``) must evaluate the same model
file (its ``policy_sha256``; ``--same-policy`` vouches for reports written before reports
held it) the same way (env, config, symmetrising, observation, perturbations, end of an episode)
on disjoint seeds; anything else is refused, so no episode counts twice and no two
policies are mixed.

    python -m agents pool benchmarks/results/symmetrised/dagger_parking_cars_seeds3000000.json \\
        benchmarks/results/symmetrised/dagger_parking_cars_seeds4000000.json [--json OUT]
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from agents.common.provenance import write_json
from agents.evaluation.rollout import EpisodeResult, episode_from_record
from agents.evaluation.summary import CONFIDENCE, rate_text, summarise

#: Report entries that must agree for two reports to be pooled (and the model: see
#: :func:`pool`).
SAME = ("env", "config", "symmetrised", "observation", "perturbations", "stop_at_success")


class PoolError(ValueError):
    """The reports cannot be pooled (the message says why)."""


def _entry(report: dict[str, Any], key: str) -> Any:
    """A report's ``key``; ``symmetrised`` is False in reports written before it existed."""
    return report.get(key, False) if key == "symmetrised" else report.get(key)


def pool(reports: Sequence[dict[str, Any]], same_policy: bool = False) -> dict[str, Any]:
    """The summary of every episode of ``reports`` (``summarise``'s fields, intervals
    included), with the entries they share and each report's seed range.

    The reports evaluated one policy when they name the same model file's bytes
    (``policy_sha256``). A report written before reports held that hash names only a
    path, and a path may have held another model then, so such reports pool only with
    ``same_policy`` (the caller vouches for it; ``policy_identity`` records which).

    Raises:
        PoolError: no reports, reports of different evaluations or policies, a report
            without the model's hash and no ``same_policy``, or a seed in two reports.
    """
    if not reports:
        raise PoolError("no reports to pool")
    first = reports[0]
    hashed = all(r.get("policy_sha256") for r in reports)
    for report in reports[1:]:
        differ = [key for key in SAME if _entry(report, key) != _entry(first, key)]
        if hashed and report["policy_sha256"] != first["policy_sha256"]:
            differ.append("policy: another model file")
        if differ:
            raise PoolError(f"the reports evaluate differently ({', '.join(differ)}): "
                            "only evaluations of one policy, made the same way, pool")
    if not hashed and not same_policy:
        raise PoolError("a report holds no policy_sha256 (written before reports recorded "
                        "the model's hash), so nothing shows that the reports evaluated one "
                        "model: pass --same-policy if you know they did")
    seen: set[int] = set()
    episodes: list[EpisodeResult] = []
    for report in reports:
        mine = [episode_from_record(row) for row in report["per_episode"]]
        twice = seen & {e.seed for e in mine}
        if twice:
            raise PoolError(f"seed {min(twice)} is in two reports: an episode would count twice")
        seen |= {e.seed for e in mine}
        episodes += mine
    pooled = summarise(episodes).to_report()
    pooled.update({key: _entry(first, key) for key in SAME})
    pooled.update({"policy": first.get("policy"),
                   "policy_sha256": first["policy_sha256"] if hashed else None,
                   "policy_identity": "its sha256" if hashed else "vouched by --same-policy",
                   "seed_ranges": [[r["seed"], r["seed"] + r["episodes"] - 1] for r in reports],
                   "confidence": CONFIDENCE})
    return pooled


def format_pooled(pooled: dict[str, Any]) -> str:
    """Two lines for the terminal."""
    seeds = ", ".join(f"{a}..{b}" for a, b in pooled["seed_ranges"])
    return (f"{pooled['policy']} on {pooled['env']} config={json.dumps(pooled['config'])}: "
            f"{pooled['episodes']} episodes (seeds {seeds})\n"
            f"  success {rate_text(pooled, 'success')}   crashes {rate_text(pooled, 'crash')}"
            f"   ({100 * pooled['confidence']:.0f} % Wilson intervals; one model file, "
            f"{pooled['policy_identity']})")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m agents pool",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("reports", nargs="+", type=Path, help="agents.evaluate --json reports")
    parser.add_argument("--json", type=Path, help="write the pooled summary here")
    parser.add_argument("--same-policy", action="store_true",
                        help="vouch that reports without the model's hash (written before "
                             "reports recorded it) evaluated one model file")
    args = parser.parse_args(argv)
    try:
        reports = [json.loads(path.read_text()) for path in args.reports]
        pooled = pool(reports, same_policy=args.same_policy)
    except KeyError as missing:
        parser.exit(2, f"python -m agents pool: error: not an agents evaluate report "
                       f"(no {missing} entry)\n")
    except (OSError, json.JSONDecodeError, PoolError) as error:
        parser.exit(2, f"python -m agents pool: error: {error}\n")
    print(format_pooled(pooled))
    if args.json is not None:
        write_json(args.json, pooled)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
