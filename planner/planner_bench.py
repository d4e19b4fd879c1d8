"""``python -m planner bench``: timing and quality over seeded scenes.

Each suite plans the same seeded scenes with one setting. Reported per suite: success
(converged, collision-free on the dense re-simulation, ending within 1 cm of the goal;
converged also means within the limits the car model keeps), the share of successful
plans within all the vehicle's limits (speed, acceleration, steering, steering rate),
the planning time **cold** (a fresh ``Planner`` for the scene) and **warm** (the
worker's ``Planner`` that has planned other scenes before), median and p95, each
iteration split into assembly, solve, the merit's evaluation ("discretise"), the
correction and the rest, iterations, cusps, and the path length against the
Reeds-Shepp optimum (the obstacle-free lower bound).
The cold and the warm plan of a scene must be the same plan bit for bit; the bench
counts any that differ. Reference suites run the cvxpy backend, the other solvers, the
l-inf trust region, every row kept, no lazy rows and other settings changed one at a time
on the first seeds of the same scenes, each straight after its base suite's plan of the
same seed (so both see the same load).

A second table times ``python -m planner plan SCENE:SEED`` in fresh processes: the
planning call (``planning_time_s``) and the whole process, imports included.

``--load N`` keeps N extra processes spinning for the whole run (a busy machine), and
``--compare A B`` lists the cases whose status or path length differ between two runs.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from park_env.scenario import Scenario
from park_env.scenes import make_scene
from park_env.vehicle import TPCAP_CAR
from planner.planner import Planner
from planner.settings import PlannerSettings, TrustRegion
from planner.warm_start import reeds_shepp_length

GOAL_TOLERANCE_M = 0.01


def free_query(seed: int | None) -> Scenario:
    """An obstacle-free query for the TPCAP car: start at the origin, goal uniform in a
    20 m x 20 m square with a uniform heading (seed None: a fixed goal)."""
    if seed is None:
        goal = (6.0, 4.0, 1.0)
    else:
        rng = np.random.default_rng(seed)
        goal = (float(rng.uniform(-10, 10)), float(rng.uniform(-10, 10)),
                float(rng.uniform(-math.pi, math.pi)))
    return Scenario(start=(0.0, 0.0, 0.0), goal=goal, vehicle=TPCAP_CAR, name="free")


@dataclass(frozen=True)
class Suite:
    """Seeded scenes of one scene family planned with one setting.

    ``settings`` are :class:`PlannerSettings` fields; ``max_seeds`` caps the seeds of a
    reference suite (the first seeds of the run); ``reference_of`` names the suite whose
    scenes it re-plans.
    """

    name: str
    scene: str  # a park_env scene name, or "free"
    description: str
    settings: dict[str, Any] = field(default_factory=dict)
    max_seeds: int | None = None
    reference_of: str | None = None

    def make(self, seed: int | None) -> Scenario:
        if self.scene == "free":
            return free_query(seed)
        return make_scene(self.scene, seed)

    def planner_settings(self) -> PlannerSettings:
        return PlannerSettings(**self.settings)


LINEAR, TRIGGER = {"init": "linear"}, {"obstacle_form": "paper_trigger"}
SUITES = (
    Suite("reverse_trigger_linear", "paper_reverse",
          "paper reverse parking, the paper's own trigger and straight-line init",
          LINEAR | TRIGGER),
    Suite("reverse_linear", "paper_reverse", "paper reverse parking, straight-line init",
          LINEAR),
    Suite("reverse_rs", "paper_reverse", "paper reverse parking, Reeds-Shepp warm start"),
    Suite("parallel_paper_linear", "paper_parallel", "paper parallel parking, straight-line",
          LINEAR),
    Suite("parallel_paper_rs", "paper_parallel", "paper parallel parking, Reeds-Shepp"),
    Suite("bay_rs", "bay", "perpendicular bay between parked cars, whole car"),
    Suite("parallel_kerb_rs", "parallel", "parallel gap 1.35-1.6 car lengths, whole car"),
    Suite("bay_rs_kinematic", "bay", "bay_rs with the kinematic car (no acceleration or "
          "steering-rate limit)", {"model": "kinematic"}),
    Suite("parallel_kerb_rs_kinematic", "parallel", "parallel_kerb_rs with the kinematic car",
          {"model": "kinematic"}),
    Suite("free_rs", "free", "obstacle-free queries, TPCAP car"),
    Suite("lot_rs", "lot", "a parking lot, start 8-30 m away at any heading, whole car"),
    # references on the first seeds of the same scenes: the cvxpy backend, other solvers,
    # the l-inf trust region, and one setting changed each
    *(Suite(f"{base}_{tag}", scene, f"reference: {base} with {what}", extra | changes,
            max_seeds=cap, reference_of=base)
      for base, scene, extra in (("reverse_linear", "paper_reverse", LINEAR),
                                 ("bay_rs", "bay", {}), ("parallel_kerb_rs", "parallel", {}))
      for tag, what, changes, cap in (
          ("cvxpy", "the cvxpy backend (Clarabel)", {"backend": "cvxpy"}, 20),
          ("qoco", "QOCO on the direct assembly", {"solver": "qoco"}, 50),
          ("ecos", "ECOS on the direct assembly", {"solver": "ecos"}, 50),
          ("linf", "the l-inf trust region", {"trust_norm": "inf"}, 50),
          ("allrows", "every row kept (no pruning, no lazy rows)",
           {"prune_rows": False, "lazy_rows": False}, 50),
          ("eager", "every row that can bind in the first solve (no lazy rows)",
           {"lazy_rows": False}, 50),
          ("uncorrected", "no correction onto the dynamics", {"correct_defects": False}, 50),
          ("fewer_nodes", "fewer nodes (10 a section, whole car 0.75 m apart)",
           {"nodes_per_section": 10, "node_spacing_m": 0.75}, 50),
          ("no_retry", "every rejected step solved again (no correction, no halving)",
           {"trust_region": TrustRegion(second_order_correction=False, backtrack=0.0)},
           50))),
    # the paper scenes as `python -m planner plan` plans them (Reeds-Shepp warm start)
    *(Suite(f"{base}_cvxpy", scene, f"reference: {base} with the cvxpy backend (Clarabel)",
            {"backend": "cvxpy"}, max_seeds=20, reference_of=base)
      for base, scene in (("reverse_rs", "paper_reverse"),
                          ("parallel_paper_rs", "paper_parallel"))),
)


def _plan_row(suite: Suite, seed: int, plan, scenario: Scenario) -> dict:
    rs = reeds_shepp_length(np.array(scenario.start), np.array(scenario.goal),
                            scenario.vehicle.min_turning_radius)
    success = plan.converged and plan.collision_free and plan.goal_error_m <= GOAL_TOLERANCE_M
    its = plan.iterations
    return {
        "suite": suite.name, "seed": seed, "status": plan.status, "reason": plan.reason,
        "success": bool(success), "collision_free": plan.collision_free,
        "iterations": len(its), "attempts": plan.attempts,
        "total_iterations": plan.total_iterations,
        "assembly_s": sum(r.assembly_s for r in its), "solve_s": sum(r.solve_s for r in its),
        "discretise_s": sum(r.discretise_s for r in its),
        "correction_s": sum(r.correction_s for r in its),
        "iteration_wall_s": sum(r.wall_s for r in its), "build_s": plan.timings.build_s,
        "cusps": plan.cusps, "path_length_m": plan.path_length_m, "rs_length_m": rs,
        "length_ratio": plan.path_length_m / rs if rs > 0 else math.nan,
        "goal_error_m": plan.goal_error_m, "min_clearance_m": plan.min_clearance_m,
        "model": plan.model,
        "limits_ok": bool(plan.limits is not None and plan.limits.ok),
        "limit_violations": list(plan.limits.violations) if plan.limits is not None else [],
    }


def _plan_cold_and_warm(suite: Suite, seed: int) -> dict:
    """Plan one scene cold (a fresh Planner) then warm (the worker's Planner for this
    suite, which has planned earlier scenes), and check that the two plans are one."""
    settings = suite.planner_settings()
    planners = _run_case.__dict__.setdefault("planners", {})
    if suite.name not in planners:
        planners[suite.name] = Planner(settings)
        planners[suite.name].plan(suite.make(None))  # the worker's first plan of this suite
    scenario = suite.make(seed)
    t0 = time.perf_counter()
    cold = Planner(settings).plan(scenario)
    cold_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    warm = planners[suite.name].plan(scenario)
    warm_s = time.perf_counter() - t0
    row = _plan_row(suite, seed, warm, scenario)
    row.update(cold_s=cold_s, warm_s=warm_s, cold_build_s=cold.timings.build_s,
               identical=bool(cold.status == warm.status and np.array_equal(cold.X, warm.X)
                              and np.array_equal(cold.U, warm.U)
                              and np.array_equal(cold.sigma, warm.sigma)))
    return row


def _run_case(args: tuple[str, int, tuple[str, ...], dict[str, Any]]) -> list[dict]:
    """One seed of a suite in a worker, then the same seed in each of ``references``
    straight after, so that a reference and its base see the same machine load; every
    suite's settings with ``overrides`` on top."""
    suite_name, seed, references, overrides = args
    by_name = {s.name: s for s in SUITES}
    return [_plan_cold_and_warm(replace(by_name[name], settings=by_name[name].settings
                                        | overrides), seed)
            for name in (suite_name, *references)]


