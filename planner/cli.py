"""Command line: ``python -m planner plan | figures | bench``."""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import math
import os
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from tqdm import tqdm

from park_env.scenario import Scenario, ScenarioError
from park_env.scenario_io import load_scenario
from park_env.scenes import SCENES, make_scene
from planner.model import MODEL_CHOICES
from planner.planner import Planner
from planner.result import Plan
from planner.settings import PlannerSettings


def load_any(spec: str) -> Scenario:
    """A scenario from a JSON file, a TPCAP CSV file, or a built-in scene: ``NAME`` (its
    default instance) or ``NAME:SEED`` (a seeded draw)."""
    path = Path(spec)
    if path.suffix.lower() in (".json", ".csv"):
        return load_scenario(path, validate=False)  # the planner reports bad input itself
    name, _, seed = spec.partition(":")
    if name in SCENES and (not seed or seed.isdigit()):
        return make_scene(name, int(seed) if seed else None)
    raise ScenarioError("scenario", f"{spec!r} is neither a .json/.csv file nor a scene "
                        f"NAME or NAME:SEED ({', '.join(SCENES)})")


def _expand(specs: list[str]) -> list[str]:
    out: list[str] = []
    for spec in specs:
        path = Path(spec)
        if path.is_dir():
            out += sorted(str(p) for p in path.iterdir() if p.suffix.lower() in (".json", ".csv"))
        else:
            out.append(spec)
    return out


def _name(spec: str) -> str:
    path = Path(spec)
    return path.stem if path.suffix else spec


def _write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a
    rename, so that a reader never sees half a file and a failed write loses nothing."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as handle:
            handle.write(text)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _failure(path: Path, write: Callable[..., None], *args: Any) -> str:
    """Run ``write(*args)``, which writes ``path``: ``""``, or why it failed in one line."""
    try:
        write(*args)
    except OSError as error:
        return f"cannot write {path}: {error.strerror or error}"
    return ""


def _write_plan(plan: Plan, scenario: Scenario | None, out: Path, plot: Path | None) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    data = plan.to_dict()
    if scenario is not None and scenario.origin != (0.0, 0.0):
        data["origin"] = list(scenario.origin)  # add to x, y for the file's own frame
    _write_atomic(out, json.dumps(data))
    if plot is not None and scenario is not None:
        from planner.plotting import plan_figure

        plot.parent.mkdir(parents=True, exist_ok=True)
        fig = plan_figure(scenario, plan)
        fig.savefig(plot, dpi=120)


def _unique_names(specs: list[str]) -> list[str]:
    """Output names from the specs' file names; a name seen before gets ``-2``, ``-3`` ...
    so that no output overwrites another."""
    names: list[str] = []
    for spec in specs:
        base = _name(spec)
        name, k = base, 1
        while name in names:
            k += 1
            name = f"{base}-{k}"
        names.append(name)
    return names


def _limits_text(plan: Plan) -> str:
    """The limit check in a few words: ``within limits`` or what is exceeded."""
    if plan.limits is None:
        return "limits not checked"
    if plan.limits.ok:
        return "within the vehicle's limits"
    return "exceeds " + ", ".join(plan.limits.violations)


#: ``--first-gear``'s choices, as ``PlannerSettings.first_direction``.
FIRST_GEARS: dict[str, int | None] = {"any": None, "forward": 1, "reverse": -1}


