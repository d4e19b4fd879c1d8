"""Affine scaling ``x = D x_hat + C`` so the solver sees variables of order one."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Scaling:
    """Per-component scale ``D`` and centre ``C`` of states, controls and durations
    (the car model chooses them: :meth:`planner.model.CarModel.scaling`)."""

    Dx: np.ndarray
    Cx: np.ndarray
    Du: np.ndarray
    Cu: np.ndarray
    Ds: float

    def scale_x(self, X: np.ndarray) -> np.ndarray:
        return (X - self.Cx) / self.Dx

    def scale_u(self, U: np.ndarray) -> np.ndarray:
        return (U - self.Cu) / self.Du

    def unscale_x(self, Xh: np.ndarray) -> np.ndarray:
        return Xh * self.Dx + self.Cx

    def unscale_u(self, Uh: np.ndarray) -> np.ndarray:
        return Uh * self.Du + self.Cu