def _init_worker() -> None:
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


def _ms(values: list[float], q: float) -> float:
    return float(np.percentile(values, q) * 1e3) if values else math.nan


def summarise(rows: list[dict]) -> dict:
    """Aggregate one suite's rows."""
    ok = [r for r in rows if r["success"]]
    ratios = np.array([r["length_ratio"] for r in ok])
    iterations = max(sum(r["iterations"] for r in rows), 1)
    split = {part: 1e3 * sum(r[f"{part}_s"] for r in rows) / iterations
             for part in ("assembly", "solve", "discretise", "correction")}
    split["rest"] = 1e3 * sum(r["iteration_wall_s"] for r in rows) / iterations - sum(
        split.values())
    return {
        "cases": len(rows),
        "success_rate": len(ok) / len(rows),
        "converged_rate": sum(r["status"] == "converged" for r in rows) / len(rows),
        "cold_median_ms": _ms([r["cold_s"] for r in rows], 50),
        "cold_p95_ms": _ms([r["cold_s"] for r in rows], 95),
        "warm_median_ms": _ms([r["warm_s"] for r in rows], 50),
        "warm_p95_ms": _ms([r["warm_s"] for r in rows], 95),
        "iteration_ms": split,
        "median_iterations": float(np.median([r["iterations"] for r in rows])),
        "mean_total_iterations": float(np.mean([r["total_iterations"] for r in rows])),
        "median_cusps": float(np.median([r["cusps"] for r in ok])) if ok else math.nan,
        "median_length_ratio": float(np.median(ratios)) if ok else math.nan,
        "within_1pct_of_rs": float(np.mean(ratios <= 1.01)) if ok else math.nan,
        "max_goal_error_mm": float(max(r["goal_error_m"] for r in ok) * 1e3) if ok else math.nan,
        "converged_colliding": sum(r["status"] == "converged" and not r["collision_free"]
                                   for r in rows),
        "within_limits": sum(r["limits_ok"] for r in ok) / len(ok) if ok else math.nan,
        "cold_differs_from_warm": sum(not r["identical"] for r in rows),
        "statuses": {s: sum(r["status"] == s for r in rows) for s in {r["status"] for r in rows}},
    }


