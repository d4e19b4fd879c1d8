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

from planner.model import CarModel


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
        A (M, n_x, n_x), Bm (M, n_x, n_u), Bp (M, n_x, n_u), S (M, n_x), z (M, n_x): the
            FOH model.
        propagated (M, n_x): the nonlinear end state of each interval from its start node.
        defects (M, n_x): ``propagated - x_{k+1}``, zero for a dynamically feasible path.
    """

    A: np.ndarray
    Bm: np.ndarray
    Bp: np.ndarray
    S: np.ndarray
    z: np.ndarray
    propagated: np.ndarray
    defects: np.ndarray


def discretise(
    model: CarModel, layout: Layout, X: np.ndarray, U: np.ndarray, sigma: np.ndarray,
    substeps: int = 4,
) -> Discretisation:
    """FOH model of all intervals around the reference ``(X (N, n_x), U (N, n_u), sigma
    (S,))``, by RK4 over ``substeps`` steps of every interval at once."""
    k0 = layout.interval_start
    k1 = k0 + 1
    sig = sigma[layout.interval_section]
    u0, u1 = U[k0], U[k1]
    M = len(k0)
    dtau = 1.0 / (layout.nodes_per_section - 1)

    def rates(lam: float, x, Phi, Pm, Pp, Ps):
        u = (1.0 - lam) * u0 + lam * u1
        A, B, S = model.jacobians(x, u, sig)
        dx = sig[:, None] * model.dynamics(x, u)
        dPhi = A @ Phi
        dPm = A @ Pm + B * (1.0 - lam)
        dPp = A @ Pp + B * lam
        dPs = np.einsum("mij,mj->mi", A, Ps) + S
        return dx, dPhi, dPm, dPp, dPs

    n_x, n_u = model.n_x, model.n_u
    state = [
        X[k0].copy(),
        np.broadcast_to(np.eye(n_x), (M, n_x, n_x)).copy(),
        np.zeros((M, n_x, n_u)),
        np.zeros((M, n_x, n_u)),
        np.zeros((M, n_x)),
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
