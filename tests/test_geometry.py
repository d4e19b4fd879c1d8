"""Footprints, collision and clearance queries, bounds, and convex decomposition."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from park_env.geometry import CollisionChecker, convex_parts
from park_env.kinematics import footprint, footprint_corners, footprints
from park_env.scenario import Scenario
from park_env.vehicle import HIGHWAY_CAR, PAPER_CAR, PRESETS, TPCAP_CAR, Vehicle

PRESET_ITEMS = list(PRESETS.items())


def signed_area(vertices: np.ndarray) -> float:
    """Shoelace area (m^2): positive for counter-clockwise vertices."""
    x, y = np.asarray(vertices)[:, 0], np.asarray(vertices)[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


# ---------------------------------------------------------------------------- footprints
@pytest.mark.parametrize(("name", "vehicle"), PRESET_ITEMS, ids=[n for n, _ in PRESET_ITEMS])
def test_footprint_corners_at_origin(name: str, vehicle: Vehicle) -> None:
    corners = footprint_corners(vehicle, np.zeros(3))
    back, front, half = -vehicle.rear_overhang, vehicle.wheelbase + vehicle.front_overhang, (
        vehicle.width / 2
    )
    np.testing.assert_allclose(
        corners, [[back, -half], [front, -half], [front, half], [back, half]]
    )


@pytest.mark.parametrize(("name", "vehicle"), PRESET_ITEMS, ids=[n for n, _ in PRESET_ITEMS])
def test_footprint_area_orientation_and_centre(name: str, vehicle: Vehicle) -> None:
    rng = np.random.default_rng(1)
    poses = np.column_stack([rng.uniform(-50, 50, 20), rng.uniform(-50, 50, 20),
                             rng.uniform(-math.pi, math.pi, 20)])
    corners = footprint_corners(vehicle, poses)
    assert corners.shape == (20, 4, 2)
    for pose, quad in zip(poses, corners, strict=True):
        assert signed_area(quad) == pytest.approx(vehicle.length * vehicle.width)  # CCW
        centre = quad.mean(axis=0)
        expected = pose[:2] + vehicle.centre_offset * np.array([math.cos(pose[2]),
                                                                math.sin(pose[2])])
        np.testing.assert_allclose(centre, expected, atol=1e-9)
    polygons = footprints(vehicle, poses)
    assert polygons.shape == (20,)
    np.testing.assert_allclose(shapely.area(polygons), vehicle.length * vehicle.width)
    assert footprint(vehicle, poses[0]).equals(polygons[0])


def test_preset_dimensions() -> None:
    assert TPCAP_CAR.length == pytest.approx(0.929 + 2.8 + 0.96)
    assert HIGHWAY_CAR.length == pytest.approx(5.0)
    assert HIGHWAY_CAR.centre_offset == pytest.approx(2.5)  # centre 2.5 m ahead of the axle
    heading_up = footprint_corners(HIGHWAY_CAR, np.array([0.0, 0.0, math.pi / 2]))
    np.testing.assert_allclose(heading_up.min(axis=0), [-1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(heading_up.max(axis=0), [1.0, 5.0], atol=1e-12)


# ---------------------------------------------------------------------------- collisions
def box(xmin: float, ymin: float, xmax: float, ymax: float) -> list[tuple[float, float]]:
    return [(xmin, ymin), (xmax, ymin), (xmax, ymax), (xmin, ymax)]


def wall_scenario(model: str, bounds=None) -> Scenario:
    """PAPER_CAR (0.2 m behind, 1.2 m ahead of the axle, 0.6 m wide) and a wall at x in [2, 3]."""
    return Scenario(
        start=(-5.0, 0.0, 0.0), goal=(-5.0, 3.0, 0.0), vehicle=PAPER_CAR,
        obstacles=(box(2.0, -1.0, 3.0, 1.0),), bounds=bounds, collision_model=model,
    )


def test_collides_footprint_versus_point() -> None:
    poses = np.array([
        [0.0, 0.0, 0.0],   # front bumper at x = 1.2: clear for both
        [1.0, 0.0, 0.0],   # bumper at 2.2 inside the wall, axle outside
        [2.5, 0.0, 0.0],   # axle inside the wall
        [1.0, 0.0, math.pi],  # facing away: rear bumper at 1.2, clear
    ])
    footprint_hits = CollisionChecker(wall_scenario("footprint")).collides(poses)
    point_hits = CollisionChecker(wall_scenario("point")).collides(poses)
    assert footprint_hits.tolist() == [False, True, True, False]
    assert point_hits.tolist() == [False, False, True, False]


def test_collides_with_bounds() -> None:
    checker = CollisionChecker(wall_scenario("footprint", bounds=(-10.0, -2.0, 10.0, 2.0)))
    poses = np.array([
        [-5.0, 0.0, 0.0],
        [-5.0, 1.5, 0.0],        # body reaches y = 1.8: inside
        [-5.0, 1.8, 0.0],        # body reaches y = 2.1: outside
        [9.5, 1.5, 0.0],         # bumper at x = 10.7: outside
        [-5.0, 12.0, 0.0],       # completely outside
    ])
    assert checker.collides(poses).tolist() == [False, False, True, True, True]
    point = CollisionChecker(wall_scenario("point", bounds=(-10.0, -2.0, 10.0, 2.0)))
    assert point.collides(poses).tolist() == [False, False, False, False, True]


def test_clearance_values() -> None:
    pose = np.array([[0.0, 0.0, 0.0]])
    footprint_checker = CollisionChecker(wall_scenario("footprint"))
    point_checker = CollisionChecker(wall_scenario("point"))
    assert footprint_checker.clearance(pose)[0] == pytest.approx(2.0 - 1.2)
    assert point_checker.clearance(pose)[0] == pytest.approx(2.0)
    bounded = CollisionChecker(wall_scenario("footprint", bounds=(-10.0, -0.5, 10.0, 0.5)))
    assert bounded.clearance(pose)[0] == pytest.approx(0.5 - 0.3)  # to the bound y = +-0.5
    assert footprint_checker.clearance(np.array([[1.0, 0.0, 0.0]]))[0] == 0.0
    empty = Scenario(start=(0, 0, 0), goal=(1, 1, 0), vehicle=PAPER_CAR)
    assert math.isinf(CollisionChecker(empty).clearance(pose)[0])
    assert not CollisionChecker(empty).collides(pose)[0]


def test_clearance_is_vectorised() -> None:
    checker = CollisionChecker(wall_scenario("point"))
    xs = np.linspace(-3.0, 1.5, 10)
    poses = np.column_stack([xs, np.zeros(10), np.zeros(10)])
    np.testing.assert_allclose(checker.clearance(poses), 2.0 - xs)


@pytest.mark.parametrize("model", ["footprint", "point"])
def test_collides_along_a_trajectory(model: str) -> None:
    checker = CollisionChecker(wall_scenario(model))
    xs = np.linspace(-5.0, 5.0, 101)
    through = np.column_stack([xs, np.zeros_like(xs), np.zeros_like(xs)])
    beside = np.column_stack([xs, np.full_like(xs, 3.0), np.zeros_like(xs)])
    assert checker.collides(through).any()
    assert not checker.collides(beside).any()


@pytest.mark.parametrize("model", ["footprint", "point"])
def test_path_collides_between_samples(model: str) -> None:
    """Two clear poses either side of a 1 cm wall: the samples miss it, the path does
    not; a path beside the wall, and one turning on the spot near it, are clear."""
    thin = Scenario(start=(-5.0, 0.0, 0.0), goal=(5.0, 0.0, 0.0), vehicle=PAPER_CAR,
                    obstacles=(box(0.0, -1.0, 0.01, 1.0),), collision_model=model)
    checker = CollisionChecker(thin)
    across = np.array([[-1.3, 0.0, 0.0], [0.25, 0.0, 0.0], [1.0, 0.0, 0.0]])
    assert not checker.collides(across).any()
    assert checker.path_collides(across).tolist() == [True, False, False]
    beside = across + np.array([0.0, 2.0, 0.0])
    assert not checker.path_collides(beside).any()
    turning = np.column_stack([np.full(5, -2.0), np.zeros(5), np.linspace(0, math.pi, 5)])
    assert not checker.path_collides(turning).any()
    assert checker.path_collides(across[:1]).tolist() == [False]


def test_concave_obstacle_notch_is_free() -> None:
    """A U-shaped (concave) obstacle: its notch is free space, its arms are not."""
    u_shape = [(0, 0), (6, 0), (6, 4), (4, 4), (4, 1), (2, 1), (2, 4), (0, 4)]
    scenario = Scenario(start=(3, 3, 0), goal=(3, 6, 0), vehicle=PAPER_CAR,
                        obstacles=(u_shape[::-1],), collision_model="point")  # CW input
    checker = CollisionChecker(scenario)
    assert checker.collides(np.array([[3, 3, 0], [1, 3, 0], [3, 0.5, 0]])).tolist() == [
        False, True, True
    ]
    assert checker.clearance(np.array([[3.0, 3.0, 0.0]]))[0] == pytest.approx(1.0)


# ---------------------------------------------------------------------------- convex parts
def test_convex_parts_of_concave_polygon() -> None:
    l_shape = [(0, 0), (4, 0), (4, 1), (1, 1), (1, 3), (0, 3)]
    for vertices in (l_shape, l_shape[::-1]):
        parts = convex_parts(vertices)
        assert len(parts) >= 2
        for part in parts:
            assert signed_area(part) > 0  # CCW
            shape = shapely.Polygon(part)
            assert shape.convex_hull.area == pytest.approx(shape.area)
        union = shapely.union_all([shapely.Polygon(p) for p in parts])
        assert union.symmetric_difference(shapely.Polygon(vertices)).area == pytest.approx(
            0.0, abs=1e-9
        )
        assert sum(shapely.Polygon(p).area for p in parts) == pytest.approx(6.0)  # no overlap


def test_convex_parts_keeps_convex_polygon_whole_and_ccw() -> None:
    clockwise = box(0, 0, 2, 1)[::-1]
    parts = convex_parts(clockwise)
    assert len(parts) == 1
    assert parts[0].shape == (4, 2)
    assert signed_area(parts[0]) == pytest.approx(2.0)


def test_convex_parts_drop_repeated_vertices() -> None:
    """A zero-length edge has no normal: a repeated vertex (as in TPCAP Case19) once gave
    the keep-out rows NaN."""
    from park_env.geometry import convex_parts

    for polygon in ([(0, 0), (1, 0), (1, 0), (1, 1), (0, 1)],
                    [(0, 0), (2, 0), (2, 2), (1, 1), (1, 1), (0, 2)]):
        for piece in convex_parts(polygon):
            edges = np.roll(piece, -1, axis=0) - piece
            assert np.all(np.linalg.norm(edges, axis=1) > 1e-9)
