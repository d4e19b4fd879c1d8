"""Rear-axle single-track kinematics and body footprints.

State ``[x, y, heading]`` of the rear-axle centre (m, m, rad); controls speed ``v`` (m/s)
and steering angle ``delta`` (rad), or equivalently curvature ``kappa = tan(delta) / L``:

    x' = v cos(heading),  y' = v sin(heading),  heading' = v kappa.
"""

from __future__ import annotations

import numpy as np

from park_env.vehicle import Vehicle


def wrap_angle(angle: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles to [-pi, pi) (rad)."""
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi


def arc_step(
    pose: np.ndarray, speed: np.ndarray | float, curvature: np.ndarray | float, dt: float
) -> np.ndarray:
    """Exact pose after driving ``dt`` seconds with constant speed and curvature.

    Vectorised over leading axes: ``pose`` is (..., 3); ``speed`` and ``curvature``
    broadcast against ``pose[..., 0]``. The motion is an arc of length ``speed * dt``
    (a straight line when the curvature is zero), so no integration error accrues.
    """
    pose = np.asarray(pose, dtype=float)
    x, y, th = pose[..., 0], pose[..., 1], pose[..., 2]
    ds = np.asarray(speed, dtype=float) * dt
    dth = ds * np.asarray(curvature, dtype=float)
    # sin(a + d) - sin(a) = 2 cos(a + d/2) sin(d/2); divide by kappa via sinc for stability.
    half = 0.5 * dth
    chord = ds * np.sinc(half / np.pi)  # ds * sin(half) / half
    mid = th + half
    return np.stack([x + chord * np.cos(mid), y + chord * np.sin(mid), th + dth], axis=-1)


def curvature_from_steer(steer: np.ndarray | float, vehicle: Vehicle) -> np.ndarray | float:
    """Path curvature (1/m) of a front-wheel steering angle (rad)."""
    return np.tan(steer) / vehicle.wheelbase


def steer_from_curvature(curvature: np.ndarray | float, vehicle: Vehicle) -> np.ndarray | float:
    """Front-wheel steering angle (rad) that gives a path curvature (1/m)."""
    return np.arctan(np.asarray(curvature) * vehicle.wheelbase)


def footprint_corners(vehicle: Vehicle, poses: np.ndarray) -> np.ndarray:
    """World coordinates of the body corners for poses (..., 3): shape (..., 4, 2), CCW."""
    poses = np.asarray(poses, dtype=float)
    body = vehicle.body_corners()  # (4, 2)
    c, s = np.cos(poses[..., 2])[..., None], np.sin(poses[..., 2])[..., None]
    wx = poses[..., 0][..., None] + c * body[:, 0] - s * body[:, 1]
    wy = poses[..., 1][..., None] + s * body[:, 0] + c * body[:, 1]
    return np.stack([wx, wy], axis=-1)


def footprint(vehicle: Vehicle, pose: np.ndarray):
    """The body footprint of one pose as a shapely Polygon."""
    import shapely

    return shapely.Polygon(footprint_corners(vehicle, np.asarray(pose, dtype=float)))


def footprints(vehicle: Vehicle, poses: np.ndarray) -> np.ndarray:
    """Body footprints of poses (N, 3) as an array of shapely Polygons (vectorised)."""
    import shapely

    return shapely.polygons(footprint_corners(vehicle, np.asarray(poses, dtype=float)))
