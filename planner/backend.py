"""Who solves a subproblem: the direct cone assembly, or the cvxpy specification.

``"direct"`` (the default) assembles the cone program with numpy (:mod:`planner.conic`)
and calls Clarabel, QOCO or ECOS through its own API: no compilation, so the first plan
of a new problem shape costs what every other plan costs. ``"cvxpy"`` solves the cvxpy
statement of the same problem (:mod:`planner.subproblem_cvxpy`), compiled once per
shape and kept here; it pays cvxpy's compilation on every new shape and exists as the
specification and for comparison. Either way each solve starts a new solver object, so
no solver state carries over between subproblems or between plans.
"""

from __future__ import annotations

import logging
import time
from typing import Literal

from planner.conic import assemble
from planner.solvers import FAST, TOLERANCES, solve_cone
from planner.subproblem import ConvexSubproblem, ScaledPoint, SubproblemError

Backend = Literal["direct", "cvxpy"]
BACKENDS: tuple[str, ...] = ("direct", "cvxpy")

log = logging.getLogger(__name__)


class SubproblemSolver:
    """Solves subproblems with one backend and solver (see the module docstring).

    ``build_s`` accumulates the seconds spent compiling cvxpy problems (zero for the
    direct backend).
    """

    def __init__(self, backend: str = "direct", solver: str = "clarabel") -> None:
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        self.backend, self.solver = backend, solver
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
        t0 = time.perf_counter()
        program, columns = assemble(sub)
        assembly_s = time.perf_counter() - t0
        result = solve_cone(program, self.solver, options)
        if not result.usable:
            return f"returned status {result.status}", assembly_s
        return columns.point(result.z, result.cost, result.time_s, result.iterations), assembly_s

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