def fresh_process_times(scenes: tuple[str, ...], seeds: int) -> list[dict]:
    """``python -m planner plan SCENE:SEED`` in a new interpreter per case: the planning
    call's ``planning_time_s`` and the wall time of the whole process (s)."""
    rows = []
    env = os.environ | {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    cases = [(scene, seed) for scene in scenes for seed in range(seeds)]
    with tempfile.TemporaryDirectory() as tmp:
        for scene, seed in tqdm(cases, desc="fresh processes", unit="plan"):
            out = Path(tmp) / f"{scene}_{seed}.json"
            t0 = time.perf_counter()
            done = subprocess.run([sys.executable, "-m", "planner", "plan", f"{scene}:{seed}",
                                   "--out", str(out)], capture_output=True, text=True, env=env,
                                  timeout=600)
            wall = time.perf_counter() - t0
            plan = json.loads(out.read_text()) if out.exists() else {}
            rows.append({"scene": scene, "seed": seed, "exit": done.returncode,
                         "status": plan.get("status", "no output"),
                         "planning_time_s": plan.get("planning_time_s", math.nan),
                         "process_s": wall})
    return rows


def _table(summary: dict[str, dict]) -> str:
    head = ("| suite | cases | success | cold median / p95 ms | warm median / p95 ms | "
            "ms per iteration: assembly / solve / discretise / correction / rest | "
            "iterations | all attempts' iterations (mean) | cusps | "
            "length / RS | within limits |\n|---|---|---|---|---|---|---|---|---|---|---|\n")
    lines = []
    for name, s in summary.items():
        it = s["iteration_ms"]
        lines.append(
            f"| {name} | {s['cases']} | {100 * s['success_rate']:.1f} % | "
            f"{s['cold_median_ms']:.0f} / {s['cold_p95_ms']:.0f} | "
            f"{s['warm_median_ms']:.0f} / {s['warm_p95_ms']:.0f} | "
            f"{it['assembly']:.2f} / {it['solve']:.2f} / {it['discretise']:.2f} / "
            f"{it['correction']:.2f} / {it['rest']:.2f} | {s['median_iterations']:.0f} | "
            f"{s['mean_total_iterations']:.2f} | {s['median_cusps']:.0f} | "
            f"{s['median_length_ratio']:.4f} | {100 * s['within_limits']:.0f} % |")
    return head + "\n".join(lines) + "\n"


def _reference_table(summary: dict[str, dict], rows: list[dict]) -> str:
    """Each reference suite against its base suite on the same seeds."""
    head = ("| reference | seeds | success (base) | cold median ms (base) | cold ref / base | "
            "warm median ms (base) | warm ref / base | length ref / base |\n"
            "|---|---|---|---|---|---|---|---|\n")
    lines = []
    for suite in SUITES:
        if suite.reference_of is None or suite.name not in summary:
            continue
        ref = [r for r in rows if r["suite"] == suite.name]
        seeds = {r["seed"] for r in ref}
        base = [r for r in rows if r["suite"] == suite.reference_of and r["seed"] in seeds]
        if not base:
            continue
        b, s = summarise(base), summarise(ref)
        base_length = {r["seed"]: r["path_length_m"] for r in base if r["success"]}
        length = [r["path_length_m"] / base_length[r["seed"]] for r in ref
                  if r["success"] and r["seed"] in base_length]
        lines.append(
            f"| {suite.name} | {len(ref)} | {100 * s['success_rate']:.1f} % "
            f"({100 * b['success_rate']:.1f} %) | {s['cold_median_ms']:.0f} "
            f"({b['cold_median_ms']:.0f}) | {s['cold_median_ms'] / b['cold_median_ms']:.1f}x | "
            f"{s['warm_median_ms']:.0f} ({b['warm_median_ms']:.0f}) | "
            f"{s['warm_median_ms'] / b['warm_median_ms']:.1f}x | "
            f"{np.median(length) if length else math.nan:.4f} |")
    return head + "".join(line + "\n" for line in lines)


def _fresh_table(rows: list[dict]) -> str:
    head = ("| scene | processes | converged | planning_time_s median / max ms | "
            "process wall median s |\n|---|---|---|---|---|\n")
    lines = []
    for scene in dict.fromkeys(r["scene"] for r in rows):
        mine = [r for r in rows if r["scene"] == scene]
        t = [r["planning_time_s"] for r in mine]
        lines.append(f"| {scene} | {len(mine)} | "
                     f"{sum(r['status'] == 'converged' for r in mine)} | "
                     f"{np.median(t) * 1e3:.0f} / {np.max(t) * 1e3:.0f} | "
                     f"{np.median([r['process_s'] for r in mine]):.2f} |")
    return head + "\n".join(lines) + "\n"


def markdown(summary: dict[str, dict], rows: list[dict], fresh: list[dict], meta: dict) -> str:
    text = _table({k: v for k, v in summary.items()
                   if next(s for s in SUITES if s.name == k).reference_of is None})
    refs = _reference_table(summary, rows)
    if refs.count("\n") > 2:  # more than the header
        text += "\nReferences on the first seeds of the same scenes (base suite in brackets):\n\n"
        text += refs
    if fresh:
        text += "\nFresh processes, `python -m planner plan SCENE:SEED`:\n\n" + _fresh_table(fresh)
    differ = sum(s["cold_differs_from_warm"] for s in summary.values())
    colliding = sum(s["converged_colliding"] for s in summary.values())
    if meta.get("planner"):
        text += f"\nEvery suite with the planner settings {json.dumps(meta['planner'])}.\n"
    text += (f"\n{meta['seeds']} seeds per suite, {meta['workers']} worker process(es) on "
             f"{meta['cpus']} CPU(s), {meta['load']} extra busy process(es), "
             f"{meta['wall_s']:.0f} s wall. Success = converged, collision-free on the dense "
             f"re-simulation and within {GOAL_TOLERANCE_M * 100:.0f} cm of the goal. Cold = a "
             "fresh Planner for the scene; warm = the worker's Planner after other scenes. "
             f"Cold and warm plans that differ: {differ}. Converged plans that collide on the "
             f"dense check: {colliding}.\n")
    return text


@contextmanager
def busy_processes(count: int) -> Iterator[None]:
    """``count`` processes spinning a core each while the block runs."""
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(count)]
    try:
        yield
    finally:
        for p in procs:
            p.kill()
            p.wait()


