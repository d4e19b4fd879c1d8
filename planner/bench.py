"""``python -m planner bench``: timing and quality over seeded scenes.

Each suite plans the same seeded scenes with one setting. Reported per suite: success
(converged, collision-free on the dense re-simulation, ending within 1 cm of the goal),
median and p95 wall time of the whole planning call, iterations, cusps, and the path
length against the Reeds-Shepp optimum (the obstacle-free lower bound). Each worker
process plans one warm-up scene first so that building the cvxpy problem (once per
problem structure) is not counted as planning time; the build time is reported apart.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from park_env.scenario import Scenario
from park_env.vehicle import TPCAP_CAR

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
    name: str
    scene: str  # a park_env scene name, or "free"
    init: str
    description: str
    obstacle_form: str = "keepout"
    solver: str = "clarabel"

    def make(self, seed: int | None) -> Scenario:
        if self.scene == "free":
            return free_query(seed)
        from park_env.scenes import make_scene

        return make_scene(self.scene, seed)


SUITES = (
    Suite("reverse_trigger_linear", "paper_reverse", "linear",
          "paper reverse parking, the paper's own trigger and straight-line init",
          obstacle_form="paper_trigger"),
    Suite("reverse_linear", "paper_reverse", "linear", "paper reverse parking, straight-line init"),
    Suite("reverse_linear_ecos", "paper_reverse", "linear",
          "reference: as reverse_linear with the paper's solver, ECOS, through cvxpy's "
          "own solve path", solver="ecos"),
    Suite("reverse_rs", "paper_reverse", "rs", "paper reverse parking, Reeds-Shepp warm start"),
    Suite("parallel_paper_linear", "paper_parallel", "linear", "paper parallel parking, linear"),
    Suite("parallel_paper_rs", "paper_parallel", "rs", "paper parallel parking, Reeds-Shepp"),
    Suite("bay_rs", "bay", "rs", "perpendicular bay between parked cars, whole car"),
    Suite("parallel_kerb_rs", "parallel", "rs", "parallel gap 1.35-1.6 car lengths, whole car"),
    Suite("free_rs", "free", "rs", "obstacle-free queries, TPCAP car"),
)


def _run_case(args: tuple[str, int | None]) -> dict:
    """Plan one (suite, seed) in a worker; the worker keeps one Planner per suite."""
    from planner.planner import Planner
    from planner.settings import PlannerSettings
    from planner.warm_start import reeds_shepp_length

    suite_name, seed = args
    suite = next(s for s in SUITES if s.name == suite_name)
    planners = _run_case.__dict__.setdefault("planners", {})
    if suite_name not in planners:
        planner = Planner(PlannerSettings(init=suite.init,  # type: ignore[arg-type]
                                          obstacle_form=suite.obstacle_form,  # type: ignore
                                          solver=suite.solver))  # type: ignore[arg-type]
        t0 = time.perf_counter()
        planner.plan(suite.make(None))  # warm-up: builds the subproblem(s)
        planners[suite_name] = (planner, time.perf_counter() - t0)
    planner, warmup_s = planners[suite_name]
    scenario = suite.make(seed)
    plan = planner.plan(scenario)
    rs = reeds_shepp_length(np.array(scenario.start), np.array(scenario.goal),
                            scenario.vehicle.min_turning_radius)
    success = (plan.converged and plan.collision_free and plan.goal_error_m <= GOAL_TOLERANCE_M)
    return {
        "suite": suite_name, "seed": seed, "status": plan.status, "reason": plan.reason,
        "success": bool(success), "collision_free": plan.collision_free,
        "time_s": plan.timings.total_s, "build_s": plan.timings.build_s,
        "warmup_s": warmup_s, "iterations": len(plan.iterations), "attempts": plan.attempts,
        "cusps": plan.cusps, "path_length_m": plan.path_length_m, "rs_length_m": rs,
        "length_ratio": plan.path_length_m / rs if rs > 0 else math.nan,
        "goal_error_m": plan.goal_error_m, "min_clearance_m": plan.min_clearance_m,
    }


def _init_worker() -> None:
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


def summarise(rows: list[dict]) -> dict:
    """Aggregate one suite's rows."""
    t = np.array([r["time_s"] for r in rows])
    ok = [r for r in rows if r["success"]]
    ratios = np.array([r["length_ratio"] for r in ok])
    return {
        "cases": len(rows),
        "success_rate": len(ok) / len(rows),
        "converged_rate": sum(r["status"] == "converged" for r in rows) / len(rows),
        "median_time_ms": float(np.median(t) * 1e3),
        "p95_time_ms": float(np.percentile(t, 95) * 1e3),
        "median_iterations": float(np.median([r["iterations"] for r in rows])),
        "median_cusps": float(np.median([r["cusps"] for r in ok])) if ok else math.nan,
        "median_length_ratio": float(np.median(ratios)) if ok else math.nan,
        "within_1pct_of_rs": float(np.mean(ratios <= 1.01)) if ok else math.nan,
        "max_goal_error_mm": float(max(r["goal_error_m"] for r in ok) * 1e3) if ok else math.nan,
        "warmup_s": float(np.median([r["warmup_s"] for r in rows])),
        "statuses": {s: sum(r["status"] == s for r in rows) for s in {r["status"] for r in rows}},
    }


