"""The subproblem assembled directly as a sparse cone program, in a millisecond.

The form is Clarabel's (QOCO and ECOS take its two halves):

    minimise c'z   subject to   b - A z in K = {0}^p x R+^l x SOC(q_1) x ...,

equalities first (``dims.zero`` rows), then the nonnegative orthant (``dims.nonneg``)
and the second-order cones (``dims.soc`` sizes). Every constraint of
:class:`~planner.subproblem.ConvexSubproblem` is written as an affine expression
``E z + f`` whose terms are numpy arrays of column indices and coefficients, one row
per constraint; an equality ``E z + f = 0`` contributes ``E``, ``-f`` and a cone row
``E z + f in K`` contributes ``-E``, ``f``. No modelling layer, no compilation: the
whole assembly is a few vectorised numpy operations and one COO to CSC conversion,
whatever the number of sections, nodes and path rows.

Path rows that the trust region keeps from binding are left out (see
:func:`binding_rows`): the same optimal value, and most rows near convergence, when the
region is small.

The variables ``z``: scaled states, controls, durations; the virtual control split as
``nu = nu_plus - nu_minus`` (both nonnegative, so ``|nu|`` is linear); the virtual buffer
of each interval (only when there are path rows); one epigraph variable per interval for
its length and one per section and control for the jerk norm; for the l1 trust region
one epigraph variable per state and control entry and per section duration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from planner.subproblem import ConvexSubproblem, ScaledPoint


@dataclass(frozen=True)
class ConeDims:
    """Cone sizes: equality rows, nonnegative rows, and each second-order cone's size."""

    zero: int
    nonneg: int
    soc: tuple[int, ...]


@dataclass(frozen=True)
class ConeProgram:
    """``min z'Pz / 2 + c'z  s.t.  b - A z in K``, K = {0}^zero x R+^nonneg x SOC(q) for q
    in soc: Clarabel's form, rows in that order (A is CSC; ``P``, upper triangular CSC, is
    None for the SCvx subproblems, whose objective is linear). :meth:`equalities` and
    :meth:`cone_rows` split it into the equalities and the cone rows (the form of QOCO
    and ECOS)."""

    c: np.ndarray
    A: sp.csc_matrix
    b: np.ndarray
    dims: ConeDims
    P: sp.csc_matrix | None = None

    @property
    def variables(self) -> int:
        return self.c.size

    def equalities(self) -> tuple[sp.csc_matrix, np.ndarray]:
        """``(A_eq, b_eq)`` of ``A_eq z = b_eq``."""
        return self.A[: self.dims.zero], self.b[: self.dims.zero]

    def cone_rows(self) -> tuple[sp.csc_matrix, np.ndarray]:
        """``(G, h)`` of ``h - G z in R+^nonneg x SOC(q) ...``."""
        return self.A[self.dims.zero:], self.b[self.dims.zero:]


@dataclass(frozen=True)
class Columns:
    """Where each of the subproblem's variables sits in ``z`` (index arrays)."""

    X: np.ndarray
    U: np.ndarray
    sigma: np.ndarray
    nu_plus: np.ndarray
    nu_minus: np.ndarray
    buf: np.ndarray | None

    def point(self, z: np.ndarray, cost: float, solve_s: float,
              iterations: int) -> ScaledPoint:
        """The subproblem's variables read out of a solution vector."""
        buf = np.zeros(self.nu_plus.shape[0]) if self.buf is None else z[self.buf]
        return ScaledPoint(z[self.X], z[self.U], z[self.sigma],
                           z[self.nu_plus] - z[self.nu_minus], buf, cost, solve_s,
                           iterations)


class _Allocator:
    """Hands out consecutive column indices, shaped."""

    def __init__(self) -> None:
        self.n = 0

    def take(self, *shape: int) -> np.ndarray:
        size = int(np.prod(shape))
        cols = np.arange(self.n, self.n + size).reshape(shape)
        self.n += size
        return cols


class _Block:
    """Rows of affine expressions ``sum_k vals[r, k] z[cols[r, k]] + const[r]``."""

    def __init__(self) -> None:
        self.parts: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        self.rows = 0

    def add(self, cols: np.ndarray, vals: np.ndarray | float = 1.0,
            const: np.ndarray | float = 0.0) -> None:
        """Rows with column indices ``cols`` (rows,) or (rows, terms); ``vals`` broadcasts
        against ``cols``, ``const`` against the rows."""
        cols = np.asarray(cols)
        if cols.ndim == 1:
            cols = cols[:, None]
        count, terms = cols.shape
        full_vals = np.empty(cols.shape)
        full_vals[...] = vals
        full_const = np.empty(count)
        full_const[...] = const
        rows = np.repeat(np.arange(self.rows, self.rows + count), terms)
        self.parts.append((rows, cols.ravel(), full_vals.ravel(), full_const))
        self.rows += count

    def triplets(self, sign: float, first_row: int) -> tuple[np.ndarray, ...]:
        """Rows, columns and values of ``sign * E`` (its rows numbered from ``first_row``)
        and ``-sign * f``: with sign +1 an equality's part of ``A, b``, with -1 a cone's."""
        if not self.parts:
            return np.zeros(0, int), np.zeros(0, int), np.zeros(0), np.zeros(0)
        rows, cols, vals, const = (np.concatenate(x) for x in zip(*self.parts, strict=True))
        return rows + first_row, cols, sign * vals, -sign * const