def run(seeds: int, suites: list[str] | None, workers: int, out: Path, load: int = 0,
        fresh_seeds: int = 0, overrides: dict[str, Any] | None = None) -> dict:
    """Run the chosen suites (all: None) on ``seeds`` seeds each, every suite's settings
    with ``overrides`` (PlannerSettings fields) on top; write bench.md and bench.json.

    Raises:
        SystemExit: no such suite.
        ValueError / TypeError: ``overrides`` are not valid PlannerSettings.
    """
    overrides = dict(overrides or {})
    chosen = [s for s in SUITES if not suites or s.name in suites]
    if not chosen:
        raise SystemExit(f"no such suite; choose from {[s.name for s in SUITES]}")
    for suite in chosen:  # refuse bad settings before any worker starts
        PlannerSettings(**(suite.settings | overrides))
    names = {s.name for s in chosen}
    # every base seed, with the references of that base whose cap admits the seed
    cases = [(s.name, seed, tuple(r.name for r in chosen if r.reference_of == s.name
                                  and seed < (r.max_seeds or seeds)), overrides)
             for s in chosen if s.reference_of is None or s.reference_of not in names
             for seed in range(min(seeds, s.max_seeds or seeds))]
    workers = workers or os.cpu_count() or 1
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    t0 = time.perf_counter()
    with busy_processes(load):
        with get_context("spawn").Pool(workers, initializer=_init_worker) as pool:
            for found in tqdm(pool.imap(_run_case, cases), total=len(cases), desc="bench",
                              unit="scene"):
                rows.extend(found)
        fresh = fresh_process_times(("bay", "parallel", "paper_reverse"),
                                    fresh_seeds) if fresh_seeds else []
    meta = {"seeds": seeds, "workers": workers, "cpus": os.cpu_count(), "load": load,
            "fresh_seeds": fresh_seeds, "planner": overrides,
            "wall_s": time.perf_counter() - t0}
    summary = {s.name: summarise([r for r in rows if r["suite"] == s.name]) for s in chosen}
    (out / "bench.json").write_text(json.dumps({"meta": meta, "summary": summary, "cases": rows,
                                                "fresh_processes": fresh}, indent=1))
    (out / "bench.md").write_text(markdown(summary, rows, fresh, meta))
    return {"meta": meta, "summary": summary}


