"""Workspace bounds: every body point inside the box ``xmin <= x <= xmax`` etc."""

from __future__ import annotations

import numpy as np

from planner.constraints.rows import Rows, corner_rows, pair_of, world_points

_INWARD = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])


class WorkspaceBounds:
    """The box as four inward half-planes, one row per (side, body point) and node."""

    def __init__(self, box: tuple[float, float, float, float] | None, body: np.ndarray,
                 margin: float) -> None:
        self.box = box
        self.body = body
        self.margin = margin
        self.rows_per_node = 0 if box is None else 4 * len(body)
        if box is not None:
            xmin, ymin, xmax, ymax = box
            self.offsets = np.array([xmin, ymin, -xmax, -ymax]) + margin

    def rows(self, X: np.ndarray) -> Rows:
        N = X.shape[0]
        if self.box is None:
            return Rows(G=np.zeros((N, 0, 3)), e=np.zeros((N, 0)))
        normals = np.broadcast_to(_INWARD, (N, 4, 2))
        offsets = np.broadcast_to(self.offsets, (N, 4))
        return corner_rows(X, self.body, normals, offsets)

    def pair_rows(self, Xa: np.ndarray, Xb: np.ndarray) -> Rows:
        return pair_of(self.rows(Xa), self.rows(Xb))

    def violation(self, X: np.ndarray, X2: np.ndarray | None = None) -> np.ndarray:
        """Largest distance (m) by which a body point leaves the shrunk box, per node."""
        if X2 is not None:
            return np.maximum(self.violation(X), self.violation(X2))
        if self.box is None:
            return np.zeros(X.shape[0])
        depth = self.offsets - world_points(X, self.body) @ _INWARD.T  # (N, C, 4) > 0 is outside
        return np.maximum(depth.max(axis=(1, 2)), 0.0)
