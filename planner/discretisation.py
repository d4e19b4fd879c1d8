"""First-order-hold discretisation of every interval at once.

Between nodes ``k`` and ``k+1`` of a section the control is the linear blend
``u(tau) = (1 - lam) u_k + lam u_{k+1}``. Integrating the nonlinear state together with
the sensitivities (the inverse-free form ``Phi' = A Phi``, ``P' = A P + B lam`` …) over
all intervals in one vectorised RK4 gives the discrete linear model

    x_{k+1} = A_k x_k + Bm_k u_k + Bp_k u_{k+1} + S_k sigma + z_k

exact at the reference, plus the nonlinear propagation of each node, whose mismatch
with the next node is the dynamics defect used by the merit function.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.model import dynamics, jacobians


@dataclass(frozen=True)
class Layout:
    """How sections and nodes are stacked: node ``i*K + k`` is node k of section i."""

    sections: int
    nodes_per_section: int

    @property
    def nodes(self) -> int:
        return self.sections * self.nodes_per_section

    @property
    def intervals(self) -> int:
        return self.sections * (self.nodes_per_section - 1)

    @property
    def interval_start(self) -> np.ndarray:
        """Node index at the start of each interval (intervals,)."""
        K = self.nodes_per_section
        return np.concatenate([i * K + np.arange(K - 1) for i in range(self.sections)])

    @property
    def interval_section(self) -> np.ndarray:
        return np.repeat(np.arange(self.sections), self.nodes_per_section - 1)

    @property
    def node_section(self) -> np.ndarray:
        return np.repeat(np.arange(self.sections), self.nodes_per_section)

    def constraint_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """The two end nodes ``(a, b)`` of every interval, where path constraints hold."""
        return self.interval_start, self.interval_start + 1


@dataclass(frozen=True)
class Discretisation:
    """Discrete linear model around a reference, one entry per interval (M intervals).

    Attributes:
        A (M, 3, 3), Bm (M, 3, 2), Bp (M, 3, 2), S (M, 3), z (M, 3): the FOH model.
        propagated (M, 3): the nonlinear end state of each interval from its start node.
        defects (M, 3): ``propagated - x_{k+1}``, zero for a dynamically feasible path.
    """

    A: np.ndarray
    Bm: np.ndarray
    Bp: np.ndarray
    S: np.ndarray
    z: np.ndarray
    propagated: np.ndarray
    defects: np.ndarray


def discretise(
    layout: Layout, X: np.ndarray, U: np.ndarray, sigma: np.ndarray, substeps: int = 4
) -> Discretisation:
    """FOH model of all intervals around the reference ``(X (N, 3), U (N, 2), sigma (S,))``."""
    k0 = layout.interval_start
    k1 = k0 + 1
    sig = sigma[layout.interval_section]
    u0, u1 = U[k0], U[k1]
    M = len(k0)
    dtau = 1.0 / (layout.nodes_per_section - 1)

    def rates(lam: float, x, Phi, Pm, Pp, Ps):
        u = (1.0 - lam) * u0 + lam * u1
        A, B, S = jacobians(x, u, sig)
        dx = sig[:, None] * dynamics(x, u)
        dPhi = A @ Phi
        dPm = A @ Pm + B * (1.0 - lam)
        dPp = A @ Pp + B * lam
        dPs = np.einsum("mij,mj->mi", A, Ps) + S
        return dx, dPhi, dPm, dPp, dPs

    state = [
        X[k0].copy(),
        np.broadcast_to(np.eye(3), (M, 3, 3)).copy(),
        np.zeros((M, 3, 2)),
        np.zeros((M, 3, 2)),
        np.zeros((M, 3)),
    ]
    h = dtau / substeps  # in tau; lam runs 0..1 over the interval
    dl = 1.0 / substeps
    for step in range(substeps):
        lam = step * dl
        k_1 = rates(lam, *state)
        k_2 = rates(lam + dl / 2, *[s + h / 2 * d for s, d in zip(state, k_1, strict=True)])
        k_3 = rates(lam + dl / 2, *[s + h / 2 * d for s, d in zip(state, k_2, strict=True)])
        k_4 = rates(lam + dl, *[s + h * d for s, d in zip(state, k_3, strict=True)])
        state = [
            s + h / 6 * (a + 2 * b + 2 * c + d)
            for s, a, b, c, d in zip(state, k_1, k_2, k_3, k_4, strict=True)
        ]
    x_end, Phi, Pm, Pp, Ps = state
    linear_part = (
        np.einsum("mij,mj->mi", Phi, X[k0])
        + np.einsum("mij,mj->mi", Pm, u0)
        + np.einsum("mij,mj->mi", Pp, u1)
        + Ps * sig[:, None]
    )
    return Discretisation(
        A=Phi, Bm=Pm, Bp=Pp, S=Ps, z=x_end - linear_part,
        propagated=x_end, defects=x_end - X[k1],
    )


def rollout(
    layout: Layout, start: np.ndarray, U: np.ndarray, sigma: np.ndarray, step_m: float
) -> np.ndarray:
    """Integrate the first-order-hold controls from ``start``, all substeps at once.

    Each interval is cut into substeps of at most ``step_m`` of travel. With speed and
    curvature linear in time the heading rate ``v * kappa`` is a quadratic, so the heading
    is an exact cubic of time; x and y integrate ``v cos(heading)``, ``v sin(heading)``
    by Simpson's rule on each substep (error O(h^5) per substep, like RK4), and a
    cumulative sum joins the substeps. No Python loop: a dense re-simulation costs well
    under a millisecond. Returns rows ``[t, x, y, heading, v, kappa, section]`` (s, m, m,
    rad, m/s, 1/m), the first row at the start.
    """
    k0 = layout.interval_start
    dt = sigma[layout.interval_section] / (layout.nodes_per_section - 1)  # (M,) s
    v0, kappa0 = U[k0, 0], U[k0, 1]
    dv, dkappa = U[k0 + 1, 0] - v0, U[k0 + 1, 1] - kappa0

    def turned(lam, dt, v0, kappa0, dv, dkappa) -> np.ndarray:
        """Heading change over the first fraction ``lam`` of an interval (rad): the
        integral of the quadratic heading rate ``v * kappa``."""
        return dt * lam * (v0 * kappa0 + lam * (v0 * dkappa + dv * kappa0) / 2
                           + lam ** 2 * dv * dkappa / 3)

    heading0 = start[2] + np.concatenate(
        [[0.0], np.cumsum(turned(np.ones(len(k0)), dt, v0, kappa0, dv, dkappa))])
    fastest = np.maximum(np.abs(v0), np.abs(v0 + dv))
    n = np.maximum(1, np.ceil(fastest * dt / step_m)).astype(int)  # substeps per interval
    j = np.repeat(np.arange(len(k0)), n)  # the interval of each substep
    # each interval's data gathered once per substep
    dt_j, v0_j, kappa0_j, dv_j, dkappa_j = dt[j], v0[j], kappa0[j], dv[j], dkappa[j]
    n_j, heading0_j = n[j], heading0[j]
    i = np.arange(len(j)) - np.repeat(np.cumsum(n) - n, n)  # substep within its interval

    def rates_at(lam: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        heading = heading0_j + turned(lam, dt_j, v0_j, kappa0_j, dv_j, dkappa_j)
        v = v0_j + lam * dv_j
        return v * np.cos(heading), v * np.sin(heading), heading

    h = dt_j / n_j
    (xa, ya, _), (xm, ym, _), (xb, yb, heading) = (
        rates_at((i + f) / n_j) for f in (0.0, 0.5, 1.0))
    x = start[0] + np.cumsum(h / 6 * (xa + 4 * xm + xb))
    y = start[1] + np.cumsum(h / 6 * (ya + 4 * ym + yb))
    end = (i + 1) / n_j
    rows = np.column_stack([np.cumsum(h), x, y, heading, v0_j + end * dv_j,
                            kappa0_j + end * dkappa_j, layout.interval_section[j]])
    first = [0.0, *np.asarray(start, dtype=float), U[0, 0], U[0, 1], 0]
    return np.vstack([first, rows])