def cmd_plan(args: argparse.Namespace) -> int:
    try:
        settings = PlannerSettings(init=args.init, backend=args.backend, solver=args.solver,
                                   sections=args.sections, nodes_per_section=args.nodes,
                                   time_budget_s=args.time_budget, model=args.model,
                                   polish=args.polish, lazy_rows=args.lazy_rows,
                                   first_direction=FIRST_GEARS[args.first_gear])
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    planner = Planner(settings)
    specs = _expand(args.scenario)
    if not specs:
        print("no scenario files found", file=sys.stderr)
        return 2
    many = len(specs) > 1 or Path(args.scenario[0]).is_dir()
    out = Path(args.out)
    if many and out.exists() and not out.is_dir():
        print(f"error: --out {out} is a file; several scenarios need a folder", file=sys.stderr)
        return 2
    if not many and out.is_dir():
        print(f"error: --out {out} is a folder; one scenario needs a PLAN.json path",
              file=sys.stderr)
        return 2

    def run(spec: str) -> tuple[Plan, Scenario | None]:
        try:
            scenario = load_any(spec)
        except (ScenarioError, OSError) as error:
            return Plan("bad_input", str(error), _name(spec)), None
        except Exception as error:  # a batch goes on past any one bad file
            return Plan("bad_input", f"{type(error).__name__}: {error}", _name(spec)), None
        return planner.plan(scenario), scenario

    if not many:
        plan, scenario = run(specs[0])
        plot = Path(args.plot) if args.plot else None
        failed = _failure(out, _write_plan, plan, scenario, out, plot)
        if failed:
            print(f"error: {failed}", file=sys.stderr)
            return 2
        print(f"{plan.scenario_name}: {plan.status} ({plan.reason}); {plan.model or '-'} "
              f"model, {len(plan.iterations)} iterations, {plan.timings.total_s * 1e3:.0f} ms, "
              f"{plan.path_length_m:.2f} m, {plan.cusps} cusps, {_limits_text(plan)} -> {out}")
        return 0 if plan.converged else 1

    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        print(f"error: cannot make {out}: {error.strerror or error}", file=sys.stderr)
        return 2
    summary = []
    for spec, name in zip(tqdm(specs, desc="planning", unit="scene"), _unique_names(specs),
                          strict=True):
        plan, scenario = run(spec)
        plot = out / f"{name}.png" if args.plot else None
        path = out / f"{name}.json"
        failed = _failure(path, _write_plan, plan, scenario, path, plot)
        length = plan.path_length_m
        summary.append({"name": name, "file": spec, "status": plan.status,
                        "reason": plan.reason + (f"; {failed}" if failed else ""),
                        "iterations": len(plan.iterations),
                        "planning_time_s": plan.timings.total_s,
                        "path_length_m": length if math.isfinite(length) else None,
                        "cusps": plan.cusps, "model": plan.model,
                        "limits_ok": plan.limits.ok if plan.limits is not None else None})
    path = out / "summary.json"
    failed = _failure(path, _write_atomic, path, json.dumps(summary, indent=2))
    ok = sum(s["status"] == "converged" for s in summary)
    print(f"{ok}/{len(summary)} converged -> {out}")
    if failed:
        print(f"error: {failed}", file=sys.stderr)
        return 2
    return 0 if ok == len(summary) else 1


