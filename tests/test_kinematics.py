"""Rear-axle kinematics: exact arcs, straight lines, broadcasting and angle wrapping."""

from __future__ import annotations

import math

import numpy as np
import pytest

from park_env.kinematics import (
    CUSP_MIN_TRAVEL_M,
    along_heading,
    arc_step,
    body_to_world,
    body_to_world_at,
    count_cusps,
    footprint_corners,
    steer_from_curvature,
    wrap_angle,
)
from park_env.vehicle import PAPER_CAR, PRESETS, TPCAP_CAR


def circle_pose(pose: tuple[float, float, float], s: float, kappa: float) -> np.ndarray:
    """Closed-form pose after arc length ``s`` (signed, m) at curvature ``kappa`` (1/m)."""
    x, y, h = pose
    dh = s * kappa
    # In the start frame: (sin(dh) / kappa, (1 - cos(dh)) / kappa), then rotate by h.
    lx, ly = math.sin(dh) / kappa, (1.0 - math.cos(dh)) / kappa
    return np.array([
        x + math.cos(h) * lx - math.sin(h) * ly,
        y + math.sin(h) * lx + math.cos(h) * ly,
        h + dh,
    ])


@pytest.mark.parametrize("speed", [1.0, -1.0, 2.5, -0.3])
@pytest.mark.parametrize("kappa", [1.0, -1.0, 0.25, -2.0])
@pytest.mark.parametrize("dt", [0.1, 1.0, 3.0])
def test_arc_step_matches_closed_form_circle(speed: float, kappa: float, dt: float) -> None:
    start = (1.5, -2.0, 0.7)
    got = arc_step(np.array(start), speed, kappa, dt)
    np.testing.assert_allclose(got, circle_pose(start, speed * dt, kappa), atol=1e-12)


def test_arc_step_quarter_circle_forward_and_reverse() -> None:
    radius = 2.0
    quarter = math.pi * radius / 2  # arc length of a quarter turn (m)
    forward = arc_step(np.zeros(3), 1.0, 1 / radius, quarter)
    np.testing.assert_allclose(forward, [radius, radius, math.pi / 2], atol=1e-12)
    backward = arc_step(np.zeros(3), -1.0, 1 / radius, quarter)
    np.testing.assert_allclose(backward, [-radius, radius, -math.pi / 2], atol=1e-12)


def test_arc_step_full_circle_returns_to_start() -> None:
    start = np.array([3.0, 4.0, -1.0])
    end = arc_step(start, 1.0, 0.5, 2 * math.pi / 0.5)
    np.testing.assert_allclose(end[:2], start[:2], atol=1e-12)
    assert end[2] == pytest.approx(start[2] + 2 * math.pi)


@pytest.mark.parametrize("speed", [1.0, -2.0])
def test_arc_step_straight_line(speed: float) -> None:
    start = np.array([1.0, 2.0, math.radians(30.0)])
    end = arc_step(start, speed, 0.0, 2.0)
    distance = speed * 2.0
    expected = [1.0 + distance * math.cos(start[2]), 2.0 + distance * math.sin(start[2]), start[2]]
    np.testing.assert_allclose(end, expected, atol=1e-12)


def test_arc_step_tiny_curvature_is_continuous_with_straight() -> None:
    start = np.array([0.0, 0.0, 0.3])
    straight = arc_step(start, 1.0, 0.0, 5.0)
    nearly = arc_step(start, 1.0, 1e-12, 5.0)
    np.testing.assert_allclose(nearly, straight, atol=1e-10)


def test_arc_step_composes_exactly() -> None:
    """Constant controls: many small steps land where one large step does."""
    pose = np.array([0.5, -0.5, 2.0])
    one = arc_step(pose, -1.2, 0.8, 4.0)
    many = pose
    for _ in range(40):
        many = arc_step(many, -1.2, 0.8, 0.1)
    np.testing.assert_allclose(many, one, atol=1e-10)


def test_arc_step_vectorised_shapes() -> None:
    rng = np.random.default_rng(0)
    poses = rng.normal(size=(7, 3))
    speeds = rng.uniform(-2, 2, size=7)
    kappas = rng.uniform(-1, 1, size=7)
    batch = arc_step(poses, speeds, kappas, 0.5)
    assert batch.shape == (7, 3)
    for i in range(7):
        np.testing.assert_allclose(batch[i], arc_step(poses[i], speeds[i], kappas[i], 0.5))
    # Leading axes of any rank; scalar controls broadcast.
    assert arc_step(rng.normal(size=(2, 4, 3)), 1.0, 0.2, 0.1).shape == (2, 4, 3)
    # One pose, many controls (a fan of motion primitives).
    fan = arc_step(np.zeros(3), 1.0, np.linspace(-1, 1, 5), 1.0)
    assert fan.shape == (5, 3)
    np.testing.assert_allclose(fan[:, 2], np.linspace(-1, 1, 5))
    assert arc_step(np.zeros(3), 1.0, 0.0, 1.0).shape == (3,)