def compare(first: Path, second: Path) -> list[str]:
    """The cases whose status or path length differ between two bench runs; then, for
    the suites whose cases both runs counted every attempt's iterations of, their mean
    over the common cases (the work, which no machine load changes); last the count."""
    def cases(path: Path) -> dict:
        data = json.loads(Path(path).read_text())
        return {(r["suite"], r["seed"]): r for r in data["cases"]}

    a, b = cases(first), cases(second)
    common = sorted(a.keys() & b.keys())
    lines = []
    for key in common:
        ra, rb = a[key], b[key]
        same_length = (ra["path_length_m"] == rb["path_length_m"]
                       or (math.isnan(ra["path_length_m"]) and math.isnan(rb["path_length_m"])))
        if ra["status"] != rb["status"] or not same_length:
            lines.append(f"{key[0]} seed {key[1]}: {ra['status']} {ra['path_length_m']!r} vs "
                         f"{rb['status']} {rb['path_length_m']!r}")
    differ = len(lines)
    for suite in dict.fromkeys(key[0] for key in common):
        keys = [k for k in common if k[0] == suite]
        if all("total_iterations" in a[k] and "total_iterations" in b[k] for k in keys):
            mean_a = np.mean([a[k]["total_iterations"] for k in keys])
            mean_b = np.mean([b[k]["total_iterations"] for k in keys])
            lines.append(f"{suite}: all attempts' iterations {mean_a:.2f} -> {mean_b:.2f} a "
                         f"plan ({len(keys)} cases)")
    lines.append(f"{len(common)} common cases, {differ} differ")
    return lines


def main(args) -> int:
    if args.compare:
        lines = compare(*args.compare)
        print("\n".join(lines))
        return 0 if lines[-1].endswith(" 0 differ") else 1
    seeds = 10 if args.quick else args.seeds
    fresh = 3 if args.quick else args.fresh_seeds
    result = run(seeds, args.suites, args.workers, Path(args.out), args.load, fresh,
                 args.planner)
    print((Path(args.out) / "bench.md").read_text())
    return 0 if all(s["success_rate"] > 0 for s in result["summary"].values()) else 1
