"""``python -m planner bench --suite tpcap|lot``: this planner against OMPL peers, case by case.

Suites:

* ``tpcap``: every TPCAP case CSV of a folder (``--tpcap DIR``; ``Case1.csv`` ... in
  numeric order), loaded re-centred with the TPCAP car and the footprint model;
* ``lot``: ``--seeds N`` seeded draws of the ``lot`` scene family (``make_scene("lot",
  seed)``, seeds 0 ... N-1).

Each case, in one run:

* **this planner, cold**: ``python -m planner plan CASE --out PLAN.json`` in a fresh
  process, so nothing is warm (imports, caches). Reported: the plan's
  ``planning_time_s`` (the planning call) and ``process_s`` (the wall time of the whole
  process: interpreter start, imports, loading, planning, writing), its status, path
  length and cusps; **verified**: converged, its dense trajectory clear by
  :meth:`park_env.geometry.CollisionChecker.path_collides` (between its samples too;
  checked here, not taken from the plan), and within 1 cm of the goal; and the **rate limits**
  (:func:`planner.limits.check_limits` on the dense trajectory against the vehicle's
  speed, acceleration, steering and steering-rate limits) of every plan;
* **OMPL RRT-Connect** (first solution, simplified) and **BIT*** (2 s of CPU time) from
  :mod:`planner.peers.ompl_peer`: found, time, length, verified on their dense paths
  (geometric paths have no time profile, so the rate limits do not apply to them).

The summary counts successes, gives the median and largest times, and how often this
planner's path is no longer than BIT*'s where both are verified. Written under ``--out``:
``bench.json`` (every case) and ``bench.md`` (the table); for TPCAP, one picture per
case (the scene, this planner's path with the car outline at a few poses, BIT*'s path)
under ``--figures``. Ctrl-C stops after the current step and writes the cases done.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, replace
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from park_env.geometry import CollisionChecker
from park_env.scenario import Scenario, ScenarioError
from park_env.scenario_io import load_scenario
from park_env.scenes import SCENES, make_scene
from planner.limits import check_limits
from planner.peers.ompl_peer import (
    BIT_STAR,
    RRT_CONNECT,
    OmplMissingError,
    PeerResult,
    PeerSettings,
    ompl_available,
    plan_with_ompl,
)
from planner.result import Plan, Trajectory

#: Largest distance (m) of a plan's end from the goal that counts as reaching it.
GOAL_TOLERANCE_M = 0.01
#: Default output folders of the two suites and of the TPCAP pictures.
DEFAULT_OUT = {"tpcap": Path("benchmarks/results/tpcap_bench"),
               "lot": Path("benchmarks/results/lot_bench")}
DEFAULT_FIGURES = Path("docs/figures/tpcap")
#: A path at most this much longer than BIT*'s (m) is reported as a tie: the plans reach
#: the goal to within 1 cm, and BIT*'s length is the exact Reeds-Shepp one.
LENGTH_TIE_M = 0.01
#: The scene family of the ``lot`` suite.
LOT_SCENE = "lot"
#: Car outlines drawn along this planner's path in a case picture.
OUTLINES_PER_PICTURE = 6


@dataclass(frozen=True)
class BenchCase:
    """One case: its name, and the scenario spec ``python -m planner plan`` takes (a
    TPCAP CSV path or ``NAME:SEED``)."""

    name: str
    spec: str

    def load(self) -> Scenario:
        """The case's scenario as ``python -m planner plan`` reads it (a CSV file
        unvalidated, the planner reports bad input itself; a scene by name and seed).

        Raises:
            ScenarioError: the file cannot be read; ValueError: no such scene.
        """
        if self.spec.lower().endswith(".csv"):
            return load_scenario(self.spec, validate=False)
        name, _, seed = self.spec.partition(":")
        return make_scene(name, int(seed) if seed else None)


#: This planner's ``--polish`` and ``--lazy-rows`` per suite unless given: TPCAP is scored
#: on path length (lazy rows make plans a little faster and a little longer).
DEFAULT_POLISH = {"tpcap": 1.5, "lot": 0.0}
DEFAULT_LAZY_ROWS = {"tpcap": False, "lot": True}


@dataclass(frozen=True)
class BenchSettings:
    """How a peer bench runs.

    Attributes:
        rrt_connect, bit_star: the two OMPL peers' settings.
        plan_timeout_s: a planner process still running after this long (s) is killed and
            its case reported as ``"timeout"`` (a guard against a hung process; the
            planner's own time budget ends it far sooner).
        polish: this planner's ``--polish`` factor (0: off; see
            ``PlannerSettings.polish``).
        lazy_rows: this planner's ``--lazy-rows`` (see ``PlannerSettings.lazy_rows``).
    """

    rrt_connect: PeerSettings = RRT_CONNECT
    bit_star: PeerSettings = BIT_STAR
    plan_timeout_s: float = 300.0
    polish: float = 0.0
    lazy_rows: bool = True


def _case_number(path: Path) -> tuple[int, str]:
    digits = re.findall(r"\d+", path.stem)
    return (int(digits[-1]) if digits else -1, path.stem)


def tpcap_cases(folder: Path) -> list[BenchCase]:
    """The TPCAP case CSVs of ``folder``, in numeric order (Case2 before Case10).

    Raises:
        ValueError: ``folder`` is not a folder or holds no ``.csv`` file.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"--tpcap {folder}: not a folder")
    files = sorted((p for p in folder.iterdir() if p.suffix.lower() == ".csv"), key=_case_number)
    if not files:
        raise ValueError(f"--tpcap {folder}: no .csv case files in it")
    return [BenchCase(p.stem, str(p)) for p in files]


