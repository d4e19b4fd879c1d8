"""Conic solvers on the same matrices: every subproblem of a bench suite's plans, each
solved by every solver.

Usage::

    python benchmarks/solver_matrices.py --suite bay_rs [--seeds 10] [--repeats 5]
        [--solvers clarabel,qoco,ecos] [--json OUT.json]

One :class:`planner.Planner` with the suite's settings (:data:`planner.planner_bench.SUITES`)
plans seeds ``0..N-1``; every cone program its direct backend hands to the solver is
kept (recorded by wrapping :func:`planner.solvers.solve_cone` where the backend calls
it; the correction's quadratic programs are not among them). Each program is then
solved ``--repeats`` times by each solver in turn, Clarabel with the options the
backend used, QOCO and ECOS with the backend's tolerances for them
(:data:`planner.solvers.TOLERANCES`), interleaved so that the solvers share the
machine's state. The table gives each solver's median time per program (the whole
call: making the solver object, its set-up and the interior-point solve), the total of
those medians, the interior-point iterations, how many programs it solved, and the
largest relative difference of its optimal value from the first solver's.

Unlike the bench's reference suites, where each solver's answers steer its own SCvx
run into other subproblems, this compares the solvers on identical data. ``moreau``
(``pip install moreau-cpu``, a conic interior-point solver in Rust, not a dependency of
this project) is timed too when it is installed and asked for.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planner.conic import ConeProgram
from planner.solvers import FAST, SOLVERS, TOLERANCES, solve_cone


@dataclass(frozen=True)
class Recorded:
    """A cone program and the options the backend solved it with."""

    program: ConeProgram
    options: dict


def record_programs(suite_name: str, seeds: int) -> tuple[list[Recorded], int]:
    """The cone programs of suite ``suite_name``'s plans of seeds ``0..seeds-1`` (direct
    backend), and how many of the plans converged."""
    import planner.backend as backend
    from planner.planner import Planner
    from planner.planner_bench import SUITES

    suite = next(s for s in SUITES if s.name == suite_name)
    if suite.settings.get("backend", "direct") != "direct":
        raise ValueError(f"suite {suite_name!r} does not use the direct backend")
    recorded: list[Recorded] = []
    solve = backend.solve_cone

    def keep(program: ConeProgram, solver: str, options: dict | None = None):
        recorded.append(Recorded(program, dict(options or {})))
        return solve(program, solver, options)

    planner = Planner(suite.planner_settings())
    backend.solve_cone = keep
    try:
        converged = sum(planner.plan(suite.make(seed)).status == "converged"
                        for seed in range(seeds))
    finally:
        backend.solve_cone = solve
    return recorded, converged


@dataclass(frozen=True)
class Answer:
    """One solve: its wall time (s), interior-point iterations, ``c'z`` and whether the
    solver's status and point are usable."""

    seconds: float
    iterations: int
    cost: float
    usable: bool


def _moreau(program: ConeProgram) -> Answer:
    """moreau's DefaultSolver (Clarabel's form, matrices in CSR) with its defaults."""
    import moreau_cpu
    import scipy.sparse as sp

    t0 = time.perf_counter()
    dims = program.dims
    cones = ([moreau_cpu.ZeroConeT(dims.zero)] if dims.zero else []) + (
        [moreau_cpu.NonnegativeConeT(dims.nonneg)] if dims.nonneg else []) + [
        moreau_cpu.SecondOrderConeT(q) for q in dims.soc]
    settings = moreau_cpu.DefaultSettings()
    settings.verbose = False
    n = program.variables
    solver = moreau_cpu.DefaultSolver(sp.csr_matrix((n, n)), program.c, program.A.tocsr(),
                                      program.b, cones, settings)
    solver.solve()
    solution = solver.get_solution()
    z = np.asarray(solution.x, dtype=float)
    seconds = time.perf_counter() - t0
    solved = solution.status in (moreau_cpu.SolverStatus.Solved,
                                 moreau_cpu.SolverStatus.AlmostSolved)
    usable = solved and z.size == n and bool(np.all(np.isfinite(z)))
    cost = float(program.c @ z) if z.size == n else float("nan")
    return Answer(seconds, int(solution.iterations), cost, usable)