@dataclass(frozen=True)
class RowReach:
    """Each path row's (Q, R) slack at the reference and how far the trust region's
    radius, per unit, can move its ``g . pose``: what :meth:`binding` compares, computed
    once for the several shares of a lazy solve."""

    slack: np.ndarray
    reach: np.ndarray
    radius: float
    keep_all: bool  #: pruning is off: every row counts as binding

    def binding(self, share: float = 1.0) -> np.ndarray:
        """The rows that ``share`` of the trust radius could make bind (see
        :func:`binding_rows`)."""
        radius = share * self.radius
        return (self.slack <= radius * self.reach * (1 + 1e-9) + 1e-9) | (
            self.keep_all and share >= 1)


def row_reach(sub: ConvexSubproblem) -> RowReach:
    """The slack and reach of every path row of ``sub`` (see :func:`binding_rows`)."""
    ref = np.concatenate([sub.X_ref[sub.point_a, :3], sub.X_ref[sub.point_b, :3]], axis=1)
    slack = np.einsum("qrc,qc->qr", sub.G, ref) - sub.e
    g = np.abs(sub.G)
    if sub.trust_norm == "l1":
        reach = g[..., :3].max(axis=-1) + g[..., 3:].max(axis=-1)
    else:
        reach = g.sum(axis=-1)
    return RowReach(slack, reach, sub.radius, not sub.prune)


def binding_rows(sub: ConvexSubproblem, share: float = 1.0) -> np.ndarray:
    """Which path rows (Q, R) can bind inside the trust region (``share`` of it).

    A row ``g . [pose_a, pose_b] >= e`` whose slack at the reference exceeds the most the
    trust region lets ``g . pose`` change cannot be violated by any feasible point: it is
    redundant and leaves the program without changing its optimum. The l1 region moves
    each node's scaled entries by at most ``radius`` in total, so ``g . pose`` changes by
    at most ``radius * max|g|`` per node; the l-inf box by ``radius * sum|g|``. With
    ``share`` below 1: the rows that ``share`` of the radius could make bind, the first
    rows of a lazy solve (:func:`broken_rows`).
    """
    return row_reach(sub).binding(share)


def broken_rows(sub: ConvexSubproblem, point: ScaledPoint, tolerance: float) -> np.ndarray:
    """Which path rows (Q, R) ``point`` breaks by more than ``tolerance`` (m): a point
    of the program without some rows is optimal with them too if it breaks none."""
    poses = np.concatenate([point.Xh[sub.point_a, :3], point.Xh[sub.point_b, :3]], axis=1)
    slack = np.einsum("qrc,qc->qr", sub.G, poses) + point.buf[:, None] - sub.e
    return slack < -tolerance


def binding_bound_rows(sub: ConvexSubproblem) -> np.ndarray:
    """Which rows of ``sub.bound_rows`` (M, R) can bind inside the trust region: as
    :func:`binding_rows`, a row over one state of a node and one control at each end of
    an interval changes by at most ``radius * (|gx| + max(|ga|, |gb|) + ...)``: per node
    by the largest coefficient there in the l1 region, by their sum in the l-inf box."""
    held = sub.bound_rows
    a, b = sub.layout.interval_start, sub.layout.interval_end
    node = np.where(held.at_end[None, :], b[:, None], a[:, None])  # (M, R)
    x = sub.X_ref[node, held.state[None, :]]
    slack = (held.gx * x + held.ga * sub.U_ref[a][:, held.control]
             + held.gb * sub.U_ref[b][:, held.control] - held.e)
    gx, ga, gb = np.abs(held.gx), np.abs(held.ga), np.abs(held.gb)
    if sub.trust_norm == "l1":  # the state shares its node with one of the two controls
        at_b = held.at_end[None, :]
        reach = np.where(at_b, np.maximum(gx, gb) + ga, np.maximum(gx, ga) + gb)
    else:
        reach = gx + ga + gb
    return (slack <= sub.radius * reach * (1 + 1e-9) + 1e-9) | (not sub.prune)