def markdown(summary: dict[str, dict], meta: dict) -> str:
    head = ("| suite | cases | success | median ms | p95 ms | iterations | cusps | "
            "length / RS | within 1 % of RS |\n|---|---|---|---|---|---|---|---|---|\n")
    lines = []
    for name, s in summary.items():
        lines.append(
            f"| {name} | {s['cases']} | {100 * s['success_rate']:.1f} % | "
            f"{s['median_time_ms']:.0f} | {s['p95_time_ms']:.0f} | {s['median_iterations']:.0f} | "
            f"{s['median_cusps']:.0f} | {s['median_length_ratio']:.4f} | "
            f"{100 * s['within_1pct_of_rs']:.1f} % |")
    note = (f"\n{meta['seeds']} seeds per suite, {meta['workers']} worker process(es) on "
            f"{meta['cpus']} CPU(s), {meta['wall_s']:.0f} s wall. Success = converged, "
            f"collision-free on the dense re-simulation and within {GOAL_TOLERANCE_M * 100:.0f} cm "
            "of the goal. Times are whole planning calls after one warm-up call per worker.\n")
    return head + "\n".join(lines) + "\n" + note


def run(seeds: int, suites: list[str] | None, workers: int, out: Path,
        progress: Callable | None = None) -> dict:
    from multiprocessing import get_context

    from tqdm import tqdm

    chosen = [s for s in SUITES if not suites or s.name in suites]
    if not chosen:
        raise SystemExit(f"no such suite; choose from {[s.name for s in SUITES]}")
    cases = [(s.name, seed) for s in chosen for seed in range(seeds)]
    workers = workers or os.cpu_count() or 1
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    t0 = time.perf_counter()
    with get_context("spawn").Pool(workers, initializer=_init_worker) as pool:
        for row in tqdm(pool.imap(_run_case, cases, chunksize=4), total=len(cases),
                        desc="bench", unit="plan"):
            rows.append(row)
    meta = {"seeds": seeds, "workers": workers, "cpus": os.cpu_count(),
            "wall_s": time.perf_counter() - t0}
    summary = {s.name: summarise([r for r in rows if r["suite"] == s.name]) for s in chosen}
    (out / "bench.json").write_text(json.dumps({"meta": meta, "summary": summary, "cases": rows},
                                               indent=1))
    (out / "bench.md").write_text(markdown(summary, meta))
    return {"meta": meta, "summary": summary}


def main(args) -> int:
    seeds = 10 if args.quick else args.seeds
    result = run(seeds, args.suites, args.workers, Path(args.out))
    print((Path(args.out) / "bench.md").read_text())
    return 0 if all(s["success_rate"] > 0 for s in result["summary"].values()) else 1
