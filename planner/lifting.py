"""Lifting a kinematic warm start to the rate-limited car.

Every warm start (:mod:`planner.warm_start`) is a :class:`~planner.warm_start.Guess` of
the kinematic car: poses X (N, 3), controls U (N, 2) = [speed m/s, curvature 1/m] and
section durations sigma (s). :func:`lift_guess` turns it into a guess of
:class:`~planner.model.RateLimitedCar`: states [x, y, heading, v, steer], controls
[a, omega], on the same path, re-timed so that speed and steering change no faster than
the vehicle allows.

Each section is re-timed along its path (arc length s from its nodes):

1. **Steering at a standstill.** The car stands where the section starts and turns the
   wheels from the angle the previous section ended with (0 at the start of the
   manoeuvre: a car standing with straight wheels) to the angle the path starts with.
   This costs time, not distance; going from straight wheels to full lock takes
   ``max_steer / max_steer_rate`` seconds.
2. **Driving.** A speed profile along s, the usual forward-backward pass of a
   time-optimal path parametrisation: from rest to rest, at most ``cruise`` m/s, at most
   the acceleration limit, and slow enough where the path's steering angle changes that
   the steering rate stays within its limit (``v <= omega_max * ds / |d steer|``).

The section's duration is the time this takes; its nodes are placed at equal times along
the profile (the planner's nodes are equally spaced in time within a section). The
controls at a node are the profile's mean rates over the half steps either side of it
(one side at the section's ends), and the node speeds and steering angles are their
first-order-hold integrals: these two states carry no dynamics defect, and they are the
profile's values averaged over the half steps either side of each node, so within the
limits and at rest at the ends. The node poses are interpolated on the path at the
distance that speed travels. The limits used are ``LIFT_FRACTION`` of the vehicle's,
which leaves the optimiser room inside its bounds. The lifted guess is not dynamically
exact (SCvx makes it so); it is on the path and within the limits.
"""

from __future__ import annotations

import math

import numpy as np

from park_env.vehicle import Vehicle
from planner.warm_start import Guess

#: Fraction of the vehicle's speed, acceleration and steering-rate limits the lifted
#: guess uses (the cruise speed is this fraction of ``max_speed``).
LIFT_FRACTION = 0.8
#: Shortest duration (s) of a lifted section: one that neither moves nor steers.
MIN_SECTION_S = 0.1


def lift_guess(guess: Guess, vehicle: Vehicle) -> Guess:
    """The rate-limited car's guess on the path of the kinematic ``guess`` (see the module
    docstring), with the guess's layout (as many nodes in each section).

    Raises:
        ValueError: the guess is not a kinematic one (X (N, 3), U (N, 2)) on its layout.
    """
    N = guess.layout.nodes
    if guess.X.shape != (N, 3) or guess.U.shape != (N, 2):
        raise ValueError(f"lift_guess needs a kinematic guess, X ({N}, 3) and U ({N}, 2); got "
                         f"X {guess.X.shape}, U {guess.U.shape}")
    rate = vehicle.max_steer_rate
    omega = LIFT_FRACTION * rate if rate is not None else math.inf
    accel = LIFT_FRACTION * vehicle.max_acceleration
    cruise = LIFT_FRACTION * vehicle.max_speed
    steer_in = 0.0  # the car starts standing with straight wheels
    Xs, Us, sigma = [], [], []
    for poses, curvature, d in zip(guess.layout.split(guess.X), guess.layout.split(guess.U[:, 1]),
                                   guess.directions, strict=True):
        steer_path = np.clip(np.arctan(curvature * vehicle.wheelbase),
                             -vehicle.max_steer, vehicle.max_steer)
        X, U, duration = _lift_section(poses, steer_path, d, steer_in, len(poses), cruise,
                                       accel, omega)
        Xs.append(X)
        Us.append(U)
        sigma.append(duration)
        steer_in = float(X[-1, 4])
    return Guess(np.concatenate(Xs), np.concatenate(Us), np.array(sigma), guess.directions,
                 guess.goal, guess.layout)


