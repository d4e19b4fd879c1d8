"""The convex subproblem of one SCvx iteration, as numbers both backends read.

Around a reference ``(X, U, sigma)`` the subproblem is the SOCP

    minimise    w_d sum(sigma) + w_nu ||nu||_1 + w_j sum_sections ||dU||_2
                + w_l sum ||dP||_2 + w_b sum(buffer)
    subject to  x_{k+1} = A x_k + Bm u_k + Bp u_{k+1} + S sigma + z + nu   (FOH dynamics)
                start and goal poses, rest at both ends (and at the start), continuity
                at joins,
                box bounds on states, controls and durations,
                G [pose_a, pose_b] + buffer >= e                            (path rows)
                lo <= x_i -+ c (u_j,a - u_j,b) <= hi   (bounds between nodes, BoundRows)
                ||step of each node|| <= trust radius                        (l1 or l-inf)

in scaled variables ``x = Dx x_hat + Cx`` (the car model chooses the scales).
:class:`SubproblemSetup` holds what is fixed during one planning attempt;
:meth:`SubproblemSetup.linearised` turns a reference into a :class:`ConvexSubproblem`,
the scaled numbers. :mod:`planner.conic` assembles them into a sparse cone program for
Clarabel, QOCO or ECOS directly; :mod:`planner.subproblem_cvxpy` states the same problem
in cvxpy, the readable specification and a selectable backend.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from park_env.vehicle import Vehicle
from planner.constraints.rows import Rows
from planner.discretisation import Discretisation, Layout
from planner.model import POSE, CarModel, NodeBounds
from planner.scaling import Scaling
from planner.settings import CostWeights

TrustNorm = Literal["l1", "inf"]


class SubproblemError(RuntimeError):
    """The convex solver failed or returned no usable point."""


#: The rows of :class:`BoundRows` use the reference's interval durations times this: above
#: 1, so that they still suffice when the step lengthens the sections a little.
BETWEEN_NODES_FACTOR = 1.1


#: Sweeps of :func:`bounded_changes` for a guess, and for one clipped exactly.
GUESS_SWEEPS, EXACT_SWEEPS = 2, 100


def bounded_changes(u: np.ndarray, a: np.ndarray, b: np.ndarray, allowed: np.ndarray,
                    exact: bool = False) -> np.ndarray:
    """``u`` (N,) with its changes over the intervals m (node ``a_m`` to ``b_m``, in node
    order) cut towards ``|u[a_m] - u[b_m]| <= allowed_m``: each sweep visits the intervals
    in order and cuts a change that is too large, the two ends meeting half way. A cut
    moves the neighbours, so two sweeps leave some changes a little too large, which the
    first SCvx steps mend. ``exact``: sweeps until none is left (at most
    ``EXACT_SWEEPS``), then a forward pass that clamps each node to the reach of the one
    before it, so that every bound holds."""
    u = u.copy()
    for _ in range(EXACT_SWEEPS if exact else GUESS_SWEEPS):
        if np.all(np.abs(u[a] - u[b]) <= allowed):
            return u
        for m in range(len(a)):
            change = u[a[m]] - u[b[m]]
            if abs(change) > allowed[m]:
                middle = (u[a[m]] + u[b[m]]) / 2
                half = math.copysign(allowed[m] / 2, change)
                u[a[m]], u[b[m]] = middle + half, middle - half
    if exact:
        for m in range(len(a)):
            u[b[m]] = min(max(u[b[m]], u[a[m]] - allowed[m]), u[a[m]] + allowed[m])
    return u


@dataclass(frozen=True)
class BoundRows:
    """Rows that keep a state within its bounds between nodes, where its rate (a control,
    first-order hold) changes within the interval: for every interval m from node a to
    node b, ``gx[m, r] * x[n, state[r]] + ga[m, r] * u[a, control[r]] + gb[m, r] *
    u[b, control[r]] >= e[m, r]``, with n = b where ``at_end[r]`` and n = a otherwise.

    Over an interval of ``dt`` the state is a quadratic of time; where its rate falls
    (``u_a > u_b``) it rises above the chord between its two node values by at most
    ``dt (u_a - u_b) / 8``, so ``x_n + c (u_a - u_b) <= hi`` at both nodes with
    ``c >= dt / 8`` keeps it below ``hi`` all along (and likewise above ``lo`` where the
    rate rises): four rows per interval and pair. A rate that does not change costs
    nothing; ``c`` is taken from the reference's section durations
    (:data:`BETWEEN_NODES_FACTOR`).

    Attributes: state, control (R,) column indices, at_end (R,) bool; gx, ga, gb, e (M, R).
    """

    state: np.ndarray
    control: np.ndarray
    at_end: np.ndarray
    gx: np.ndarray
    ga: np.ndarray
    gb: np.ndarray
    e: np.ndarray

    @property
    def count(self) -> int:
        return len(self.state)


@dataclass(frozen=True)
class ConvexSubproblem:
    """One subproblem in scaled variables (hat quantities; see the module docstring).

    Attributes:
        layout: sections and nodes; n_x, n_u: state and control sizes.
        A, Bm, Bp, S, z: the scaled FOH model of every interval (M, n_x, ...).
        start, goal: scaled start and goal poses (3,).
        rest: ``("x" | "u", index)`` entries that are zero at the first and last node;
            rest_at_start: entries that are zero at the first node only.
        bound_rows: scaled rows keeping states within bounds between nodes.
        join_controls: control indices continuous at joins (states always are).
        x_lo, x_hi (N, n_x), u_lo, u_hi (N, n_u), sigma_lo, sigma_hi (S,): scaled box
            bounds, ``inf`` where unconstrained.
        G (Q, R, 6), e (Q, R): scaled path rows over ``[pose_a, pose_b]`` of each interval
            (``point_a``, ``point_b`` its two nodes); R may be 0.
        X_ref, U_ref, sigma_ref: the scaled reference; radius: the trust radius;
            trust_norm: ``"l1"`` per node over state, control and the section's duration,
            or ``"inf"`` (a box on every entry).
        weights: cost weights, ``length`` per scaled length unit.
        prune: leave out the rows the trust region keeps from binding (exact; see
            :func:`planner.conic.binding_rows`).
    """

    layout: Layout
    n_x: int
    n_u: int
    A: np.ndarray
    Bm: np.ndarray
    Bp: np.ndarray
    S: np.ndarray
    z: np.ndarray
    start: np.ndarray
    goal: np.ndarray
    rest: tuple[tuple[str, int], ...]
    rest_at_start: tuple[tuple[str, int], ...]
    join_controls: tuple[int, ...]
    x_lo: np.ndarray
    x_hi: np.ndarray
    u_lo: np.ndarray
    u_hi: np.ndarray
    bound_rows: BoundRows
    sigma_lo: np.ndarray
    sigma_hi: np.ndarray
    G: np.ndarray
    e: np.ndarray
    point_a: np.ndarray
    point_b: np.ndarray
    X_ref: np.ndarray
    U_ref: np.ndarray
    sigma_ref: np.ndarray
    radius: float
    trust_norm: TrustNorm
    weights: CostWeights
    prune: bool = True

    @property
    def rows_per_interval(self) -> int:
        return self.e.shape[1]


@dataclass(frozen=True)
class ScaledPoint:
    """A solver's answer in scaled variables, with its objective value, the solver's own
    time (s) and iteration count."""

    Xh: np.ndarray
    Uh: np.ndarray
    sh: np.ndarray
    nu: np.ndarray
    buf: np.ndarray
    cost: float
    solve_s: float
    iterations: int


@dataclass(frozen=True)
class SubproblemSolution:
    """Optimal point of one subproblem, unscaled: ``cost`` is the subproblem's objective
    and ``smooth_cost`` the same without the penalties on the virtual control and the
    virtual buffer (what relaxes the dynamics and the path rows)."""

    X: np.ndarray
    U: np.ndarray
    sigma: np.ndarray
    cost: float
    smooth_cost: float


@dataclass(frozen=True)
class SubproblemSetup:
    """What stays fixed during one planning attempt, in physical units.

    Attributes:
        model: the car model; layout: sections and nodes; scaling: the solver's scales.
        start, goal: poses (m, m, rad), the goal's heading unwrapped to match the guess.
        bounds: box bounds of every node; sigma_bounds: (lowest, highest) section
            duration (s).
        weights: cost weights; trust_norm: see :class:`ConvexSubproblem`.
        steer_continuous: steering also continuous at joins.
        prune: see :class:`ConvexSubproblem`.
    """

    model: CarModel
    layout: Layout
    scaling: Scaling
    start: np.ndarray
    goal: np.ndarray
    bounds: NodeBounds
    sigma_bounds: tuple[float, float]
    weights: CostWeights
    trust_norm: TrustNorm = "l1"
    steer_continuous: bool = False
    prune: bool = True

    @classmethod
    def for_guess(cls, model: CarModel, layout: Layout, vehicle: Vehicle,
                  box: tuple[float, float, float, float], start: np.ndarray, goal: np.ndarray,
                  directions: tuple[int, ...], nominal_duration: float,
                  max_duration_s: float, weights: CostWeights, trust_norm: TrustNorm = "l1",
                  steer_continuous: bool = False, prune: bool = True) -> SubproblemSetup:
        """The set-up of an attempt from a guess's gear pattern and the workspace box."""
        node_gear = np.array(directions, dtype=float)[layout.node_section]
        return cls(model, layout, model.scaling(box, vehicle, nominal_duration),
                   np.asarray(start, dtype=float), np.asarray(goal, dtype=float),
                   model.bounds(vehicle, node_gear), (1e-3, max_duration_s), weights,
                   trust_norm, steer_continuous, prune)

    @property
    def point_a(self) -> np.ndarray:
        """The first node of every interval, where path rows hold with ``point_b``."""
        return self.layout.interval_start

    @property
    def point_b(self) -> np.ndarray:
        return self.layout.interval_end

    def linearised(self, X: np.ndarray, U: np.ndarray, sigma: np.ndarray,
                   disc: Discretisation, rows: Rows, radius: float) -> ConvexSubproblem:
        """The subproblem around ``(X, U, sigma)`` with its FOH model and path rows.

        With ``x = Dx x_hat + Cx``, ``u = Du u_hat + Cu`` and ``sigma = Ds sigma_hat``, row i
        of the model divided by ``Dx_i`` becomes ``x_hat' = A_hat x_hat + ... + z_hat``.
        """
        sc, model, S = self.scaling, self.model, self.layout.sections
        Dx, Cx, Du, Cu = sc.Dx, sc.Cx, sc.Du, sc.Cu
        z = (disc.z + np.einsum("mij,j->mi", disc.A, Cx) + np.einsum("mij,j->mi", disc.Bm, Cu)
             + np.einsum("mij,j->mi", disc.Bp, Cu) - Cx) / Dx
        pose_D = np.concatenate([Dx[POSE], Dx[POSE]])
        pose_C = np.concatenate([Cx[POSE], Cx[POSE]])
        bounds = self.bounds
        w = self.weights
        return ConvexSubproblem(
            layout=self.layout, n_x=model.n_x, n_u=model.n_u,
            A=disc.A * Dx[None, None, :] / Dx[None, :, None],
            Bm=disc.Bm * Du[None, None, :] / Dx[None, :, None],
            Bp=disc.Bp * Du[None, None, :] / Dx[None, :, None],
            S=disc.S * sc.Ds / Dx, z=z,
            start=(self.start - Cx[POSE]) / Dx[POSE], goal=(self.goal - Cx[POSE]) / Dx[POSE],
            rest=model.rest, rest_at_start=model.rest_at_start,
            join_controls=tuple(model.join_controls)
            + (tuple(model.steer_join_controls) if self.steer_continuous else ()),
            x_lo=sc.scale_x(bounds.x_lo), x_hi=sc.scale_x(bounds.x_hi),
            u_lo=sc.scale_u(bounds.u_lo), u_hi=sc.scale_u(bounds.u_hi),
            bound_rows=self._scaled(self.bound_rows(sigma)),
            sigma_lo=np.full(S, self.sigma_bounds[0] / sc.Ds),
            sigma_hi=np.full(S, self.sigma_bounds[1] / sc.Ds),
            G=rows.G * pose_D, e=rows.e - rows.G @ pose_C,
            point_a=self.point_a, point_b=self.point_b,
            X_ref=sc.scale_x(X), U_ref=sc.scale_u(U), sigma_ref=sigma / sc.Ds,
            radius=float(radius), trust_norm=self.trust_norm,
            weights=CostWeights(w.duration, w.virtual_control, w.jerk,
                                w.length * float(Dx[0]), w.buffer),
            prune=self.prune,
        )

    def _reach(self, sigma: np.ndarray) -> np.ndarray:
        """``c`` of :class:`BoundRows` for every interval (s)."""
        dt = sigma[self.layout.interval_section] / self.layout.intervals_in_section
        return BETWEEN_NODES_FACTOR * dt / 8

    def _held_pairs(self) -> list[tuple[int, int]]:
        return [(i, j) for i, j in self.model.held_between_nodes
                if np.all(np.isfinite(self.bounds.x_lo[:, i]))
                and np.all(np.isfinite(self.bounds.x_hi[:, i]))]

    def bound_rows(self, sigma: np.ndarray) -> BoundRows:
        """The rows of :class:`BoundRows` (physical units) for the model's
        ``held_between_nodes`` pairs, with the section durations ``sigma`` (s)."""
        a, b = self.layout.interval_start, self.layout.interval_end
        c = self._reach(sigma)
        rows: list[tuple[int, int, bool, float, np.ndarray, np.ndarray]] = []
        for i, j in self._held_pairs():
            lo, hi = self.bounds.x_lo[:, i], self.bounds.x_hi[:, i]
            for at_end in (False, True):
                node = b if at_end else a
                # below hi where the rate falls, above lo where it rises
                rows.append((i, j, at_end, -1.0, -hi[node], -c))
                rows.append((i, j, at_end, 1.0, lo[node], c))
        M = self.layout.intervals
        if not rows:
            empty = np.zeros((M, 0))
            return BoundRows(np.zeros(0, int), np.zeros(0, int), np.zeros(0, bool), empty,
                             empty, empty, empty)
        state, control, at_end, sign, e, ga = zip(*rows, strict=True)
        return BoundRows(np.array(state), np.array(control), np.array(at_end),
                         np.tile(np.array(sign), (M, 1)), np.stack(ga, 1),
                         -np.stack(ga, 1), np.stack(e, 1))

    def _scaled(self, rows: BoundRows) -> BoundRows:
        sc = self.scaling
        s, c = rows.state, rows.control
        return BoundRows(s, c, rows.at_end, rows.gx * sc.Dx[s], rows.ga * sc.Du[c],
                         rows.gb * sc.Du[c],
                         rows.e - rows.gx * sc.Cx[s] - (rows.ga + rows.gb) * sc.Cu[c])

    def clip(self, X: np.ndarray, U: np.ndarray, sigma: np.ndarray,
             exact: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """A guess moved inside the box bounds and towards the :class:`BoundRows` (a
        reference outside them cannot be converged to): where a held state is too near
        its bound for the change of its rate over an interval, the change is cut
        (:func:`bounded_changes`, inside them all with ``exact``; the states stay, so
        joins and rests still hold)."""
        X, U = self.bounds.clip(X, U)
        c = self._reach(sigma)
        a, b = self.layout.interval_start, self.layout.interval_end
        for i, j in self._held_pairs():
            lo, hi = self.bounds.x_lo[:, i], self.bounds.x_hi[:, i]
            room = np.minimum(hi - X[:, i], X[:, i] - lo)  # (N,) m, rad, ...: >= 0, clipped
            U[:, j] = bounded_changes(U[:, j], a, b, np.minimum(room[a], room[b]) / c, exact)
        return X, U

    def unscaled(self, point: ScaledPoint) -> SubproblemSolution:
        """The solver's point in physical units, with the penalties taken off its cost."""
        sc, w = self.scaling, self.weights
        vc, bc = float(np.abs(point.nu).sum()), float(point.buf.sum())
        return SubproblemSolution(
            X=sc.unscale_x(point.Xh), U=sc.unscale_u(point.Uh), sigma=point.sh * sc.Ds,
            cost=point.cost,
            smooth_cost=point.cost - w.virtual_control * vc - w.buffer * bc,
        )

    def cost_terms(self, X: np.ndarray, U: np.ndarray, sigma: np.ndarray) -> float:
        """The smooth cost terms (duration, jerk, length) of a path, evaluated numerically
        exactly as the subproblem's objective does."""
        layout, sc, w = self.layout, self.scaling, self.weights
        jerk = np.concatenate([np.linalg.norm(np.diff(Uh, axis=0), axis=0)
                               for Uh in layout.split(sc.scale_u(U))]).sum()
        length = np.concatenate([np.linalg.norm(np.diff(P, axis=0), axis=1)
                                 for P in layout.split(X[:, :2])]).sum()
        return float(w.duration * np.sum(sigma / sc.Ds) + w.jerk * jerk + w.length * length)