def _settings_object(text: str) -> dict[str, Any]:
    """A JSON object of PlannerSettings fields (argparse type)."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as error:
        raise argparse.ArgumentTypeError(f"not JSON: {error}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"not a JSON object: {text}")
    try:
        PlannerSettings(**value)
    except (TypeError, ValueError) as error:
        raise argparse.ArgumentTypeError(f"not planner settings: {error}") from None
    return value


def _bench(args: argparse.Namespace) -> int:
    if args.suite == "planner":
        from planner import planner_bench

        args.out = args.out or "out/bench"
        return planner_bench.main(args)
    from planner import tpcap_bench

    return tpcap_bench.main(args)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m planner", description=__doc__)
    verbose = argparse.ArgumentParser(add_help=False)
    verbose.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS,
                         help="log the iteration table of every SCvx run")
    parser.add_argument("-v", "--verbose", action="store_true",
                        help="log the iteration table of every SCvx run")
    sub = parser.add_subparsers(dest="command", required=True)
    formatter = argparse.ArgumentDefaultsHelpFormatter

    p = sub.add_parser("plan", help="plan one or more scenarios", parents=[verbose],
                       formatter_class=formatter)
    p.add_argument("scenario", nargs="+", help="scenario JSON, TPCAP CSV, scene name, or folder")
    p.add_argument("--out", required=True, help="PLAN.json (one scenario) or a folder (several)")
    p.add_argument("--init", choices=("linear", "rs"), default="rs",
                   help="first guess: straight lines (the paper) or Reeds-Shepp")
    defaults = PlannerSettings()
    p.add_argument("--backend", choices=("direct", "cvxpy"), default=defaults.backend,
                   help="direct: the subproblem assembled with numpy, no compilation; "
                   "cvxpy: the cvxpy specification (compiles per problem shape)")
    p.add_argument("--solver", choices=("clarabel", "qoco", "ecos"), default=defaults.solver,
                   help="conic solver of the subproblems")
    p.add_argument("--model", choices=MODEL_CHOICES, default=defaults.model,
                   help="car model: kinematic (speed and curvature as controls), "
                   "rate_limited (acceleration and steering rate as controls, within the "
                   "vehicle's limits), auto (rate_limited when the vehicle has a "
                   "max_steer_rate)")
    p.add_argument("--sections", type=int, default=defaults.sections,
                   help="curve sections (cusps happen where they join)")
    p.add_argument("--nodes", type=int, default=defaults.nodes_per_section,
                   help="nodes per section")
    p.add_argument("--time-budget", type=float, default=defaults.time_budget_s,
                   help="safety net, seconds per scenario (plans never depend on it unless "
                   "it fires, which the status says)")
    p.add_argument("--polish", type=float, default=defaults.polish, metavar="FACTOR",
                   help="solve the first converged plan once more with FACTOR times the "
                   "nodes (e.g. 1.5) and keep the shorter; 0: off")
    p.add_argument("--lazy-rows", action=argparse.BooleanOptionalAction,
                   default=defaults.lazy_rows,
                   help="solve each subproblem first with the path rows nearest to binding "
                   "(faster); --no-lazy-rows: with every row that can bind at once (plans "
                   "a little shorter)")
    p.add_argument("--first-gear", choices=tuple(FIRST_GEARS), default="any",
                   help="the gear the plan begins in: that of a car already moving, which "
                   "then drives on rather than braking to turn back")
    p.add_argument("--plot", help="PNG picture of the plan (with several scenarios: any "
                   "value writes NAME.png beside each NAME.json)")
    p.set_defaults(func=cmd_plan)

    f = sub.add_parser("figures", help="the paper's figures from real runs",
                       formatter_class=formatter)
    f.add_argument("outdir", help="folder for the PNG figures")
    f.set_defaults(func=lambda a: __import__("planner.figures", fromlist=["main"]).main(a))

    b = sub.add_parser("bench", help="timing and quality table over seeded scenes, or "
                       "against OMPL on TPCAP cases or lots (--suite)", formatter_class=formatter)
    b.add_argument("--suite", choices=("planner", "tpcap", "lot"), default="planner",
                   help="planner: this planner's suites of seeded scenes (--suites); tpcap: "
                   "the TPCAP cases of --tpcap DIR, and lot: --seeds lot scenes, each planned "
                   "cold in a fresh process beside OMPL RRT-Connect and BIT* (needs ompl)")
    b.add_argument("--tpcap", metavar="DIR", help="folder of TPCAP CaseN.csv (--suite tpcap)")
    b.add_argument("--figures", metavar="DIR", help="one PNG per case (--suite tpcap "
                   "default: docs/figures/tpcap; --suite lot: none)")
    b.add_argument("--peer-seed", type=int, default=1, help="OMPL's random seed (>= 1)")
    b.add_argument("--polish", type=float, metavar="FACTOR",
                   help="this planner's --polish in the tpcap and lot suites (0: off; "
                   "default: 1.5 for tpcap, scored on path length, 0 for lot)")
    b.add_argument("--lazy-rows", action=argparse.BooleanOptionalAction, default=None,
                   help="this planner's --lazy-rows in the tpcap and lot suites (default: "
                   "off for tpcap, scored on path length, on for lot)")
    b.add_argument("--seeds", type=int, default=200, help="seeded scenes per suite")
    b.add_argument("--out", help="folder for bench.md and bench.json (default: out/bench; "
                   "tpcap: benchmarks/results/tpcap_bench; lot: benchmarks/results/lot_bench)")
    b.add_argument("--quick", action="store_true", help="10 seeds per suite (CI smoke)")
    b.add_argument("--workers", type=int, default=0, help="processes (0 = all cores)")
    b.add_argument("--suites", nargs="*", help="only these suites (default: all)")
    b.add_argument("--fresh-seeds", type=int, default=20,
                   help="seeds per scene timed in fresh processes (bay, parallel, "
                   "paper_reverse); 0 skips them")
    b.add_argument("--load", type=int, default=0,
                   help="extra processes kept busy during the run (a loaded machine)")
    b.add_argument("--planner", type=_settings_object, default={}, metavar="JSON",
                   help="PlannerSettings fields set in every suite (--suite planner), e.g. "
                   "'{\"stall_steps\": 0}'")
    b.add_argument("--compare", nargs=2, metavar=("A.json", "B.json"),
                   help="instead of running: list the cases whose status or path length "
                   "differ between two bench.json files")
    b.set_defaults(func=_bench)

    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING,
                        format="%(name)s: %(message)s")
    for noisy in ("cvxpy", "matplotlib", "PIL"):
        logging.getLogger(noisy).setLevel(logging.WARNING)
    return int(args.func(args))
