"""Who solves a subproblem: the direct cone assembly, or the cvxpy specification.

``"direct"`` (the default) assembles the cone program with numpy (:mod:`planner.conic`)
and calls Clarabel, QOCO or ECOS through its own API: no compilation, so the first plan
of a new problem shape costs what every other plan costs. ``"cvxpy"`` solves the cvxpy
statement of the same problem (:mod:`planner.subproblem_cvxpy`), compiled once per
shape and kept here; it pays cvxpy's compilation on every new shape and exists as the
specification and for comparison. Either way each solve starts a new solver object, so
no solver state carries over between subproblems or between plans.

Lazy path rows (direct backend, ``lazy_rows``): of the path rows that can bind, a
subproblem is solved first with only those nearest to binding, the ones that
:data:`LAZY_SHARE` of the trust radius could make bind. Most rows that can bind are not
active at the optimum. If the answer breaks none of the rows left out, it is optimal
with them too (the optimum of a larger feasible set that lies in the smaller); else the
broken rows join and it is solved again. Fewer rows take the interior-point method
fewer iterations.
"""

from __future__ import annotations

import logging
import time
from typing import Literal

from planner.conic import assemble, broken_rows, row_reach
from planner.solvers import FAST, TOLERANCES, solve_cone
from planner.subproblem import ConvexSubproblem, ScaledPoint, SubproblemError

Backend = Literal["direct", "cvxpy"]
BACKENDS: tuple[str, ...] = ("direct", "cvxpy")

log = logging.getLogger(__name__)

#: The first rows of a lazy solve: those that this share of the trust radius could make
#: bind. Smaller shares leave out more rows but solve more subproblems twice; the bench's
#: ``eager`` reference suites show the difference from solving with every row.
LAZY_SHARE = 0.15
#: A left-out path row broken by at most this (m) counts as met: the solver's own
#: feasibility tolerance.
LAZY_TOLERANCE = 1e-6


class SubproblemSolver:
    """Solves subproblems with one backend and solver (see the module docstring).

    ``build_s`` accumulates the seconds spent compiling cvxpy problems (zero for the
    direct backend). ``lazy_rows``: the direct backend's lazy path rows.
    """

    def __init__(self, backend: str = "direct", solver: str = "clarabel",
                 lazy_rows: bool = True) -> None:
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        self.backend, self.solver, self.lazy_rows = backend, solver, lazy_rows
        self._compiled: dict = {}  # cvxpy problems by shape
        self.build_s = 0.0

    def solve(self, sub: ConvexSubproblem) -> tuple[ScaledPoint, float]:
        """The optimal point of ``sub`` and the seconds spent assembling its data.

        The fast options are tried first; a failure is retried once with the solver's
        careful defaults before :class:`SubproblemError` is raised.
        """
        attempt = self._direct if self.backend == "direct" else self._cvxpy
        found, assembly_s = attempt(sub, TOLERANCES[self.solver] | FAST[self.solver])
        if isinstance(found, str) and FAST[self.solver]:
            log.debug("%s fast options: %s; retrying with its defaults", self.solver, found)
            found, more = attempt(sub, TOLERANCES[self.solver])
            assembly_s += more
        if isinstance(found, str):
            raise SubproblemError(f"{self.solver} {found}")
        return found, assembly_s

    def _direct(self, sub: ConvexSubproblem, options: dict) -> tuple[ScaledPoint | str, float]:
        reach = row_reach(sub)
        rows = reach.binding()
        included = reach.binding(LAZY_SHARE) if self.lazy_rows else rows  # within rows
        assembly_s = solve_s = 0.0
        iterations = 0
        while True:  # each pass adds rows, so at most as many passes as rows left out
            t0 = time.perf_counter()
            program, columns = assemble(sub, included)
            assembly_s += time.perf_counter() - t0
            result = solve_cone(program, self.solver, options)
            solve_s += result.time_s
            iterations += result.iterations
            if not result.usable:
                return f"returned status {result.status}", assembly_s
            point = columns.point(result.z, result.cost, solve_s, iterations)
            broken = rows & ~included & broken_rows(sub, point, LAZY_TOLERANCE)
            if not broken.any():
                return point, assembly_s
            log.debug("lazy rows: %d broken of %d left out; solving again", broken.sum(),
                      (rows & ~included).sum())
            included = included | broken

    def _cvxpy(self, sub: ConvexSubproblem, options: dict) -> tuple[ScaledPoint | str, float]:
        from planner.subproblem_cvxpy import CvxpySubproblem, Shape

        t0 = time.perf_counter()
        shape = Shape.of(sub)
        new = shape not in self._compiled
        if new:
            self._compiled[shape] = CvxpySubproblem(sub)
        found = self._compiled[shape].solve(sub, self.solver, options)
        wall = time.perf_counter() - t0
        # cvxpy's own work (parameters, canonicalisation, unpacking) counts as assembly,
        # and as building on the first solve of a shape, which compiles the problem
        own = wall - (0.0 if isinstance(found, str) else found.solve_s)
        if new:
            self.build_s += own
            own = 0.0
        return found, max(own, 0.0)
