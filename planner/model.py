"""The kinematic car in the planner's variables, with its Jacobians.

State ``x = [px, py, heading]`` (m, m, rad) of the rear-axle centre; control
``u = [v, kappa]``: speed (m/s) and path curvature (1/m). The heading rate is
``v * kappa`` (a car cannot turn on the spot). Each section runs on normalised time
``tau in [0, 1]`` with duration ``sigma`` (s): ``x' = sigma * f(x, u)`` (time dilation).
All functions are vectorised over a leading axis.
"""

from __future__ import annotations

import numpy as np


def dynamics(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """f(x, u) for x (n, 3), u (n, 2): the velocity of the state in real time, (n, 3)."""
    v, kappa = u[:, 0], u[:, 1]
    th = x[:, 2]
    return np.stack([v * np.cos(th), v * np.sin(th), v * kappa], axis=1)


def jacobians(x: np.ndarray, u: np.ndarray, sigma: np.ndarray) -> tuple[np.ndarray, ...]:
    """A = dF/dx (n, 3, 3), B = dF/du (n, 3, 2), S = dF/dsigma (n, 3) of F = sigma * f."""
    n = x.shape[0]
    v, kappa = u[:, 0], u[:, 1]
    c, s = np.cos(x[:, 2]), np.sin(x[:, 2])
    A = np.zeros((n, 3, 3))
    A[:, 0, 2] = -sigma * v * s
    A[:, 1, 2] = sigma * v * c
    B = np.zeros((n, 3, 2))
    B[:, 0, 0] = sigma * c
    B[:, 1, 0] = sigma * s
    B[:, 2, 0] = sigma * kappa
    B[:, 2, 1] = sigma * v
    S = np.stack([v * c, v * s, v * kappa], axis=1)
    return A, B, S
