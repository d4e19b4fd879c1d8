"""The convex subproblem, built once per problem structure and re-solved (cvxpy DPP).

Everything that changes between SCvx iterations or between scenarios of the same
structure — the FOH matrices, the reference, the trust radius, the start and goal, the
driving directions and the constraint rows — is a ``cp.Parameter``; the structure
(nodes, sections, rows per node, solver, steering continuity) is fixed at build time.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from planner.cone_program import ConeProgram, UnsupportedProgramError
from planner.constraints.rows import Rows
from planner.discretisation import Discretisation, Layout
from planner.scaling import Scaling
from planner.settings import CostWeights


@dataclass(frozen=True)
class Structure:
    """What fixes the shape of the convex program (the cache key)."""

    sections: int
    nodes_per_section: int
    rows_per_node: int
    steer_continuous: bool
    solver: str


@dataclass(frozen=True)
class SubproblemSolution:
    """Optimal point of one subproblem, unscaled, with its model cost and solve time."""

    X: np.ndarray
    U: np.ndarray
    sigma: np.ndarray
    cost: float
    virtual_control: float
    buffer: float
    solve_time_s: float
    solver_iterations: int

    @property
    def smooth_cost(self) -> float:
        """The model cost without the virtual control and buffer penalties."""
        return self.cost - self.virtual_control_penalty - self.buffer_penalty

    virtual_control_penalty: float = 0.0
    buffer_penalty: float = 0.0


#: Interior-point tolerances: 1e-6 is ample for a subproblem whose answer only guides
#: the next linearisation, and saves about a fifth of the iterations of the defaults.
_TOLERANCES = {
    "clarabel": {"tol_gap_abs": 1e-6, "tol_gap_rel": 1e-6, "tol_feas": 1e-6},
    "ecos": {"abstol": 1e-6, "reltol": 1e-6, "feastol": 1e-6},
}
#: Options tried first. Clarabel's iterative refinement of every KKT solve (to 1e-13)
#: takes half its time on these small SOCPs and changes the optimal cost by ~1e-5
#: relative, far below what moves an SCvx step; a failed fast solve is retried with it.
_FAST = {"clarabel": {"iterative_refinement_enable": False}, "ecos": {}}
_SOLVER_IDS = {"clarabel": cp.CLARABEL, "ecos": cp.ECOS}

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class _Point:
    """The solver's answer in scaled variables, before it is unscaled."""

    Xh: np.ndarray
    Uh: np.ndarray
    sh: np.ndarray
    nu: np.ndarray
    buf: np.ndarray
    cost: float
    solve_time_s: float
    iterations: int


class SubproblemError(RuntimeError):
    """The convex solver failed or returned no usable point."""


def cost_terms(
    layout: Layout, X: np.ndarray, U: np.ndarray, sigma: np.ndarray, scaling: Scaling,
    weights: CostWeights,
) -> float:
    """The paper's smooth cost terms (duration, jerk, length) evaluated numerically."""
    K = layout.nodes_per_section
    Uh = scaling.scale_u(U).reshape(layout.sections, K, 2)
    jerk = np.linalg.norm(np.diff(Uh, axis=1), axis=1).sum()
    P = X[:, :2].reshape(layout.sections, K, 2)
    length = np.linalg.norm(np.diff(P, axis=1), axis=2).sum()
    return float(weights.duration * np.sum(sigma / scaling.Ds) + weights.jerk * jerk
                 + weights.length * length)


