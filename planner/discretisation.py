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
from functools import cached_property

import numpy as np

from planner.model import CarModel


@dataclass(frozen=True)
class Layout:
    """How sections and nodes are stacked: section i owns ``section_nodes[i]`` nodes,
    one after another (a long gear run gets more nodes than a short one)."""

    section_nodes: tuple[int, ...]

    def __post_init__(self) -> None:
        if not self.section_nodes or min(self.section_nodes) < 2:
            raise ValueError(f"every section needs at least 2 nodes, got {self.section_nodes}")

    @classmethod
    def uniform(cls, sections: int, nodes_per_section: int) -> Layout:
        """``sections`` sections of ``nodes_per_section`` nodes each."""
        return cls((int(nodes_per_section),) * int(sections))

    @property
    def sections(self) -> int:
        return len(self.section_nodes)

    @property
    def nodes(self) -> int:
        return sum(self.section_nodes)

    @property
    def intervals(self) -> int:
        return self.nodes - self.sections

    # The index arrays below are read in every iteration (discretisation, assembly,
    # merit); computed once per layout. Callers must not write into them.
    @cached_property
    def section_start(self) -> np.ndarray:
        """Index of the first node of each section (sections,)."""
        return np.concatenate([[0], np.cumsum(self.section_nodes)[:-1]]).astype(int)

    @cached_property
    def section_end(self) -> np.ndarray:
        """Index of the last node of each section (sections,)."""
        return self.section_start + np.array(self.section_nodes) - 1

    @cached_property
    def interval_start(self) -> np.ndarray:
        """Node index at the start of each interval (intervals,)."""
        return np.flatnonzero(np.isin(np.arange(self.nodes), self.section_end, invert=True))

    @cached_property
    def interval_end(self) -> np.ndarray:
        """Node index at the end of each interval (intervals,)."""
        return self.interval_start + 1

    @cached_property
    def interval_section(self) -> np.ndarray:
        return np.repeat(np.arange(self.sections), np.array(self.section_nodes) - 1)

    @cached_property
    def node_section(self) -> np.ndarray:
        return np.repeat(np.arange(self.sections), self.section_nodes)

    @cached_property
    def intervals_in_section(self) -> np.ndarray:
        """For each interval, how many intervals its section has (intervals,): the
        interval lasts ``sigma[section] / intervals_in_section`` seconds."""
        return np.array(self.section_nodes, dtype=float)[self.interval_section] - 1.0

    def split(self, values: np.ndarray) -> list[np.ndarray]:
        """Node-indexed ``values`` (nodes, ...) cut into one array per section."""
        return np.split(values, self.section_start[1:])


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


def propagate(model: CarModel, layout: Layout, X: np.ndarray, U: np.ndarray,
              sigma: np.ndarray, substeps: int = 4) -> np.ndarray:
    """The nonlinear end state (M, n_x) of every interval from its start node: the state
    part of :func:`discretise`'s integration alone (the same arithmetic, so the same
    numbers), which is all the merit needs."""
    k0, k1 = layout.interval_start, layout.interval_end
    sig = sigma[layout.interval_section][:, None]
    u0, u1 = U[k0], U[k1]
    h = 1.0 / layout.intervals_in_section[:, None] / substeps

    def rate(lam: float, x: np.ndarray) -> np.ndarray:
        return sig * model.dynamics(x, (1.0 - lam) * u0 + lam * u1)

    x = X[k0].copy()
    dl = 1.0 / substeps
    for step in range(substeps):
        lam = step * dl
        dx1 = rate(lam, x)
        dx2 = rate(lam + dl / 2, x + h / 2 * dx1)
        dx3 = rate(lam + dl / 2, x + h / 2 * dx2)
        dx4 = rate(lam + dl, x + h * dx3)
        x = x + h / 6 * (dx1 + 2 * dx2 + 2 * dx3 + dx4)
    return x


def discretise(
    model: CarModel, layout: Layout, X: np.ndarray, U: np.ndarray, sigma: np.ndarray,
    substeps: int = 4,
) -> Discretisation:
    """FOH model of all intervals around the reference ``(X (N, n_x), U (N, n_u), sigma
    (S,))``, by RK4 over ``substeps`` steps of every interval at once."""
    k0 = layout.interval_start
    k1 = layout.interval_end
    sig = sigma[layout.interval_section]
    u0, u1 = U[k0], U[k1]
    M = len(k0)
    n_x, n_u = model.n_x, model.n_u
    dtau = 1.0 / layout.intervals_in_section[:, None]  # (M, 1)
    # the sensitivities side by side, Psi = [Phi | Pm | Pp | Ps] (M, n_x, n_x + 2 n_u + 1):
    # Psi' = A Psi + [0 | B (1 - lam) | B lam | S], one batched product per stage
    m_, p_, s_ = n_x, n_x + n_u, n_x + 2 * n_u

    def rates(lam: float, x: np.ndarray, Psi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        u = (1.0 - lam) * u0 + lam * u1
        A, B, S = model.jacobians(x, u, sig)
        dPsi = A @ Psi
        dPsi[:, :, m_:p_] += B * (1.0 - lam)
        dPsi[:, :, p_:s_] += B * lam
        dPsi[:, :, s_] += S
        return sig[:, None] * S, dPsi  # S = dF/dsigma = f

    x = X[k0].copy()
    Psi = np.zeros((M, n_x, n_x + 2 * n_u + 1))
    Psi[:, :, :n_x] = np.eye(n_x)
    h = dtau / substeps  # (M, 1) in tau; lam runs 0..1 over the interval
    hP = h[:, :, None]  # the same for the sensitivities (M, 1, 1)
    dl = 1.0 / substeps
    for step in range(substeps):
        lam = step * dl
        dx1, dP1 = rates(lam, x, Psi)
        dx2, dP2 = rates(lam + dl / 2, x + h / 2 * dx1, Psi + hP / 2 * dP1)
        dx3, dP3 = rates(lam + dl / 2, x + h / 2 * dx2, Psi + hP / 2 * dP2)
        dx4, dP4 = rates(lam + dl, x + h * dx3, Psi + hP * dP3)
        x = x + h / 6 * (dx1 + 2 * dx2 + 2 * dx3 + dx4)
        Psi = Psi + hP / 6 * (dP1 + 2 * dP2 + 2 * dP3 + dP4)
    x_end = x
    Phi, Pm, Pp, Ps = Psi[:, :, :m_], Psi[:, :, m_:p_], Psi[:, :, p_:s_], Psi[:, :, s_]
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