def scene_cases(scene: str, seeds: int) -> list[BenchCase]:
    """Seeds 0 ... ``seeds`` - 1 of a built-in scene family."""
    if seeds < 1:
        raise ValueError(f"--seeds must be at least 1, got {seeds}")
    return [BenchCase(f"{scene}:{seed}", f"{scene}:{seed}") for seed in range(seeds)]


def plan_in_fresh_process(case: BenchCase, folder: Path, timeout_s: float,
                          polish: float = 0.0, lazy_rows: bool = True) -> tuple[dict, dict]:
    """Run ``python -m planner plan`` on the case in a new interpreter.

    Returns:
        The process record (exit code, ``process_s`` wall time in s, stderr's last line
        when it failed) and the plan JSON (empty when none was written).
    """
    out = folder / f"{re.sub(r'[^A-Za-z0-9_.-]', '_', case.name)}.json"
    env = os.environ | {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    t0 = time.perf_counter()
    try:
        done = subprocess.run([sys.executable, "-m", "planner", "plan", case.spec, "--out",
                               str(out), "--polish", str(polish),
                               "--lazy-rows" if lazy_rows else "--no-lazy-rows"],
                              capture_output=True,
                              text=True, env=env, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return {"exit": None, "process_s": time.perf_counter() - t0, "error": "timeout"}, {}
    process = {"exit": done.returncode, "process_s": time.perf_counter() - t0}
    if done.returncode not in (0, 1):
        lines = done.stderr.strip().splitlines()
        process["error"] = lines[-1] if lines else f"exit {done.returncode}"
    plan = json.loads(out.read_text()) if out.exists() else {}
    return process, plan


def trajectory_of(plan: dict) -> Trajectory | None:
    """The dense trajectory of a plan JSON (scenario frame), or None."""
    data = plan.get("trajectory")
    if not data:
        return None
    arrays = {k: np.asarray(v, dtype=float) for k, v in data.items()}
    arrays["section"] = arrays["section"].astype(int)
    return Trajectory(**arrays)


def assess_plan(plan: dict, process: dict, scenario: Scenario) -> dict:
    """This planner's record of one case: status and times, and the dense collision
    check, goal distance and rate limits measured here on the plan's trajectory."""
    traj = trajectory_of(plan)
    row: dict[str, Any] = {
        "status": plan.get("status", process.get("error", "no output")),
        "reason": plan.get("reason", ""), "exit": process["exit"],
        "planning_time_s": plan.get("planning_time_s", math.nan),
        "process_s": process["process_s"], "iterations": plan.get("iterations", 0),
        "path_length_m": plan.get("path_length_m") or math.nan, "cusps": plan.get("cusps", 0),
        "collision_free": False, "goal_error_m": math.nan, "limits": None,
        "within_limits": False,
    }
    if traj is not None and len(traj.t):
        poses = traj.poses
        row["collision_free"] = not bool(CollisionChecker(scenario).path_collides(poses).any())
        row["goal_error_m"] = float(math.hypot(poses[-1, 0] - scenario.goal[0],
                                               poses[-1, 1] - scenario.goal[1]))
        limits = check_limits(traj.t, traj.v, traj.steer, scenario.vehicle)
        row["limits"] = limits.to_dict()
        row["within_limits"] = limits.ok
    row["verified"] = bool(row["status"] == "converged" and row["collision_free"]
                           and row["goal_error_m"] <= GOAL_TOLERANCE_M)
    return row


def run_peer(scenario: Scenario, settings: PeerSettings) -> PeerResult | dict:
    """One OMPL peer on the scenario; a refusal (start or goal outside its bounds) comes
    back as a record with the reason."""
    try:
        return plan_with_ompl(scenario, settings)
    except ValueError as error:
        return {"planner": settings.planner, "found": False, "status": f"refused: {error}",
                "time_s": math.nan, "solve_s": math.nan, "cpu_s": math.nan, "length_m": None,
                "raw_length_m": None, "cusps": 0, "verified": False}


def _peer_dict(result: PeerResult | dict) -> dict:
    return result.to_dict() if isinstance(result, PeerResult) else dict(result)


def _length(value: float | None) -> float:
    return math.nan if value is None else float(value)


def length_excess(ours: dict, bit_star: dict) -> float | None:
    """How much longer this planner's path is than BIT*'s (m; negative: shorter); None
    unless both are verified."""
    if not (ours["verified"] and bit_star["verified"]):
        return None
    return float(ours["path_length_m"] - _length(bit_star["length_m"]))


def case_picture(scenario: Scenario, plan: dict, bit_star: PeerResult | dict, path: Path,
                 ours: dict) -> None:
    """The scene, this planner's path with the car outline at a few poses, and BIT*'s
    path (dashed), saved as a PNG."""
    import matplotlib.pyplot as plt

    from planner.plotting import draw_plan, draw_scenario

    fig, ax = plt.subplots(figsize=(8, 6))
    draw_scenario(ax, scenario)
    traj = trajectory_of(plan)
    if traj is not None and plan.get("status"):
        record = Plan(plan["status"], plan.get("reason", ""), scenario.name, trajectory=traj)
        draw_plan(ax, scenario, record,
                  footprints_every=max(1, len(traj.t) // OUTLINES_PER_PICTURE))
    if isinstance(bit_star, PeerResult) and bit_star.found:
        ax.plot(bit_star.poses[:, 0], bit_star.poses[:, 1], "k--", lw=1.2,
                label=f"BIT* (2 s), {bit_star.length_m:.2f} m")
    if scenario.bounds is not None:
        x0, y0, x1, y1 = scenario.bounds
        ax.set_xlim(x0 - 1.0, x1 + 1.0)
        ax.set_ylim(y0 - 1.0, y1 + 1.0)
    bit = _peer_dict(bit_star)
    ax.set_title(f"{scenario.name}: ours {ours['status']}"
                 f"{' (verified)' if ours['verified'] else ''}, "
                 f"{ours['path_length_m']:.2f} m, {ours['cusps']} cusps, "
                 f"{ours['planning_time_s']:.2f} s; BIT* "
                 + (f"{_length(bit['length_m']):.2f} m" if bit["found"] else "no path"),
                 fontsize=9)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_case(case: BenchCase, scenario: Scenario, settings: BenchSettings, folder: Path,
             figures: Path | None) -> dict:
    """One case (``scenario`` is ``case.spec`` loaded): this planner cold in a fresh
    process, then the two OMPL peers."""
    process, plan = plan_in_fresh_process(case, folder, settings.plan_timeout_s,
                                          settings.polish, settings.lazy_rows)
    ours = assess_plan(plan, process, scenario)
    rrt = run_peer(scenario, settings.rrt_connect)
    bit = run_peer(scenario, settings.bit_star)
    row = {"case": case.name, "ours": ours, "rrt_connect": _peer_dict(rrt),
           "bit_star": _peer_dict(bit)}
    row["excess_over_bit_star_m"] = length_excess(ours, row["bit_star"])
    if figures is not None:
        case_picture(scenario, plan, bit, figures / f"{case.name}.png", ours)
    return row


def _stats(values: list[float]) -> dict:
    finite = [v for v in values if math.isfinite(v)]
    return {"median": float(np.median(finite)) if finite else math.nan,
            "max": float(np.max(finite)) if finite else math.nan}


def summarise(rows: list[dict]) -> dict:
    """Counts and times over the cases."""
    ours = [r["ours"] for r in rows]
    summary: dict[str, Any] = {
        "cases": len(rows),
        "ours": {
            "converged": sum(o["status"] == "converged" for o in ours),
            "verified": sum(o["verified"] for o in ours),
            "verified_within_limits": sum(o["verified"] and o["within_limits"] for o in ours),
            "within_limits": sum(o["within_limits"] for o in ours),
            "planning_time_s": _stats([o["planning_time_s"] for o in ours]),
            "process_s": _stats([o["process_s"] for o in ours]),
            "statuses": {s: sum(o["status"] == s for o in ours)
                         for s in sorted({o["status"] for o in ours})},
            "limit_violations": {n: sum(n in (o["limits"] or {}).get("violations", ())
                                        for o in ours)
                                 for n in ("max_speed", "max_acceleration", "max_steer",
                                           "max_steer_rate")},
        },
    }
    for peer in ("rrt_connect", "bit_star"):
        results = [r[peer] for r in rows]
        summary[peer] = {
            "found": sum(p["found"] for p in results),
            "verified": sum(p["verified"] for p in results),
            "time_s": _stats([p["time_s"] for p in results]),
            "cpu_s": _stats([p["cpu_s"] for p in results]),
            "length_m": _stats([_length(p["length_m"]) for p in results if p["verified"]]),
        }
    both = [r for r in rows if r["excess_over_bit_star_m"] is not None]
    ratios = [r["ours"]["path_length_m"] / _length(r["bit_star"]["length_m"]) for r in both]
    summary["vs_bit_star"] = {
        "both_verified": len(both),
        "ours_no_longer": sum(r["excess_over_bit_star_m"] <= 0.0 for r in both),
        "ours_within_tie": sum(r["excess_over_bit_star_m"] <= LENGTH_TIE_M for r in both),
        "median_length_ratio": float(np.median(ratios)) if ratios else math.nan,
    }
    return summary


_LIMIT_WORDS = {"max_speed": ("speed", "m/s"), "max_acceleration": ("accel", "m/s²"),
                "max_steer": ("steer", "rad"), "max_steer_rate": ("steer rate", "rad/s")}


def _limits_cell(ours: dict) -> str:
    limits = ours["limits"]
    if limits is None:
        return "–"
    if not limits["violations"]:
        return "ok"
    return ", ".join(f"{_LIMIT_WORDS[n][0]} {limits[n]:.3g} {_LIMIT_WORDS[n][1]}"
                     for n in limits["violations"])


def _num(value: float | None, digits: int = 2) -> str:
    value = _length(value)
    return "–" if not math.isfinite(value) else f"{value:.{digits}f}"


def _versus(excess: float | None) -> str:
    if excess is None:
        return "–"
    if excess <= 0.0:
        return "yes"
    return f"tie (+{excess * 1e3:.1f} mm)" if excess <= LENGTH_TIE_M else "no"


def _peer_cell(peer: dict) -> str:
    if not peer["found"]:
        return f"no ({peer['status']})"
    return ("yes" if peer["verified"] else "found, not verified") + (
        f" | {_num(peer['length_m'])} | {_num(peer['time_s'])}")


def markdown(rows: list[dict], summary: dict, meta: dict) -> str:
    """The per-case table and the summary in Markdown."""
    head = ("| case | ours: status | verified | rate limits | length m | cusps | plan s | "
            "process s | RRT-Connect | length m | s | BIT* (2 s) | length m | s | "
            "ours <= BIT* |\n" + "|---" * 15 + "|\n")
    lines = []
    for r in rows:
        o = r["ours"]
        peers = []
        for name in ("rrt_connect", "bit_star"):
            cell = _peer_cell(r[name])
            peers.append(cell if " | " in cell else f"{cell} | – | –")
        excess = r["excess_over_bit_star_m"]
        lines.append(
            f"| {r['case']} | {o['status']} | {'yes' if o['verified'] else 'no'} | "
            f"{_limits_cell(o)} | {_num(o['path_length_m'])} | {o['cusps']} | "
            f"{_num(o['planning_time_s'])} | {_num(o['process_s'])} | {peers[0]} | "
            f"{peers[1]} | {_versus(excess)} |")
    s, n = summary, summary["cases"]
    o, rc, bs, vs = s["ours"], s["rrt_connect"], s["bit_star"], s["vs_bit_star"]
    text = head + "\n".join(lines) + "\n\n"
    text += (
        f"**This planner** (cold, a fresh process per case"
        f"{', --polish ' + format(meta['polish'], 'g') if meta.get('polish') else ''}"
        f"{'' if meta.get('lazy_rows', True) else ', --no-lazy-rows'}): "
        f"{o['converged']}/{n} converged, "
        f"{o['verified']}/{n} verified, {o['verified_within_limits']}/{n} verified and within "
        f"the rate limits; planning_time_s median {o['planning_time_s']['median']:.2f} s, "
        f"max {o['planning_time_s']['max']:.2f} s; whole process median "
        f"{o['process_s']['median']:.2f} s, max {o['process_s']['max']:.2f} s. "
        f"Limits exceeded (plans): "
        + ", ".join(f"{_LIMIT_WORDS[k][0]} {v}" for k, v in o["limit_violations"].items())
        + ".\n\n"
        f"**OMPL RRT-Connect** (first solution, simplified): {rc['found']}/{n} found, "
        f"{rc['verified']}/{n} verified, time median {rc['time_s']['median']:.2f} s, max "
        f"{rc['time_s']['max']:.2f} s.\n\n"
        f"**OMPL BIT*** (2 s CPU, pruning off): {bs['found']}/{n} found, {bs['verified']}/{n} "
        f"verified, search CPU max {bs['cpu_s']['max']:.2f} s, time median "
        f"{bs['time_s']['median']:.2f} s, max {bs['time_s']['max']:.2f} s.\n\n"
        f"**Ours no longer than BIT***: {vs['ours_no_longer']}/{vs['both_verified']} of the "
        f"cases both verified, {vs['ours_within_tie']}/{vs['both_verified']} counting ties "
        f"(at most {LENGTH_TIE_M * 100:.0f} cm longer); median length ours / BIT* "
        f"{_num(vs['median_length_ratio'], 3)}.\n\n"
        f"Verified: converged (peers: an exact solution), the dense path clear by "
        f"CollisionChecker.path_collides (between its samples too), within "
        f"{GOAL_TOLERANCE_M * 100:.0f} cm of the goal. plan s = "
        f"the plan's planning_time_s; process s = the wall time of `python -m planner plan` "
        f"(interpreter start and imports included). Peer times are the whole call (setup, "
        f"search, simplification, verification). OMPL {meta['ompl']}, seed "
        f"{meta['peer_seed']}, {meta['cpus']} CPU(s), {meta['wall_s']:.0f} s wall"
        f"{', INTERRUPTED' if meta['interrupted'] else ''}.\n")
    return text


def run(suite: str, cases: list[BenchCase], out: Path, figures: Path | None = None,
        settings: BenchSettings | None = None, progress: bool = True) -> dict:
    """Bench ``cases`` and write ``bench.json`` and ``bench.md`` under ``out``.

    Returns:
        ``{"meta": ..., "summary": ..., "cases": [...]}``; ``meta["interrupted"]`` is True
        when Ctrl-C ended the run early (the cases done are written).

    Raises:
        OmplMissingError: the ``ompl`` package is not installed.
    """
    if not ompl_available():
        raise OmplMissingError("the OMPL peers need the 'ompl' package: pip install "
                               "'scvx-parking[bench]' (or pip install ompl)")
    settings = settings or BenchSettings()
    scenarios = [case.load() for case in cases]  # a bad case fails before the run
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    interrupted = False
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        bar = tqdm(cases, desc=f"{suite} bench", unit="case", disable=not progress)
        try:
            for case, scenario in zip(bar, scenarios, strict=True):
                bar.set_postfix_str(case.name)
                rows.append(run_case(case, scenario, settings, Path(tmp), figures))
        except KeyboardInterrupt:
            interrupted = True
        finally:
            bar.close()
    meta = {"suite": suite, "cases": len(cases), "done": len(rows), "interrupted": interrupted,
            "ompl": metadata.version("ompl"), "peer_seed": settings.rrt_connect.seed,
            "rrt_connect": asdict(settings.rrt_connect), "bit_star": asdict(settings.bit_star),
            "polish": settings.polish, "lazy_rows": settings.lazy_rows,
            "cpus": os.cpu_count(),
            "wall_s": time.perf_counter() - t0}
    summary = summarise(rows) if rows else {}
    result = {"meta": meta, "summary": summary, "cases": rows}
    (out / "bench.json").write_text(json.dumps(result, indent=1))
    (out / "bench.md").write_text(markdown(rows, summary, meta) if rows else
                                  "No case finished.\n")
    return result


def main(args: argparse.Namespace) -> int:
    """The ``bench --suite tpcap|lot`` command. Exit 0 when the run finished with at
    least one of this planner's plans verified, 1 when none was, 2 on bad input (one
    line), 130 when interrupted (the cases done are written)."""
    try:
        settings = BenchSettings(rrt_connect=replace(RRT_CONNECT, seed=args.peer_seed),
                                 bit_star=replace(BIT_STAR, seed=args.peer_seed),
                                 polish=args.polish if args.polish is not None
                                 else DEFAULT_POLISH[args.suite],
                                 lazy_rows=args.lazy_rows if args.lazy_rows is not None
                                 else DEFAULT_LAZY_ROWS[args.suite])
        if args.suite == "tpcap":
            if not args.tpcap:
                raise ValueError("--suite tpcap needs --tpcap DIR (the folder of CaseN.csv)")
            cases = tpcap_cases(Path(args.tpcap))
            figures = Path(args.figures) if args.figures else DEFAULT_FIGURES
        else:
            if LOT_SCENE not in SCENES:
                raise ValueError(f"scene {LOT_SCENE!r} is not in this park_env (scenes: "
                                 f"{', '.join(SCENES)})")
            cases = scene_cases(LOT_SCENE, 10 if args.quick else args.seeds)
            figures = Path(args.figures) if args.figures else None
        out = Path(args.out) if args.out else DEFAULT_OUT[args.suite]
        result = run(args.suite, cases, out, figures, settings)
    except (ValueError, ScenarioError, OmplMissingError, OSError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print((out / "bench.md").read_text())
    if result["meta"]["interrupted"]:
        print(f"interrupted after {result['meta']['done']} of {len(cases)} cases -> {out}",
              file=sys.stderr)
        return 130
    return 0 if result["summary"]["ours"]["verified"] > 0 else 1
