"""Affine scaling ``x = D x_hat + C`` so the solver sees variables of order one."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Scaling:
    """Per-component scale ``D`` and centre ``C`` of states, controls and durations.

    Position uses one scale for x and y (the larger half-range of the workspace) so the
    trust region is round in the plane; heading is scaled by pi; speed and curvature by
    their limits; section durations by a nominal duration (s).
    """

    Dx: np.ndarray
    Cx: np.ndarray
    Du: np.ndarray
    Cu: np.ndarray
    Ds: float

    @classmethod
    def for_workspace(
        cls, box: tuple[float, float, float, float], max_speed: float, max_curvature: float,
        nominal_duration: float,
    ) -> Scaling:
        xmin, ymin, xmax, ymax = box
        half = max(xmax - xmin, ymax - ymin) / 2.0
        return cls(
            Dx=np.array([half, half, np.pi]),
            Cx=np.array([(xmin + xmax) / 2.0, (ymin + ymax) / 2.0, 0.0]),
            Du=np.array([max_speed, max_curvature]),
            Cu=np.zeros(2),
            Ds=float(nominal_duration),
        )

    def scale_x(self, X: np.ndarray) -> np.ndarray:
        return (X - self.Cx) / self.Dx

    def scale_u(self, U: np.ndarray) -> np.ndarray:
        return (U - self.Cu) / self.Du
