"""The row format shared by all path constraints."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from park_env.kinematics import body_to_world


@dataclass(frozen=True)
class Rows:
    """Linear rows ``G[q, r] . z[q] >= e[q, r]``: G (Q, R, 3) over a pose, or (Q, R, 6)
    over the two poses of an interval."""

    G: np.ndarray
    e: np.ndarray


class RowProvider(Protocol):
    """A family of path constraints (see the package docstring).

    ``pair_rows(Xa, Xb)`` gives ``2 * rows_per_node`` rows per interval over the stacked
    poses ``[X_a, X_b]`` (G has 6 columns), which is what the subproblem uses;
    ``violation(Xa, Xb)`` is the true violation (m) of the interval (the worse of its
    two ends, or of the swept body).
    """

    rows_per_node: int

    def pair_rows(self, Xa: np.ndarray, Xb: np.ndarray) -> Rows: ...

    def violation(self, X: np.ndarray, X2: np.ndarray | None = None) -> np.ndarray: ...


def pair_of(rows_a: Rows, rows_b: Rows) -> Rows:
    """Rows of the two ends of an interval stacked over the 6-column state [X_a, X_b]."""
    Q, R = rows_a.e.shape
    G = np.zeros((Q, 2 * R, 6))
    G[:, :R, :3] = rows_a.G
    G[:, R:, 3:] = rows_b.G
    return Rows(G=G, e=np.concatenate([rows_a.e, rows_b.e], axis=1))


def stack_rows(parts: list[Rows], nodes: int, columns: int = 6) -> Rows:
    """Concatenate the rows of several providers along the row axis."""
    if not parts:
        return Rows(G=np.zeros((nodes, 0, columns)), e=np.zeros((nodes, 0)))
    return Rows(G=np.concatenate([p.G for p in parts], axis=1),
                e=np.concatenate([p.e for p in parts], axis=1))


def world_points(X: np.ndarray, body: np.ndarray) -> np.ndarray:
    """World positions (N, C, 2) of body-frame points ``body`` (C, 2) at poses X (N, 3)."""
    return body_to_world(X, body)


def corner_rows(
    X: np.ndarray, body: np.ndarray, normals: np.ndarray, offsets: np.ndarray
) -> Rows:
    """Rows keeping every body point beyond a line: ``n . p_c(X) >= d`` for each point c.

    The world position of body point ``b`` is ``p + R(heading) b``; its dependence on the
    heading is linearised at the reference ``X`` (N, 3). ``normals`` (N, L, 2) and
    ``offsets`` (N, L) give L lines per node; the result has L * len(body) rows a node.
    """
    th = X[:, 2]
    c, s = np.cos(th), np.sin(th)
    # R b and dR/dth b for each node and body point: (N, C, 2)
    Rb = world_points(X, body) - X[:, None, :2]
    dRb = np.stack([-s[:, None] * body[:, 0] - c[:, None] * body[:, 1],
                    c[:, None] * body[:, 0] - s[:, None] * body[:, 1]], axis=-1)
    n = normals[:, :, None, :]  # (N, L, 1, 2)
    g_th = np.sum(n * dRb[:, None], axis=-1)  # (N, L, C)
    const = np.sum(n * Rb[:, None], axis=-1) - g_th * th[:, None, None]
    N, L = offsets.shape
    C = body.shape[0]
    G = np.empty((N, L, C, 3))
    G[..., 0] = normals[:, :, None, 0]
    G[..., 1] = normals[:, :, None, 1]
    G[..., 2] = g_th
    e = offsets[:, :, None] - const
    return Rows(G=G.reshape(N, L * C, 3), e=e.reshape(N, L * C))
