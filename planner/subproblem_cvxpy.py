"""The subproblem in cvxpy: the readable specification, and a selectable backend.

This module states :class:`~planner.subproblem.ConvexSubproblem` as a cvxpy DPP problem:
every number that changes between iterations is a ``cp.Parameter``, so one compiled
problem serves every subproblem of the same shape. It is the reference the direct
assembly (:mod:`planner.conic`) is tested against, and the backend for users who want
cvxpy's checks or another of its solvers. Compiling costs seconds per shape (cvxpy's
canonicalisation of parameter-times-variable products); the direct path costs none.
cvxpy is imported only when this backend is used.
"""

from __future__ import annotations

from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from planner.subproblem import ConvexSubproblem, ScaledPoint


@dataclass(frozen=True)
class Shape:
    """What fixes the compiled problem: sizes, boundary structure, trust norm and which
    bounds are finite."""

    section_nodes: tuple[int, ...]
    n_x: int
    n_u: int
    rows_per_interval: int
    rest: tuple[tuple[str, int], ...]
    rest_at_start: tuple[tuple[str, int], ...]
    join_controls: tuple[int, ...]
    trust_norm: str
    finite: tuple[bytes, ...]
    held: tuple[tuple[int, int, bool], ...]

    @classmethod
    def of(cls, sub: ConvexSubproblem) -> Shape:
        finite = tuple(np.packbits(np.isfinite(b)).tobytes() + bytes(str(b.shape), "ascii")
                       for b in (sub.x_lo, sub.x_hi, sub.u_lo, sub.u_hi))
        return cls(sub.layout.section_nodes, sub.n_x, sub.n_u,
                   sub.rows_per_interval, sub.rest, sub.rest_at_start, sub.join_controls,
                   sub.trust_norm, finite,
                   tuple(zip(sub.bound_rows.state.tolist(), sub.bound_rows.control.tolist(),
                             sub.bound_rows.at_end.tolist(), strict=True)))


