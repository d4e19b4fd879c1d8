"""Conic solvers called through their own Python APIs on a :class:`ConeProgram`.

Each call builds a new solver object from the data, so an answer depends on the data
alone, never on what was solved before. A solver's failure (an exception, a status
without a usable point, a non-finite point) comes back as a :class:`ConeSolution` whose
``usable`` is false, with the reason in ``status``; nothing raises from solver internals.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import clarabel
import numpy as np
import scipy.sparse as sp

from planner.conic import ConeProgram

Solver = Literal["clarabel", "qoco", "ecos"]
SOLVERS: tuple[str, ...] = ("clarabel", "qoco", "ecos")

#: Interior-point tolerances. A subproblem's answer only guides the next linearisation and
#: is judged on the true merit, so its duality gap may be loose (1e-4, relative and
#: absolute) while feasibility stays tight (1e-6): on the bench's scenes that takes 10-20 %
#: fewer solver iterations and fewer SCvx iterations than 1e-6 for both, with the same
#: success and path lengths within 0.1 %.
TOLERANCES: dict[str, dict] = {
    "clarabel": {"tol_gap_abs": 1e-4, "tol_gap_rel": 1e-4, "tol_feas": 1e-6},
    "qoco": {"abstol": 1e-6, "reltol": 1e-6},
    "ecos": {"abstol": 1e-4, "reltol": 1e-4, "feastol": 1e-6},
}
#: Options tried first. Clarabel's iterative refinement of every KKT solve (to 1e-13)
#: takes half its time on these small SOCPs and changes the optimal cost by ~1e-5
#: relative, far below what moves an SCvx step; a failed fast solve is retried without.
FAST: dict[str, dict] = {"clarabel": {"iterative_refinement_enable": False},
                         "qoco": {}, "ecos": {}}


@dataclass(frozen=True)
class ConeSolution:
    """A solver's answer: status (the solver's own word, or what went wrong), the primal
    point, the objective ``c'z``, interior-point iterations and wall time of the call (s)."""

    status: str
    z: np.ndarray
    cost: float
    iterations: int
    time_s: float
    usable: bool


def solve_cone(program: ConeProgram, solver: str, options: dict | None = None) -> ConeSolution:
    """Solve ``program`` with ``solver`` ("clarabel", "qoco" or "ecos") and ``options`` on
    top of the solver's defaults (quiet)."""
    if solver not in _CALLS:
        raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
    if program.P is not None and solver == "ecos":
        raise ValueError("ECOS takes no quadratic objective: solve this program with "
                         "Clarabel or QOCO")
    t0 = time.perf_counter()
    try:
        status, z, cost, iterations, ok = _CALLS[solver](program, options or {})
    except BaseException as error:  # Clarabel's Rust panics are BaseExceptions
        if isinstance(error, (KeyboardInterrupt, SystemExit)):
            raise
        return ConeSolution(f"failed: {type(error).__name__}: {error}", np.zeros(0), np.nan, 0,
                            time.perf_counter() - t0, False)
    z = np.asarray(z, dtype=float)
    usable = ok and z.size == program.variables and bool(np.all(np.isfinite(z)))
    return ConeSolution(status, z, float(cost), int(iterations), time.perf_counter() - t0,
                        usable)


def _clarabel(program: ConeProgram, options: dict) -> tuple:
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    for name, value in options.items():
        setattr(settings, name, value)
    dims = program.dims
    cones = ([clarabel.ZeroConeT(dims.zero)] if dims.zero else []) + (
        [clarabel.NonnegativeConeT(dims.nonneg)] if dims.nonneg else []) + [
        clarabel.SecondOrderConeT(q) for q in dims.soc]
    n = program.variables
    P = sp.csc_matrix((n, n)) if program.P is None else program.P
    result = clarabel.DefaultSolver(P, program.c, program.A, program.b, cones, settings).solve()
    status = str(result.status)
    return (status, result.x, result.obj_val, result.iterations,
            status in ("Solved", "AlmostSolved"))


def _qoco(program: ConeProgram, options: dict) -> tuple:
    import qoco  # imported only when chosen

    dims = program.dims
    (A, b), (G, h) = program.equalities(), program.cone_rows()
    solver = qoco.QOCO()
    has_cones = G.shape[0] > 0
    solver.setup(program.variables, G.shape[0], dims.zero, program.P, program.c,
                 A if dims.zero else None, b if dims.zero else None,
                 G if has_cones else None, h if has_cones else None, dims.nonneg,
                 len(dims.soc), np.array(dims.soc, dtype=np.int32), verbose=0, **options)
    result = solver.solve()
    return (result.status, result.x, result.obj, result.iters,
            result.status in ("QOCO_SOLVED", "QOCO_SOLVED_INACCURATE"))


def _ecos(program: ConeProgram, options: dict) -> tuple:
    import ecos  # imported only when chosen

    dims = program.dims
    (A, b), (G, h) = program.equalities(), program.cone_rows()
    kwargs = {"A": A, "b": b} if dims.zero else {}
    result = ecos.solve(program.c, G, h, {"l": dims.nonneg, "q": list(dims.soc), "e": 0},
                        verbose=False, **kwargs, **options)
    info = result["info"]
    # exitFlag 0: optimal; 10: optimal to reduced accuracy
    return (info["infostring"], result["x"], info["pcost"], info["iter"],
            info["exitFlag"] in (0, 10))


_CALLS: dict[str, Callable[[ConeProgram, dict], tuple]] = {
    "clarabel": _clarabel, "qoco": _qoco, "ecos": _ecos}