class ConvexSubproblem:
    """One SOCP: linearised dynamics with virtual control, boundary conditions, convex
    control bounds, linear path rows with a virtual buffer, and a hard l1 trust region.
    """

    def __init__(self, structure: Structure) -> None:
        self.structure = structure
        S, K, R = structure.sections, structure.nodes_per_section, structure.rows_per_node
        self.layout = layout = Layout(S, K)
        N, M = layout.nodes, layout.intervals
        self.point_a, self.point_b = layout.constraint_pairs()
        Q = len(self.point_a)  # intervals; each has 2 * R path rows over its two nodes
        k0 = layout.interval_start
        k1 = k0 + 1
        sec_of_interval = layout.interval_section
        sec_of_node = layout.node_section

        # ---- variables (scaled)
        self.Xh = Xh = cp.Variable((N, 3), name="x_hat")
        self.Uh = Uh = cp.Variable((N, 2), name="u_hat")
        self.sh = sh = cp.Variable(S, name="sigma_hat")
        self.nu = nu = cp.Variable((M, 3), name="virtual_control")
        # (nonneg as a constraint, not an attribute: cvxpy would swap in a new variable)
        self.buf = buf = cp.Variable(Q, name="virtual_buffer")
        self._variables = (Xh, Uh, sh, nu, buf)

        # ---- parameters: every coefficient multiplies a hat variable directly (DPP)
        P = cp.Parameter
        # the scaled FOH model of every interval, one row each: A (9 columns, row-major),
        # Bm (6), Bp (6), S (3), z (3); few large Parameters are cheap to update
        self.model = P((M, 27), name="foh_model")
        col = {name: i for i, name in enumerate(
            [f"A{i}{j}" for i in range(3) for j in range(3)]
            + [f"Bm{i}{j}" for i in range(3) for j in range(2)]
            + [f"Bp{i}{j}" for i in range(3) for j in range(2)]
            + [f"S{i}" for i in range(3)] + [f"z{i}" for i in range(3)])}
        self.start, self.goal = P(3, name="start_hat"), P(3, name="goal_hat")
        self.v_lo, self.v_hi = P(N, name="v_lo_hat"), P(N, name="v_hi_hat")
        self.sigma_lo, self.sigma_hi = P(S, name="sigma_lo_hat"), P(S, name="sigma_hi_hat")
        self.G = P((2 * Q * R, 6), name="G")
        self.e = P(2 * Q * R, name="e")
        self.Xh_ref, self.Uh_ref = P((N, 3), name="x_hat_ref"), P((N, 2), name="u_hat_ref")
        self.sh_ref = P(S, name="sigma_hat_ref")
        self.radius = P(nonneg=True, name="trust_radius")
        self.w = {name: P(nonneg=True, name=f"w_{name}") for name in
                  ("duration", "virtual_control", "jerk", "length", "buffer")}

        cons = []
        # linearised FOH dynamics with virtual control, in scaled variables
        sig_i = sh[sec_of_interval]
        m = self.model
        for i in range(3):
            rhs = cp.multiply(m[:, col[f"S{i}"]], sig_i) + m[:, col[f"z{i}"]]
            for j in range(3):
                rhs = rhs + cp.multiply(m[:, col[f"A{i}{j}"]], Xh[k0, j])
            for j in range(2):
                rhs = rhs + cp.multiply(m[:, col[f"Bm{i}{j}"]], Uh[k0, j])
                rhs = rhs + cp.multiply(m[:, col[f"Bp{i}{j}"]], Uh[k1, j])
            cons.append(Xh[k1, i] - rhs == nu[:, i])
        # boundary conditions and joins
        ends = [s * K + K - 1 for s in range(S)]
        starts = [s * K for s in range(S)]
        cons += [Xh[0] == self.start, Xh[N - 1] == self.goal, Uh[0, 0] == 0, Uh[N - 1, 0] == 0]
        if S > 1:
            cons += [Xh[ends[:-1]] == Xh[starts[1:]], Uh[ends[:-1], 0] == Uh[starts[1:], 0]]
            if structure.steer_continuous:
                cons.append(Uh[ends[:-1], 1] == Uh[starts[1:], 1])
        # convex control bounds: the direction of each section is a sign bound on v
        cons += [Uh[:, 0] >= self.v_lo, Uh[:, 0] <= self.v_hi, cp.abs(Uh[:, 1]) <= 1.0,
                 sh >= self.sigma_lo, sh <= self.sigma_hi, buf >= 0]
        # path rows (obstacles, bounds, triggers) over both nodes of each interval, with
        # a virtual buffer per interval
        if R:
            rep = np.repeat(np.arange(Q), 2 * R)
            a, b = np.repeat(self.point_a, 2 * R), np.repeat(self.point_b, 2 * R)
            lhs = (sum(cp.multiply(self.G[:, i], Xh[a, i]) for i in range(3))
                   + sum(cp.multiply(self.G[:, i + 3], Xh[b, i]) for i in range(3)))
            cons.append(lhs + buf[rep] >= self.e)
        # hard trust region, l1 per node over state, control and its section's duration
        step = (cp.sum(cp.abs(Xh - self.Xh_ref), axis=1) + cp.sum(cp.abs(Uh - self.Uh_ref), axis=1)
                + cp.abs(sh - self.sh_ref)[sec_of_node])
        cons.append(step <= self.radius)

        # ---- cost (the paper's norms); x and y share one scale, so lengths stay lengths
        jerk = 0
        length = 0
        for s in range(S):
            rows = slice(s * K, s * K + K)
            dU = Uh[rows][1:] - Uh[rows][:-1]
            jerk = jerk + cp.norm(dU[:, 0], 2) + cp.norm(dU[:, 1], 2)
            dP = Xh[rows][1:, :2] - Xh[rows][:-1, :2]
            length = length + cp.sum(cp.norm(dP, 2, axis=1))
        objective = (self.w["duration"] * cp.sum(sh)
                     + self.w["virtual_control"] * cp.sum(cp.abs(nu))
                     + self.w["jerk"] * jerk + self.w["length"] * length
                     + self.w["buffer"] * cp.sum(buf))
        self.problem = cp.Problem(cp.Minimize(objective), cons)
        if not self.problem.is_dpp():
            raise AssertionError("subproblem must be DPP to be re-solved without rebuilding")
        # compile now, so that the first solve costs no more than the others and the
        # build time is accounted where it happens; Clarabel is called directly
        self.program: ConeProgram | None = None
        if structure.solver == "clarabel":
            try:
                self.program = ConeProgram(self.problem)
            except UnsupportedProgramError as error:
                logger.warning("%s", error)
        if self.program is None:
            self.problem.get_problem_data(_SOLVER_IDS[structure.solver])

    def forget_solver_state(self) -> None:
        """Drop the solver object kept between solves (it is updated in place), so the
        next solve depends only on the parameters, not on what was solved before; the
        compiled problem stays."""
        self.problem._solver_cache.clear()
        if self.program is not None:
            self.program.forget_solver()

    # ------------------------------------------------------------------ updates
    def set_problem(
        self, scaling: Scaling, start: np.ndarray, goal: np.ndarray, v_lo: np.ndarray,
        v_hi: np.ndarray, sigma_bounds: tuple[float, float], weights: CostWeights,
    ) -> None:
        """Set what is fixed during one planning attempt (unscaled inputs)."""
        self.scaling = sc = scaling
        self.start.value = sc.scale_x(np.asarray(start))
        self.goal.value = sc.scale_x(np.asarray(goal))
        self.v_lo.value, self.v_hi.value = v_lo / sc.Du[0], v_hi / sc.Du[0]
        S = self.structure.sections
        self.sigma_lo.value = np.full(S, sigma_bounds[0] / sc.Ds)
        self.sigma_hi.value = np.full(S, sigma_bounds[1] / sc.Ds)
        for name, p in self.w.items():
            p.value = getattr(weights, name)
        self.w["length"].value = weights.length * sc.Dx[0]  # metres per scaled unit

    def set_reference(
        self, X: np.ndarray, U: np.ndarray, sigma: np.ndarray, disc: Discretisation,
        rows: Rows, radius: float,
    ) -> None:
        """Set the linearisation point, its FOH model, path rows and the trust radius.

        With ``x = Dx x_hat + Cx``, ``u = Du u_hat`` and ``sigma = Ds sigma_hat`` row i of
        the model divided by ``Dx_i`` becomes ``x_hat' = A_hat x_hat + ... + z_hat``.
        """
        sc = self.scaling
        Dx, Cx, Du = sc.Dx, sc.Cx, sc.Du
        M = disc.A.shape[0]
        z = (disc.z + np.einsum("mij,j->mi", disc.A, Cx) - Cx) / Dx
        self.model.value = np.hstack([
            (disc.A * Dx[None, None, :] / Dx[None, :, None]).reshape(M, 9),
            (disc.Bm * Du[None, None, :] / Dx[None, :, None]).reshape(M, 6),
            (disc.Bp * Du[None, None, :] / Dx[None, :, None]).reshape(M, 6),
            disc.S * sc.Ds / Dx, z,
        ])
        if self.structure.rows_per_node:
            D2 = np.concatenate([Dx, Dx])
            self.G.value = (rows.G * D2).reshape(-1, 6)
            self.e.value = (rows.e - rows.G @ np.concatenate([Cx, Cx])).reshape(-1)
        self.Xh_ref.value = sc.scale_x(X)
        self.Uh_ref.value = sc.scale_u(U)
        self.sh_ref.value = sigma / sc.Ds
        self.radius.value = radius

    def solve(self) -> SubproblemSolution:
        """Solve; raise SubproblemError when the solver fails or gives no point.

        The fast options are tried first; a failure is retried once with the solver's
        careful defaults before it is reported."""
        name = self.structure.solver
        attempt = self._solve_clarabel if self.program is not None else self._solve_cvxpy
        found = attempt(_TOLERANCES[name] | _FAST[name])
        if isinstance(found, str) and _FAST[name]:
            found = attempt(_TOLERANCES[name])
        if isinstance(found, str):
            raise SubproblemError(f"{name} {found}")
        sc = self.scaling
        vc, bc = float(np.abs(found.nu).sum()), float(found.buf.sum())
        return SubproblemSolution(
            X=found.Xh * sc.Dx + sc.Cx, U=found.Uh * sc.Du + sc.Cu, sigma=found.sh * sc.Ds,
            cost=found.cost, virtual_control=vc, buffer=bc, solve_time_s=found.solve_time_s,
            solver_iterations=found.iterations,
            virtual_control_penalty=float(self.w["virtual_control"].value * vc),
            buffer_penalty=float(self.w["buffer"].value * bc),
        )

    def _solve_clarabel(self, options: dict) -> _Point | str:
        """One direct Clarabel solve: the variables' values, or what went wrong."""
        assert self.program is not None
        try:
            result = self.program.solve(options)
        except BaseException as error:  # Clarabel's Rust panics are BaseExceptions
            if isinstance(error, (KeyboardInterrupt, SystemExit)):
                raise
            self.program.forget_solver()
            return f"failed: {error}"
        if not result.usable:
            self.program.forget_solver()
            return f"returned status {result.status}"
        x = result.x
        Xh, Uh, sh, nu, buf = (self.program.value(v, x) for v in self._variables)
        return _Point(Xh, Uh, sh, nu, buf, result.cost, result.solve_time_s, result.iterations)

    def _solve_cvxpy(self, options: dict) -> _Point | str:
        """One solve through cvxpy (ECOS): the variables' values, or what went wrong."""
        try:
            self.problem.solve(solver=_SOLVER_IDS[self.structure.solver], **options)
        except cp.error.SolverError as error:
            return f"failed: {error}"
        if self.problem.status not in ("optimal", "optimal_inaccurate") or self.Xh.value is None:
            return f"returned status {self.problem.status}"
        values = [v.value for v in self._variables]
        if not all(np.all(np.isfinite(v)) for v in values):
            return "returned a non-finite point"
        stats = self.problem.solver_stats
        return _Point(*values, float(self.problem.value), float(stats.solve_time or 0.0),
                      int(stats.num_iters or 0))
