"""Rear-axle single-track kinematics, body points in the world, and gear changes (cusps).

State ``[x, y, heading]`` of the rear-axle centre (m, m, rad); controls speed ``v`` (m/s)
and steering angle ``delta`` (rad), or equivalently curvature ``kappa = tan(delta) / L``:

    x' = v cos(heading),  y' = v sin(heading),  heading' = v kappa.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
import shapely

from park_env.vehicle import Vehicle

#: A stretch of travel in one gear shorter than this (m) is no manoeuvre: it does not
#: separate two cusps (the centimetre creep that settles a car on its goal, an empty
#: plan section). Used for planned and driven paths alike (:func:`count_cusps`).
CUSP_MIN_TRAVEL_M = 0.05


def wrap_angle(angle: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles to [-pi, pi) (rad); a Python float comes back as a float."""
    if isinstance(angle, float):  # scalar math: fast in the env's step
        return (angle + math.pi) % (2.0 * math.pi) - math.pi
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi


def count_cusps(gears: Iterable[int], travel: Iterable[float],
                min_travel_m: float = CUSP_MIN_TRAVEL_M) -> int:
    """Gear changes along a path: the cusps a driver makes.

    Args:
        gears: per interval of the path, its gear: +1 forward, -1 reverse, 0 standing
            (a standing interval neither ends a run nor adds travel).
        travel: per interval, the distance travelled (m).
        min_travel_m: runs of one gear shorter than this do not count (they neither are a
            manoeuvre nor separate two), see :data:`CUSP_MIN_TRAVEL_M`.

    Returns:
        The number of gear changes between the runs of at least ``min_travel_m``.
    """
    kept: list[int] = []
    run_gear, run_travel = 0, 0.0
    for gear, distance in zip(gears, travel, strict=True):
        if gear == 0:
            continue
        if gear != run_gear:
            if run_gear != 0 and run_travel >= min_travel_m:
                kept.append(run_gear)
            run_gear, run_travel = gear, 0.0
        run_travel += distance
    if run_gear != 0 and run_travel >= min_travel_m:
        kept.append(run_gear)
    return sum(a != b for a, b in zip(kept, kept[1:], strict=False))


def body_to_world(poses: np.ndarray, body: np.ndarray) -> np.ndarray:
    """World positions (..., C, 2) of body-frame points ``body`` (C, 2) at poses (..., 3).

    Body frame: x forward, y left, origin at the pose's point (m); poses (m, m, rad).
    """
    poses = np.asarray(poses, dtype=float)
    body = np.asarray(body, dtype=float)
    heading = poses[..., 2:3]
    c, s = np.cos(heading), np.sin(heading)
    bx, by = body[:, 0], body[:, 1]
    world = np.empty(poses.shape[:-1] + body.shape)  # filled in place: the env calls this
    world[..., 0] = poses[..., 0:1] + c * bx - s * by  # every step
    world[..., 1] = poses[..., 1:2] + s * bx + c * by
    return world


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


def arc_end(x: float, y: float, heading: float, ds: float,
            kappa: float) -> tuple[float, float, float]:
    """:func:`arc_step` of one pose over an arc of signed length ``ds`` (m) and curvature
    ``kappa`` (1/m), on numpy scalars: the same arithmetic, so the same numbers to the
    bit, without the array overhead (for a few poses in a row, each from the last)."""
    dth = ds * kappa
    half = 0.5 * dth
    chord = ds * np.sinc(half / np.pi)
    mid = heading + half
    return x + chord * np.cos(mid), y + chord * np.sin(mid), heading + dth


def steer_from_curvature(curvature: np.ndarray | float, vehicle: Vehicle) -> np.ndarray | float:
    """Front-wheel steering angle (rad) that gives a path curvature (1/m)."""
    return np.arctan(np.asarray(curvature) * vehicle.wheelbase)


def body_to_world_at(x: float, y: float, heading: float,
                     body: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """:func:`body_to_world` of one pose in scalar math (the same numbers, faster for the
    few points of one pose: the env's step calls it for every substep)."""
    c, s = math.cos(heading), math.sin(heading)
    return [(x + c * bx - s * by, y + s * bx + c * by) for bx, by in body]


def along_heading(x: float, y: float, heading: float,
                  distance: float) -> tuple[float, float]:
    """The point ``distance`` (m) ahead of ``(x, y)`` (m) along ``heading`` (rad), behind it
    when negative: the body point ``(distance, 0)`` of the pose (e.g. the rear axle from
    the body's centre)."""
    (point,) = body_to_world_at(x, y, heading, [(distance, 0.0)])
    return point


def footprint_corners(vehicle: Vehicle, poses: np.ndarray) -> np.ndarray:
    """World coordinates of the body corners for poses (..., 3): shape (..., 4, 2), CCW."""
    return body_to_world(poses, vehicle.body_corners())


def footprint(vehicle: Vehicle, pose: np.ndarray):
    """The body footprint of one pose as a shapely Polygon."""
    return shapely.Polygon(footprint_corners(vehicle, np.asarray(pose, dtype=float)))


def footprints(vehicle: Vehicle, poses: np.ndarray) -> np.ndarray:
    """Body footprints of poses (N, 3) as an array of shapely Polygons (vectorised)."""
    return shapely.polygons(footprint_corners(vehicle, np.asarray(poses, dtype=float)))