def equality_rows(sub: ConvexSubproblem, X: np.ndarray, U: np.ndarray, sig: np.ndarray,
                  nu_p: np.ndarray | None = None, nu_m: np.ndarray | None = None) -> _Block:
    """The equalities of ``sub`` (expression = 0) over the columns ``X`` (N, n_x), ``U``
    (N, n_u), ``sig`` (S) and the virtual control's ``nu_p``, ``nu_m`` (M, n_x): the FOH
    dynamics, start and goal poses, rests, joins. Without ``nu_p`` and ``nu_m`` the
    dynamics hold exactly (the correction onto the dynamics)."""
    layout = sub.layout
    S, N, M = layout.sections, layout.nodes, layout.intervals
    n_x, n_u = sub.n_x, sub.n_u
    k0, k1 = layout.interval_start, layout.interval_end
    eq = _Block()
    # FOH dynamics: x_{k+1} - A x_k - Bm u_k - Bp u_{k+1} - S sigma - nu_plus + nu_minus - z
    cols = [np.broadcast_to(X[k1][:, :, None], (M, n_x, 1)),
            np.broadcast_to(X[k0][:, None, :], (M, n_x, n_x)),
            np.broadcast_to(U[k0][:, None, :], (M, n_x, n_u)),
            np.broadcast_to(U[k1][:, None, :], (M, n_x, n_u)),
            np.broadcast_to(sig[layout.interval_section][:, None, None], (M, n_x, 1))]
    vals = [np.ones((M, n_x, 1)), -sub.A, -sub.Bm, -sub.Bp, -sub.S[:, :, None]]
    if nu_p is not None and nu_m is not None:
        cols += [nu_p[:, :, None], nu_m[:, :, None]]
        vals += [-np.ones((M, n_x, 1)), np.ones((M, n_x, 1))]
    eq.add(np.concatenate(cols, axis=2).reshape(M * n_x, -1),
           np.concatenate(vals, axis=2).reshape(M * n_x, -1), -sub.z.reshape(-1))
    # start and goal poses, rest at both ends
    eq.add(X[0, :3], 1.0, -sub.start)
    eq.add(X[N - 1, :3], 1.0, -sub.goal)
    for kind, index in sub.rest:
        var = X if kind == "x" else U
        eq.add(var[[0, N - 1], index])
    for kind, index in sub.rest_at_start:
        eq.add((X if kind == "x" else U)[[0], index])
    # joins: states, and the continuous controls, equal across each join
    if S > 1:
        ends, starts = layout.section_end[:-1], layout.section_start[1:]
        pairs = [np.stack([X[ends].ravel(), X[starts].ravel()], axis=1)]
        for j in sub.join_controls:
            pairs.append(np.stack([U[ends, j], U[starts, j]], axis=1))
        eq.add(np.concatenate(pairs), np.array([1.0, -1.0]))
    return eq