def test_wrap_angle_range_and_values() -> None:
    angles = np.linspace(-20, 20, 4001)
    wrapped = wrap_angle(angles)
    assert np.all(wrapped >= -math.pi) and np.all(wrapped < math.pi)
    np.testing.assert_allclose(np.sin(wrapped), np.sin(angles), atol=1e-12)
    np.testing.assert_allclose(np.cos(wrapped), np.cos(angles), atol=1e-12)
    assert wrap_angle(math.pi) == pytest.approx(-math.pi)
    assert wrap_angle(-math.pi) == pytest.approx(-math.pi)
    assert wrap_angle(0.0) == 0.0
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(-3 * math.pi / 2) == pytest.approx(math.pi / 2)
    assert float(wrap_angle(7.0)) == pytest.approx(7.0 - 2 * math.pi)


@pytest.mark.parametrize("vehicle", list(PRESETS.values()), ids=list(PRESETS))
def test_steer_curvature_round_trip(vehicle) -> None:
    steer = np.linspace(-vehicle.max_steer, vehicle.max_steer, 11)
    kappa = np.tan(steer) / vehicle.wheelbase
    np.testing.assert_allclose(steer_from_curvature(kappa, vehicle), steer, atol=1e-12)
    assert np.max(np.abs(kappa)) == pytest.approx(vehicle.max_curvature)


def test_preset_turning_radii() -> None:
    assert PAPER_CAR.min_turning_radius == pytest.approx(1.0)
    assert TPCAP_CAR.min_turning_radius == pytest.approx(2.8 / math.tan(0.7))


def test_wrap_angle_of_a_float_is_a_float_equal_to_the_array_result() -> None:
    for angle in (0.0, 3.5, -7.2, 100.0, math.pi):
        wrapped = wrap_angle(angle)
        assert isinstance(wrapped, float)
        assert wrapped == float(wrap_angle(np.array([angle]))[0])


def test_count_cusps_ignores_short_runs_and_standing() -> None:
    # forward 1 m, reverse 2 cm (creep: no manoeuvre), forward 1 m: no cusp
    assert count_cusps([1, -1, 1], [1.0, 0.02, 1.0]) == 0
    # forward, reverse, forward, each a real run: two cusps
    assert count_cusps([1, -1, 1], [1.0, 0.5, 1.0]) == 2
    # standing intervals neither end a run nor add travel
    assert count_cusps([1, 0, 1, -1], [0.03, 5.0, 0.03, 1.0]) == 1
    # an empty forward section before the reverse manoeuvre is no cusp
    assert count_cusps([1, -1], [0.0, 2.0]) == 0
    assert count_cusps([], []) == 0
    assert CUSP_MIN_TRAVEL_M == 0.05


def test_body_to_world_rotates_and_translates() -> None:
    body = np.array([[1.0, 0.0], [0.0, 2.0]])
    out = body_to_world(np.array([[1.0, 2.0, math.pi / 2]]), body)
    assert out.shape == (1, 2, 2)
    np.testing.assert_allclose(out[0], [[1.0, 3.0], [-1.0, 2.0]], atol=1e-12)
    single = body_to_world(np.array([1.0, 2.0, math.pi / 2]), body)
    np.testing.assert_array_equal(single, out[0])
    np.testing.assert_array_equal(footprint_corners(PAPER_CAR, np.zeros((2, 3))),
                                  body_to_world(np.zeros((2, 3)), PAPER_CAR.body_corners()))


def test_along_heading_moves_a_point_ahead_or_behind() -> None:
    np.testing.assert_allclose(along_heading(1.0, 2.0, math.pi / 2, 3.0), (1.0, 5.0),
                               atol=1e-12)
    np.testing.assert_allclose(along_heading(1.0, 2.0, 0.0, -0.5), (0.5, 2.0))
    # the rear axle from the body's centre is the same number as written out by hand
    x, y, h, d = 3.7, -1.2, 2.4, TPCAP_CAR.centre_offset
    assert along_heading(x, y, h, -d) == (x - d * math.cos(h), y - d * math.sin(h))


def test_body_to_world_at_is_the_scalar_form_of_body_to_world() -> None:
    body = TPCAP_CAR.body_corners()
    for pose in ((1.0, 2.0, 0.3), (-4.0, 0.5, -2.9), (0.0, 0.0, 0.0)):
        scalar = body_to_world_at(*pose, [tuple(c) for c in body.tolist()])
        assert np.array_equal(np.array(scalar), body_to_world(np.array(pose), body))
