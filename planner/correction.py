"""A correction onto the dynamics: the last few subproblems of a plan in one small QP.

Near convergence an accepted SCvx step leaves dynamics defects of the order of its
square, and the loop used to spend one or two more subproblems (each a trust region, a
virtual control, the path rows) only to bring them, and the re-simulated end, within
tolerance. The smallest scaled step that cancels the defects of the dynamics linearised
at the point, keeps every equality of the subproblem (start and goal poses, rests,
joins) and stays within the box bounds and the rows that hold states within their
bounds between nodes does the same in one quadratic program without cones: a
Gauss-Newton step onto the dynamics, Nocedal & Wright's second-order correction (18.3).
Its own defects are of the order of its square. The SCvx loop also uses it on a
rejected step, before solving again (:func:`planner.scvx.recover`).

Only bounds within :data:`NEAR` of binding enter the QP; the corrected point is then
checked against all of them, so the result is the same as with every bound in it or is
refused.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from planner.conic import ConeDims, ConeProgram, equality_rows
from planner.constraints.rows import stack_rows
from planner.discretisation import Discretisation
from planner.solvers import FAST, solve_cone
from planner.subproblem import ConvexSubproblem, SubproblemSetup

#: Scaled slack below which a bound enters the QP. A correction moves entries by about
#: the defects (1e-2 scaled at most); one that moves a left-out bound's entries further
#: is refused by the final check.
NEAR = 0.05
#: The corrected point may break a scaled bound by at most this (the SCvx solver's own
#: feasibility tolerance).
BOUND_SLACK = 1e-6
#: Clarabel's tolerances for the QP: tight, it is solved once.
TOLERANCES = {"tol_gap_abs": 1e-8, "tol_gap_rel": 1e-8, "tol_feas": 1e-8}


def dynamics_correction(setup: SubproblemSetup, X: np.ndarray, U: np.ndarray,
                        sigma: np.ndarray, disc: Discretisation
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """``(X, U, sigma)`` (physical units) moved by the least-norm scaled step that
    satisfies the equalities of the subproblem linearised at it, with no virtual
    control, and keeps its bounds; ``disc`` is the point's discretisation. None when the
    QP has no usable answer or the answer breaks a bound."""
    sub = setup.linearised(X, U, sigma, disc, stack_rows([], len(setup.point_a)), 0.0)
    z = np.concatenate([sub.X_ref.ravel(), sub.U_ref.ravel(), sub.sigma_ref.ravel()])
    J, b_eq = exact_equalities(sub)  # J z = b_eq
    C, d = bounds_as_rows(sub)  # C z >= d
    slack = C @ z - d
    near = slack <= NEAR
    # min |step|^2 / 2  s.t.  J step = b_eq - J z,  C step + slack >= 0 (near rows)
    qp = ConeProgram(np.zeros(z.size), sp.vstack([J, -C[near]]).tocsc(),
                     np.concatenate([b_eq - J @ z, slack[near]]),
                     ConeDims(J.shape[0], int(near.sum()), ()),
                     sp.identity(z.size, format="csc"))
    # Clarabel's fast options first (no iterative refinement, as for the subproblems; the
    # answer is checked below), its careful defaults on a failure
    answer = solve_cone(qp, "clarabel", TOLERANCES | FAST["clarabel"])
    if not answer.usable:
        answer = solve_cone(qp, "clarabel", TOLERANCES)
    if not answer.usable:
        return None
    moved = z + answer.z
    if np.any(C @ moved < d - BOUND_SLACK):
        return None
    Xc, Uc, Sc = _columns(sub)
    sc = setup.scaling
    return sc.unscale_x(moved[Xc]), sc.unscale_u(moved[Uc]), moved[Sc] * sc.Ds


def _columns(sub: ConvexSubproblem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where X (N, n_x), U (N, n_u) and sigma (S) sit in ``z = [X, U, sigma]`` (each
    array flattened row by row)."""
    N, n_x, n_u = sub.layout.nodes, sub.n_x, sub.n_u
    Xc = np.arange(N * n_x).reshape(N, n_x)
    Uc = N * n_x + np.arange(N * n_u).reshape(N, n_u)
    return Xc, Uc, N * (n_x + n_u) + np.arange(sub.layout.sections)


def exact_equalities(sub: ConvexSubproblem) -> tuple[sp.csr_matrix, np.ndarray]:
    """``(J, b)`` of the equalities of ``sub`` without virtual control, ``J z = b`` over
    ``z = [X, U, sigma]`` (:func:`planner.conic.equality_rows`)."""
    Xc, Uc, Sc = _columns(sub)
    rows, cols, vals, b = equality_rows(sub, Xc, Uc, Sc).triplets(1.0, 0)
    keep = vals != 0.0  # as conic.assemble drops exact zeros
    J = sp.csr_matrix((vals[keep], (rows[keep], cols[keep])), shape=(len(b), Sc[-1] + 1))
    return J, b


def bounds_as_rows(sub: ConvexSubproblem) -> tuple[sp.csr_matrix, np.ndarray]:
    """The box bounds and the rows between nodes of ``sub`` as ``C z >= d`` over
    ``z = [X, U, sigma]`` (scaled, each array flattened row by row)."""
    N, n_x, n_u, S = sub.layout.nodes, sub.n_x, sub.n_u, sub.layout.sections
    Xc, Uc, _ = _columns(sub)
    lo = np.concatenate([sub.x_lo.ravel(), sub.u_lo.ravel(), sub.sigma_lo])
    hi = np.concatenate([sub.x_hi.ravel(), sub.u_hi.ravel(), sub.sigma_hi])
    low, high = np.flatnonzero(np.isfinite(lo)), np.flatnonzero(np.isfinite(hi))
    rows = [np.arange(len(low)), len(low) + np.arange(len(high))]
    cols, vals = [low, high], [np.ones(len(low)), -np.ones(len(high))]
    d = [lo[low], -hi[high]]
    count = len(low) + len(high)
    held = sub.bound_rows
    if held.count:
        a, b = sub.layout.interval_start, sub.layout.interval_end
        m, r = (index.ravel() for index in np.indices(held.gx.shape))
        node = np.where(held.at_end[r], b[m], a[m])
        terms = ((Xc[node, held.state[r]], held.gx[m, r]),
                 (Uc[a[m], held.control[r]], held.ga[m, r]),
                 (Uc[b[m], held.control[r]], held.gb[m, r]))
        for c, v in terms:
            rows.append(count + np.arange(len(m)))
            cols.append(c)
            vals.append(v)
        d.append(held.e[m, r])
        count += len(m)
    C = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(count, N * (n_x + n_u) + S))
    return C, np.concatenate(d)