def assemble(sub: ConvexSubproblem, path_rows: np.ndarray | None = None
             ) -> tuple[ConeProgram, Columns]:
    """The cone program of ``sub`` and where its variables sit (see the module
    docstring), with the path rows of the mask ``path_rows`` (Q, R; default: those that
    can bind, :func:`binding_rows`)."""
    layout = sub.layout
    S, N, M = layout.sections, layout.nodes, layout.intervals
    n_x, n_u = sub.n_x, sub.n_u
    Q, R = len(sub.point_a), sub.rows_per_interval
    w = sub.weights
    k0 = layout.interval_start
    k1 = layout.interval_end
    sec_of_node = layout.node_section

    # ---- variables
    alloc = _Allocator()
    X, U, sig = alloc.take(N, n_x), alloc.take(N, n_u), alloc.take(S)
    nu_p, nu_m = alloc.take(M, n_x), alloc.take(M, n_x)
    buf = alloc.take(Q) if R else None
    t_len, t_jerk = alloc.take(M), alloc.take(S, n_u)
    l1 = sub.trust_norm == "l1"
    if l1:
        t_x, t_u, t_s = alloc.take(N, n_x), alloc.take(N, n_u), alloc.take(S)
    n = alloc.n

    c = np.zeros(n)
    c[sig] = w.duration
    c[nu_p] = c[nu_m] = w.virtual_control
    if buf is not None:
        c[buf] = w.buffer
    c[t_len] = w.length
    c[t_jerk] = w.jerk

    # ---- equalities (expression = 0)
    eq = equality_rows(sub, X, U, sig, nu_p, nu_m)

    # ---- nonnegative rows (expression >= 0)
    nonneg = _Block()
    # box bounds intersected with the trust region: a bound farther from the reference
    # than the radius cannot bind (every entry moves by at most the radius in either
    # norm), and for the l-inf region the bound and the box fold into one pair of rows
    entries = [(X, sub.X_ref, sub.x_lo, sub.x_hi), (U, sub.U_ref, sub.u_lo, sub.u_hi),
               (sig, sub.sigma_ref, sub.sigma_lo, sub.sigma_hi)]
    for var, ref, lo, hi in entries:
        if not l1:
            lo, hi = np.maximum(lo, ref - sub.radius), np.minimum(hi, ref + sub.radius)
        reach = np.inf if not sub.prune else sub.radius * (1 + 1e-9) + 1e-9
        low = np.isfinite(lo) & (lo >= ref - reach)
        nonneg.add(var[low], 1.0, -lo[low])
        high = np.isfinite(hi) & (hi <= ref + reach)
        nonneg.add(var[high], -1.0, hi[high])
    # states within their bounds between nodes (rows over one state and one control)
    held = sub.bound_rows
    if held.count:
        m, r = np.nonzero(binding_bound_rows(sub))
        node = np.where(held.at_end[r], k1[m], k0[m])
        cols = np.stack([X[node, held.state[r]], U[k0[m], held.control[r]],
                         U[k1[m], held.control[r]]], axis=1)
        vals = np.stack([held.gx[m, r], held.ga[m, r], held.gb[m, r]], axis=1)
        nonneg.add(cols, vals, -held.e[m, r])
    nonneg.add(np.concatenate([nu_p.ravel(), nu_m.ravel()]))
    if buf is not None:
        nonneg.add(buf)
        # path rows: G . [pose_a, pose_b] + buffer - e >= 0, except those the trust
        # region keeps from binding (exact: they cannot be active anywhere feasible)
        q, r = np.nonzero(binding_rows(sub) if path_rows is None else path_rows)
        poses = np.concatenate([X[sub.point_a, :3], X[sub.point_b, :3]], axis=1)  # (Q, 6)
        cols = np.concatenate([poses[q], buf[q][:, None]], axis=1)
        vals = np.concatenate([sub.G[q, r], np.ones((len(q), 1))], axis=1)
        nonneg.add(cols, vals, -sub.e[q, r])
    # the l1 trust region: |z - ref| <= t entrywise, and per node the sum of its t plus
    # its section's at most the radius
    if l1:
        for (var, ref, _, _), t in zip(entries, (t_x, t_u, t_s), strict=True):
            pair = np.stack([t.ravel(), var.ravel()], axis=1)
            nonneg.add(pair, np.array([1.0, -1.0]), ref.ravel())
            nonneg.add(pair, np.array([1.0, 1.0]), -ref.ravel())
        per_node = np.concatenate([t_x, t_u, t_s[sec_of_node][:, None]], axis=1)
        nonneg.add(per_node, -1.0, sub.radius)

    # ---- second-order cones: [t; v] with t >= ||v||
    soc = _Block()
    sizes: list[int] = []
    # length of every interval: t_len >= ||p_{k+1} - p_k||
    cone = np.zeros((M, 3, 2), dtype=int)
    coef = np.zeros((M, 3, 2))
    cone[:, 0, 0], coef[:, 0, 0] = t_len, 1.0
    cone[:, 1:, 0], coef[:, 1:, 0] = X[k1, :2], 1.0
    cone[:, 1:, 1], coef[:, 1:, 1] = X[k0, :2], -1.0
    cone[:, 0, 1] = t_len  # a zero-coefficient filler keeps the rows rectangular
    soc.add(cone.reshape(M * 3, 2), coef.reshape(M * 3, 2))
    sizes += [3] * M
    # jerk of every section and control: t_jerk >= ||u_{k+1} - u_k|| over the section
    for s, Us in enumerate(layout.split(U)):  # Us (K, n_u): this section's columns
        K = len(Us)
        cone = np.zeros((n_u, K, 2), dtype=int)
        coef = np.zeros((n_u, K, 2))
        cone[:, 0, 0], coef[:, 0, 0] = t_jerk[s], 1.0
        cone[:, 0, 1] = t_jerk[s]
        cone[:, 1:, 0], coef[:, 1:, 0] = Us[1:].T, 1.0
        cone[:, 1:, 1], coef[:, 1:, 1] = Us[:-1].T, -1.0
        soc.add(cone.reshape(n_u * K, 2), coef.reshape(n_u * K, 2))
        sizes += [K] * n_u

    parts = [eq.triplets(1.0, 0), nonneg.triplets(-1.0, eq.rows),
             soc.triplets(-1.0, eq.rows + nonneg.rows)]
    rows, cols, vals, b = (np.concatenate(x) for x in zip(*parts, strict=True))
    keep = vals != 0.0  # exact zeros (e.g. a Jacobian's structural zeros) are dropped
    A = sp.csc_matrix((vals[keep], (rows[keep], cols[keep])),
                      shape=(eq.rows + nonneg.rows + soc.rows, n))
    A.sort_indices()
    program = ConeProgram(c, A, b, ConeDims(eq.rows, nonneg.rows, tuple(sizes)))
    return program, Columns(X, U, sig, nu_p, nu_m, buf)