def solve_with(solver: str, item: Recorded) -> Answer:
    """One timed solve of ``item`` by ``solver`` (the backend's options for Clarabel,
    QOCO and ECOS; moreau's defaults)."""
    if solver == "moreau":
        return _moreau(item.program)
    options = item.options if solver == "clarabel" else TOLERANCES[solver] | FAST[solver]
    result = solve_cone(item.program, solver, options)
    return Answer(result.time_s, result.iterations, result.cost, result.usable)


def compare(recorded: Sequence[Recorded], solvers: Sequence[str],
            repeats: int) -> dict[str, dict]:
    """Per solver: the median time per program (s), the total of the per-program
    medians (s), the interior-point iterations, the programs solved, and the largest
    relative difference of the optimal value from the first solver's."""
    times: dict[str, list[float]] = {s: [] for s in solvers}
    answers: dict[str, list[Answer]] = {s: [] for s in solvers}
    for item in recorded:
        runs: dict[str, list[Answer]] = {s: [] for s in solvers}
        for _ in range(repeats):
            for solver in solvers:  # interleaved: the solvers share the machine's state
                runs[solver].append(solve_with(solver, item))
        for solver in solvers:
            times[solver].append(statistics.median(a.seconds for a in runs[solver]))
            answers[solver].append(runs[solver][0])
    reference = answers[solvers[0]]
    table = {}
    for solver in solvers:
        gaps = [abs(a.cost - r.cost) / max(1.0, abs(r.cost))
                for a, r in zip(answers[solver], reference, strict=True)
                if a.usable and r.usable]
        table[solver] = {
            "median_s": statistics.median(times[solver]),
            "total_s": sum(times[solver]),
            "iterations": sum(a.iterations for a in answers[solver]),
            "solved": sum(a.usable for a in answers[solver]),
            "max_relative_cost_difference": max(gaps, default=float("nan")),
        }
    return table


def main(argv: Sequence[str] | None = None) -> int:
    from planner.planner_bench import SUITES

    direct = [s.name for s in SUITES if s.settings.get("backend", "direct") == "direct"
              and s.reference_of is None]
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", default="bay_rs", choices=direct,
                        help="a suite of python -m planner bench")
    parser.add_argument("--seeds", type=int, default=10, help="seeds 0..N-1 are planned")
    parser.add_argument("--repeats", type=int, default=5,
                        help="solves of each program by each solver (the median counts)")
    parser.add_argument("--solvers", default=",".join(SOLVERS),
                        help="comma-separated, the first is the reference: "
                             f"{', '.join((*SOLVERS, 'moreau'))}")
    parser.add_argument("--json", type=Path, default=None, help="also write the table here")
    args = parser.parse_args(argv)
    solvers = [s.strip() for s in args.solvers.split(",") if s.strip()]
    unknown = sorted(set(solvers) - {*SOLVERS, "moreau"})
    if args.seeds < 1 or args.repeats < 1 or not solvers or unknown:
        parser.error(f"--seeds and --repeats must be >= 1 and --solvers a list of known "
                     f"solvers (unknown: {', '.join(unknown) or 'none'})")
    if "moreau" in solvers:
        try:
            import moreau_cpu  # noqa: F401
        except ImportError:
            parser.error("moreau is not installed (pip install moreau-cpu)")
    recorded, converged = record_programs(args.suite, args.seeds)
    if not recorded:
        print(f"{args.suite}: {args.seeds} plans solved no subproblem; nothing to compare")
        return 1
    t0 = time.perf_counter()
    table = compare(recorded, solvers, args.repeats)
    sizes = [item.program.variables for item in recorded]
    print(f"{args.suite}: {args.seeds} plans ({converged} converged), {len(recorded)} cone "
          f"programs ({min(sizes)}-{max(sizes)} variables), {args.repeats} solves each by "
          f"each solver, {time.perf_counter() - t0:.0f} s")
    print(f"| solver | median ms a program | total ms | interior-point iterations | solved "
          f"| largest cost difference from {solvers[0]} | time / {solvers[0]} |")
    print("|---|---|---|---|---|---|---|")
    base = table[solvers[0]]["total_s"]
    for solver, row in table.items():
        print(f"| {solver} | {1e3 * row['median_s']:.2f} | {1e3 * row['total_s']:.0f} "
              f"| {row['iterations']} | {row['solved']} / {len(recorded)} "
              f"| {row['max_relative_cost_difference']:.1e} | {row['total_s'] / base:.2f}x |")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(
            {"suite": args.suite, "seeds": args.seeds, "repeats": args.repeats,
             "programs": len(recorded), "converged": converged, "solvers": table},
            indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