def _lift_section(poses: np.ndarray, steer_path: np.ndarray, direction: int, steer_in: float,
                  K: int, cruise: float, accel: float,
                  omega: float) -> tuple[np.ndarray, np.ndarray, float]:
    """One section: node states (K, 5), controls (K, 2) and duration (s)."""
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(poses[:, :2], axis=0).T))])
    ds = np.diff(s)
    # speed caps at the path's nodes: cruise, and the steering rate on each side
    cap = np.full(len(s), cruise)
    with np.errstate(divide="ignore", invalid="ignore"):
        piece = np.where(np.abs(np.diff(steer_path)) > 1e-12,
                         omega * ds / np.abs(np.diff(steer_path)), np.inf)
    cap[:-1] = np.minimum(cap[:-1], piece)
    cap[1:] = np.minimum(cap[1:], piece)
    v = cap.copy()
    v[0] = v[-1] = 0.0
    for j in range(len(s) - 1):  # forward: accelerate at most ``accel``
        v[j + 1] = min(v[j + 1], math.sqrt(v[j] ** 2 + 2 * accel * ds[j]))
    for j in range(len(s) - 2, -1, -1):  # backward: brake at most ``accel``
        v[j] = min(v[j], math.sqrt(v[j + 1] ** 2 + 2 * accel * ds[j]))
    # time of each piece at constant acceleration; a piece driven at (near) zero speed
    # takes as long as its steering needs
    dt = np.zeros(len(ds))
    moving = v[:-1] + v[1:] > 1e-9
    dt[moving] = 2 * ds[moving] / (v[:-1] + v[1:])[moving]
    if math.isfinite(omega):
        dt = np.maximum(dt, np.abs(np.diff(steer_path)) / omega)
    # the standstill steering first: a piece of zero length
    stand = abs(steer_path[0] - steer_in) / omega if math.isfinite(omega) else 0.0
    t = np.concatenate([[0.0], stand + np.concatenate([[0.0], np.cumsum(dt)])])
    v_at = np.concatenate([[0.0], v])
    steer_at = np.concatenate([[steer_in], steer_path])
    duration = max(float(t[-1]), MIN_SECTION_S)

    def profile(when: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Speed and steering of the profile at times ``when`` (s), at rest with the end
        steering outside ``[0, duration]``."""
        when = np.clip(when, 0.0, t[-1])
        j = np.clip(np.searchsorted(t, when, side="right") - 1, 0, len(t) - 2)
        span = np.diff(t)[j]
        with np.errstate(divide="ignore", invalid="ignore"):
            frac = np.where(span > 1e-12, np.clip((when - t[j]) / span, 0.0, 1.0), 1.0)
        return (v_at[j] + frac * (v_at[j + 1] - v_at[j]),
                steer_at[j] + frac * (steer_at[j + 1] - steer_at[j]))

    # controls: the profile's mean rates over the half steps either side of each node
    # (one side at the section's ends); node speeds and steering angles: their
    # first-order-hold integrals, so that these two states carry no defect. The sums
    # telescope: node k gets the mean of the profile half a step either side of it, and
    # the last node the profile's end (at rest, the path's last steering angle).
    step = duration / (K - 1)
    t_nodes = np.linspace(0.0, duration, K)
    late, early = np.minimum(t_nodes + step / 2, duration), np.maximum(t_nodes - step / 2, 0.0)
    (v_late, steer_late), (v_early, steer_early) = profile(late), profile(early)
    accel_nodes = (v_late - v_early) / (late - early)
    omega_nodes = (steer_late - steer_early) / (late - early)

    def integral(rate: np.ndarray, first: float) -> np.ndarray:
        return first + np.concatenate([[0.0], np.cumsum(step * (rate[1:] + rate[:-1]) / 2)])

    v_nodes = integral(accel_nodes, 0.0)
    v_nodes[-1] = 0.0  # round-off
    steer_nodes = integral(omega_nodes, steer_in)
    # arc length: the exact integral of the quadratic speed between nodes, scaled to the
    # path's length
    travelled = np.concatenate([[0.0], np.cumsum(
        step * (v_nodes[1:] + v_nodes[:-1]) / 2
        + step ** 2 * (accel_nodes[:-1] - accel_nodes[1:]) / 12)])
    if s[-1] > 1e-9 and travelled[-1] > 1e-9:
        s_nodes = np.clip(travelled * s[-1] / travelled[-1], 0.0, s[-1])
        pose_nodes = np.stack([np.interp(s_nodes, s, poses[:, c]) for c in range(3)], axis=1)
    else:
        pose_nodes = np.repeat(poses[:1], K, axis=0)
    X = np.column_stack([pose_nodes, direction * v_nodes, steer_nodes])
    U = np.column_stack([direction * accel_nodes, omega_nodes])
    return X, U, duration
