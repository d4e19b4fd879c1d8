"""State-triggered constraints (STC) and the paper's reverse-parking trigger.

An STC ``g(z) < 0 => c(z) <= 0`` is the continuous constraint (Reynolds et al. 2019)

    h(z) = -min(g(z), 0) * c(z) <= 0.

Compound triggers combine conditions: OR as ``min(g1, g2)``, AND as ``max(g1, g2)``
(Szmuk et al. 2019). The paper uses one compound OR trigger for reverse parking:

    [x < -b  or  x > b]  =>  y >= y_gap,      with 0 <= y <= y_max as plain bounds.
"""

from __future__ import annotations

import numpy as np
import shapely

from planner.constraints.rows import Rows, pair_of


def stc(trigger: np.ndarray, constraint: np.ndarray) -> np.ndarray:
    """h = -min(g, 0) * c: positive exactly when the trigger fires and c is violated."""
    return -np.minimum(trigger, 0.0) * constraint


class PaperReverseTrigger:
    """The paper's compound trigger, linearised exactly as the paper's SCvx does.

    ``g = min(x + b, b - x)`` (fires outside the gap ``|x| <= b``) and ``c = y_gap - y``.
    The row is the first-order expansion ``h(z_ref) + grad h . (z - z_ref) <= 0``; where
    the trigger is inactive at the reference its gradient in y is zero and only the
    merit function (which sees the true h) and the trust region keep nodes out.
    ``margin`` narrows the gap and raises the block tops (m).
    """

    rows_per_node = 1

    def __init__(self, half_gap: float = 1.0, gap_depth: float = 2.0, margin: float = 0.0) -> None:
        self.margin = margin
        self.b = half_gap - margin
        self.y_gap = gap_depth + margin

    def describes(self, scenario) -> bool:
        """True if the scenario is the paper's layout this trigger encodes: point model,
        bounds, and exactly the two blocks beside the gap ``|x| <= b``, ``y <= depth``."""
        if scenario.collision_model != "point" or scenario.bounds is None:
            return False
        xmin, ymin, xmax, _ = scenario.bounds
        b, depth = self.b + self.margin, self.y_gap - self.margin
        blocks = shapely.union_all([shapely.box(xmin, ymin, -b, depth),
                                    shapely.box(b, ymin, xmax, depth)])
        given = shapely.union_all([shapely.Polygon(p) for p in scenario.obstacles])
        return bool(blocks.symmetric_difference(given).area < 1e-9)

    def h(self, X: np.ndarray) -> np.ndarray:
        g = np.minimum(X[:, 0] + self.b, self.b - X[:, 0])
        return stc(g, self.y_gap - X[:, 1])

    def rows(self, X: np.ndarray) -> Rows:
        x, y = X[:, 0], X[:, 1]
        g = np.minimum(x + self.b, self.b - x)
        dg_dx = np.where(x + self.b < self.b - x, 1.0, -1.0)
        eta = -np.minimum(g, 0.0)
        deta_dx = np.where(g < 0, -dg_dx, 0.0)
        c = self.y_gap - y
        grad = np.stack([deta_dx * c, -eta, np.zeros_like(x)], axis=1)  # dh/d[x, y, th]
        h = eta * c
        G = -grad[:, None, :]
        e = (h - np.einsum("ni,ni->n", grad, X))[:, None]
        return Rows(G=G, e=e)

    def pair_rows(self, Xa: np.ndarray, Xb: np.ndarray) -> Rows:
        return pair_of(self.rows(Xa), self.rows(Xb))

    def violation(self, X: np.ndarray, X2: np.ndarray | None = None) -> np.ndarray:
        """max(h, 0): in m^2 (the product of two lengths), zero when satisfied."""
        v = np.maximum(self.h(X), 0.0)
        return v if X2 is None else np.maximum(v, self.violation(X2))