class CvxpySubproblem:
    """One compiled DPP problem of a :class:`Shape`, re-solved for new numbers."""

    def __init__(self, sub: ConvexSubproblem) -> None:
        self.shape = Shape.of(sub)
        layout = sub.layout
        S, N, M = layout.sections, layout.nodes, layout.intervals
        n_x, n_u, R = sub.n_x, sub.n_u, sub.rows_per_interval
        Q = len(sub.point_a)
        k0 = layout.interval_start
        k1 = layout.interval_end
        P = cp.Parameter

        # ---- variables (scaled)
        self.Xh = Xh = cp.Variable((N, n_x), name="x_hat")
        self.Uh = Uh = cp.Variable((N, n_u), name="u_hat")
        self.sh = sh = cp.Variable(S, name="sigma_hat")
        self.nu = nu = cp.Variable((M, n_x), name="virtual_control")
        self.buf = buf = cp.Variable(Q, name="virtual_buffer")

        # ---- parameters: every coefficient multiplies a variable directly (DPP)
        self.A = [[P(M, name=f"A{i}{j}") for j in range(n_x)] for i in range(n_x)]
        self.Bm = [[P(M, name=f"Bm{i}{j}") for j in range(n_u)] for i in range(n_x)]
        self.Bp = [[P(M, name=f"Bp{i}{j}") for j in range(n_u)] for i in range(n_x)]
        self.S = [P(M, name=f"S{i}") for i in range(n_x)]
        self.z = P((M, n_x), name="z")
        self.start, self.goal = P(3, name="start"), P(3, name="goal")
        self.masks = [np.isfinite(b) for b in (sub.x_lo, sub.x_hi, sub.u_lo, sub.u_hi)]
        self.box = [P(int(m.sum()), name=name) for m, name in
                    zip(self.masks, ("x_lo", "x_hi", "u_lo", "u_hi"), strict=True)]
        self.sigma_lo, self.sigma_hi = P(S, name="sigma_lo"), P(S, name="sigma_hi")
        self.G = P((Q * R, 6), name="G")
        self.e = P(Q * R, name="e")
        self.X_ref, self.U_ref = P((N, n_x), name="X_ref"), P((N, n_u), name="U_ref")
        self.sigma_ref = P(S, name="sigma_ref")
        self.radius = P(nonneg=True, name="trust_radius")
        self.w = {name: P(nonneg=True, name=f"w_{name}") for name in
                  ("duration", "virtual_control", "jerk", "length", "buffer")}

        cons = []
        # linearised FOH dynamics with virtual control
        sig = sh[layout.interval_section]
        for i in range(n_x):
            rhs = cp.multiply(self.S[i], sig) + self.z[:, i]
            for j in range(n_x):
                rhs = rhs + cp.multiply(self.A[i][j], Xh[k0, j])
            for j in range(n_u):
                rhs = rhs + cp.multiply(self.Bm[i][j], Uh[k0, j])
                rhs = rhs + cp.multiply(self.Bp[i][j], Uh[k1, j])
            cons.append(Xh[k1, i] - rhs == nu[:, i])
        # boundary conditions and joins
        cons += [Xh[0, :3] == self.start, Xh[N - 1, :3] == self.goal]
        for kind, index in sub.rest:
            var = Xh if kind == "x" else Uh
            cons += [var[0, index] == 0, var[N - 1, index] == 0]
        for kind, index in sub.rest_at_start:
            cons.append((Xh if kind == "x" else Uh)[0, index] == 0)
        if S > 1:
            ends, starts = layout.section_end[:-1], layout.section_start[1:]
            cons.append(Xh[ends] == Xh[starts])
            for j in sub.join_controls:
                cons.append(Uh[ends, j] == Uh[starts, j])
        # box bounds
        for var, mask, bound, lower in ((Xh, self.masks[0], self.box[0], True),
                                        (Xh, self.masks[1], self.box[1], False),
                                        (Uh, self.masks[2], self.box[2], True),
                                        (Uh, self.masks[3], self.box[3], False)):
            if mask.any():
                entries = cp.vec(var, order="C")[np.flatnonzero(mask.ravel())]
                cons.append(entries >= bound if lower else entries <= bound)
        cons += [sh >= self.sigma_lo, sh <= self.sigma_hi, buf >= 0]
        # states within their bounds between nodes
        held = sub.bound_rows
        self.held = [tuple(P(M, name=f"{name}{r}") for name in
                           ("held_gx", "held_ga", "held_gb", "held_e"))
                     for r in range(held.count)]
        for (gx, ga, gb, e), i, j, at_end in zip(self.held, held.state, held.control,
                                                 held.at_end, strict=True):
            node = k1 if at_end else k0
            cons.append(cp.multiply(gx, Xh[node, int(i)]) + cp.multiply(ga, Uh[k0, int(j)])
                        + cp.multiply(gb, Uh[k1, int(j)]) >= e)
        # path rows over both nodes of each interval, with a virtual buffer per interval
        if R:
            rep = np.repeat(np.arange(Q), R)
            a, b = np.repeat(sub.point_a, R), np.repeat(sub.point_b, R)
            lhs = (sum(cp.multiply(self.G[:, i], Xh[a, i]) for i in range(3))
                   + sum(cp.multiply(self.G[:, i + 3], Xh[b, i]) for i in range(3)))
            cons.append(lhs + buf[rep] >= self.e)
        # hard trust region
        dX, dU, ds = Xh - self.X_ref, Uh - self.U_ref, sh - self.sigma_ref
        if sub.trust_norm == "l1":
            step = (cp.sum(cp.abs(dX), axis=1) + cp.sum(cp.abs(dU), axis=1)
                    + cp.abs(ds)[layout.node_section])
            cons.append(step <= self.radius)
        else:
            cons += [cp.abs(dX) <= self.radius, cp.abs(dU) <= self.radius,
                     cp.abs(ds) <= self.radius]

        # ---- cost (the paper's norms)
        jerk = 0
        length = 0
        for first, last in zip(layout.section_start, layout.section_end, strict=True):
            rows = slice(int(first), int(last) + 1)
            dUs = Uh[rows][1:] - Uh[rows][:-1]
            jerk = jerk + sum(cp.norm(dUs[:, j], 2) for j in range(n_u))
            dP = Xh[rows][1:, :2] - Xh[rows][:-1, :2]
            length = length + cp.sum(cp.norm(dP, 2, axis=1))
        objective = (self.w["duration"] * cp.sum(sh)
                     + self.w["virtual_control"] * cp.sum(cp.abs(nu))
                     + self.w["jerk"] * jerk + self.w["length"] * length
                     + self.w["buffer"] * cp.sum(buf))
        self.problem = cp.Problem(cp.Minimize(objective), cons)
        if not self.problem.is_dpp():
            raise AssertionError("the subproblem must be DPP to be re-solved without rebuilding")

    def set(self, sub: ConvexSubproblem) -> None:
        """Give every parameter its value from ``sub`` (of this problem's shape)."""
        for i in range(sub.n_x):
            for j in range(sub.n_x):
                self.A[i][j].value = sub.A[:, i, j]
            for j in range(sub.n_u):
                self.Bm[i][j].value = sub.Bm[:, i, j]
                self.Bp[i][j].value = sub.Bp[:, i, j]
            self.S[i].value = sub.S[:, i]
        self.z.value = sub.z
        self.start.value, self.goal.value = sub.start, sub.goal
        for p, mask, bound in zip(self.box, self.masks, (sub.x_lo, sub.x_hi, sub.u_lo, sub.u_hi),
                                  strict=True):
            p.value = bound[mask]
        self.sigma_lo.value, self.sigma_hi.value = sub.sigma_lo, sub.sigma_hi
        rows = sub.bound_rows
        for r, (gx, ga, gb, e) in enumerate(self.held):
            gx.value, ga.value, gb.value = rows.gx[:, r], rows.ga[:, r], rows.gb[:, r]
            e.value = rows.e[:, r]
        if sub.rows_per_interval:
            self.G.value = sub.G.reshape(-1, 6)
            self.e.value = sub.e.reshape(-1)
        self.X_ref.value, self.U_ref.value = sub.X_ref, sub.U_ref
        self.sigma_ref.value = sub.sigma_ref
        self.radius.value = sub.radius
        w = sub.weights
        for name, p in self.w.items():
            p.value = getattr(w, name)

    def solve(self, sub: ConvexSubproblem, solver: str, options: dict) -> ScaledPoint | str:
        """The optimal point for ``sub``'s numbers, or what went wrong. ``warm_start=False``
        makes cvxpy build a new solver object for every solve."""
        self.set(sub)
        try:
            self.problem.solve(solver=solver.upper(), warm_start=False, **options)
        except cp.error.SolverError as error:
            return f"failed: {error}"
        if self.problem.status not in ("optimal", "optimal_inaccurate") or self.Xh.value is None:
            return f"returned status {self.problem.status}"
        values = [v.value for v in (self.Xh, self.Uh, self.sh, self.nu, self.buf)]
        if not all(np.all(np.isfinite(v)) for v in values):
            return "returned a non-finite point"
        stats = self.problem.solver_stats
        return ScaledPoint(*values, float(self.problem.value), float(stats.solve_time or 0.0),
                           int(stats.num_iters or 0))
