"""Path constraints: keep-out zones, walls, the paper's reverse-parking trigger, STCs.

Distances are checked against shapely, an independent geometry engine.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from park_env.kinematics import footprint_corners
from park_env.scenario import Scenario
from park_env.scenes import make_scene
from park_env.vehicle import PAPER_CAR, TPCAP_CAR
from planner.constraints import (
    KeepOutZones,
    PaperReverseTrigger,
    WorkspaceBounds,
    body_points,
    stack_rows,
    stc,
)
from planner.constraints.rows import world_points

#: convex obstacles of several shapes, CCW and CW (the planner must not care)
BOX = ((2.0, 1.0), (5.0, 1.0), (5.0, 3.0), (2.0, 3.0))
TRIANGLE = ((-6.0, -1.0), (-2.0, -3.0), (-3.0, 2.0))
PENTAGON_CW = tuple((3.0 + 1.5 * math.cos(-a), -5.0 + 1.5 * math.sin(-a))
                    for a in np.linspace(0, 2 * math.pi, 6)[:-1] + 0.3)
OBSTACLES = (BOX, TRIANGLE, PENTAGON_CW)
#: an L-shaped (non-convex) obstacle; its notch [1, 4] x [1, 4] is free space
L_SHAPE = ((0.0, 0.0), (4.0, 0.0), (4.0, 1.0), (1.0, 1.0), (1.0, 4.0), (0.0, 4.0))


def scenario(obstacles=OBSTACLES, model="point", vehicle=PAPER_CAR, bounds=None) -> Scenario:
    return Scenario(start=(0.0, 0.0, 0.0), goal=(1.0, 0.0, 0.0), vehicle=vehicle,
                    obstacles=obstacles, bounds=bounds, collision_model=model)


def random_poses(rng: np.random.Generator, n: int, lo=-9.0, hi=9.0) -> np.ndarray:
    return np.column_stack([rng.uniform(lo, hi, (n, 2)), rng.uniform(-np.pi, np.pi, n)])


def shapes(sc: Scenario, poses: np.ndarray):
    if sc.collision_model == "point":
        return shapely.points(poses[:, :2])
    return shapely.polygons(footprint_corners(sc.vehicle, poses))


CASES = [("point", PAPER_CAR), ("footprint", PAPER_CAR), ("footprint", TPCAP_CAR)]
CASE_IDS = ["point", "footprint-paper", "footprint-tpcap"]


# ---------------------------------------------------------------------------- separation
@pytest.mark.parametrize(("model", "vehicle"), CASES, ids=CASE_IDS)
def test_separation_equals_shapely_distance_when_clear(model, vehicle) -> None:
    sc = scenario(model=model, vehicle=vehicle)
    zones = KeepOutZones(sc, margin=0.0, slots=3, include_bounds=False)
    poses = random_poses(np.random.default_rng(0), 400)
    sep, normal, offset = zones.separation(poses)
    assert sep.shape == (400, 3) and normal.shape == (400, 3, 2) and offset.shape == (400, 3)
    car = shapes(sc, poses)
    checked = 0
    for p, poly in enumerate(OBSTACLES):
        piece = shapely.Polygon(poly)
        clear = ~shapely.intersects(piece, car)
        want = shapely.distance(piece, car[clear])
        np.testing.assert_allclose(sep[clear, p], want, atol=1e-9)
        checked += int(clear.sum())
    assert checked > 600


@pytest.mark.parametrize(("model", "vehicle"), CASES, ids=CASE_IDS)
def test_separation_line_separates_car_and_piece(model, vehicle) -> None:
    """The returned normal and offset describe a line with the piece on one side
    (``n . q <= offset``) and every body point at least ``sep`` beyond it."""
    sc = scenario(model=model, vehicle=vehicle)
    zones = KeepOutZones(sc, margin=0.0, slots=3, include_bounds=False)
    poses = random_poses(np.random.default_rng(1), 200)
    sep, normal, offset = zones.separation(poses)
    np.testing.assert_allclose(np.linalg.norm(normal, axis=-1), 1.0, atol=1e-12)
    corners = world_points(poses, zones.body)  # (N, C, 2)
    for p, poly in enumerate(OBSTACLES):
        V = np.asarray(poly)
        np.testing.assert_allclose((normal[:, p] @ V.T).max(axis=1), offset[:, p], atol=1e-9)
        low = np.einsum("nx,ncx->nc", normal[:, p], corners).min(axis=1)
        np.testing.assert_allclose(low - offset[:, p], sep[:, p], atol=1e-9)


def test_separation_of_a_point_inside_is_minus_its_depth() -> None:
    sc = scenario(model="point")
    zones = KeepOutZones(sc, margin=0.0, slots=3, include_bounds=False)
    rng = np.random.default_rng(2)
    inside_count = 0
    for p, poly in enumerate(OBSTACLES):
        piece = shapely.Polygon(poly)
        xmin, ymin, xmax, ymax = piece.bounds
        pts = np.column_stack([rng.uniform(xmin, xmax, 300), rng.uniform(ymin, ymax, 300),
                               np.zeros(300)])
        inside = shapely.contains_xy(piece, pts[:, 0], pts[:, 1])
        sep, _, _ = zones.separation(pts[inside])
        depth = shapely.distance(piece.exterior, shapely.points(pts[inside, :2]))
        assert np.all(sep[:, p] < 0)
        np.testing.assert_allclose(sep[:, p], -depth, atol=1e-9)
        inside_count += int(inside.sum())
    assert inside_count > 300


@pytest.mark.parametrize("vehicle", [PAPER_CAR, TPCAP_CAR], ids=["paper", "tpcap"])
def test_separation_of_an_overlapping_footprint_is_its_penetration_depth(vehicle) -> None:
    """Negative separation is the minimum translation distance: moving the car by
    ``-sep`` along the normal just clears it, and no shorter move in any direction does.
    """
    sc = scenario(model="footprint", vehicle=vehicle)
    zones = KeepOutZones(sc, margin=0.0, slots=3, include_bounds=False)
    rng = np.random.default_rng(3)
    piece = shapely.Polygon(BOX)
    # rear-axle poses near the box so that the body overlaps it
    poses = np.column_stack([rng.uniform(1.0, 6.0, 300), rng.uniform(0.0, 4.0, 300),
                             rng.uniform(-np.pi, np.pi, 300)])
    overlapping = shapely.intersects(piece, shapes(sc, poses))
    poses = poses[overlapping][:40]
    assert len(poses) == 40
    sep, normal, _ = zones.separation(poses)
    assert np.all(sep[:, 0] < 0)
    directions = np.array([[math.cos(a), math.sin(a)] for a in np.linspace(0, 2 * math.pi, 36)])
    for pose, depth, n in zip(poses, -sep[:, 0], normal[:, 0], strict=True):
        def moved(shift, pose=pose):
            return shapely.Polygon(footprint_corners(vehicle, pose + [*shift, 0.0]))
        assert not shapely.intersects(piece, moved((depth + 1e-6) * n))
        assert shapely.intersects(piece, moved((depth - 1e-3) * n))
        for d in directions:  # no shorter translation separates them
            assert shapely.intersects(piece, moved((depth - 1e-3) * d))


# ---------------------------------------------------------------------------- rows
@pytest.mark.parametrize(("model", "vehicle"), CASES, ids=CASE_IDS)
@pytest.mark.parametrize("margin", [0.0, 0.1])
def test_rows_at_the_reference_reproduce_separation_minus_margin(model, vehicle, margin):
    sc = scenario(model=model, vehicle=vehicle, bounds=(-10.0, -10.0, 10.0, 10.0))
    zones = KeepOutZones(sc, margin=margin, slots=3)
    poses = random_poses(np.random.default_rng(4), 150)
    rows = zones.rows(poses)
    C = len(body_points(sc))
    assert rows.e.shape[1] == zones.rows_per_node == 3 * C
    value = (np.einsum("nri,ni->nr", rows.G, poses) - rows.e).reshape(len(poses), 3, C)
    sep, _, _ = zones.separation(poses)
    nearest = np.sort(sep, axis=1)[:, :3]  # the three most critical pieces, walls included
    np.testing.assert_allclose(value.min(axis=2), nearest - margin, atol=1e-9)


def test_rows_are_the_linearisation_of_the_corner_constraint() -> None:
    """Moving the pose a little, the rows predict the corner's distance to the reference
    separating line to first order (the heading enters through the corner's rotation)."""
    sc = scenario(model="footprint", vehicle=TPCAP_CAR)
    zones = KeepOutZones(sc, margin=0.0, slots=1, include_bounds=False)
    poses = random_poses(np.random.default_rng(5), 50)
    rows = zones.rows(poses)
    sep, normal, offset = zones.separation(poses)
    nearest = np.argmin(sep, axis=1)
    n = normal[np.arange(50), nearest]
    d = offset[np.arange(50), nearest]
    delta = np.random.default_rng(6).normal(size=poses.shape)
    for eps, bound in ((1e-3, 1e-5), (1e-4, 1e-7)):
        moved = poses + eps * delta
        corners = world_points(moved, zones.body)  # (N, 4, 2)
        true = np.einsum("nx,ncx->nc", n, corners) - d[:, None]
        linear = np.einsum("nri,ni->nr", rows.G, moved) - rows.e
        assert np.abs(linear - true).max() < bound


def test_far_pieces_get_rows_that_cannot_bind() -> None:
    far = ((500.0, 500.0), (501.0, 500.0), (501.0, 501.0))
    sc = scenario(obstacles=(BOX, far), model="point")
    zones = KeepOutZones(sc, margin=0.0, slots=2, include_bounds=False)
    poses = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 1.0]])
    rows = zones.rows(poses)
    value = np.einsum("nri,ni->nr", rows.G, poses) - rows.e
    sep, _, _ = zones.separation(poses)
    np.testing.assert_allclose(value[:, 0], sep[:, 0], atol=1e-12)  # the box binds
    assert np.all(value[:, 1] > 100.0)  # the far piece is a slack row


# ---------------------------------------------------------------------------- violation
@pytest.mark.parametrize(("model", "vehicle"), CASES, ids=CASE_IDS)
def test_violation_zero_when_clear_positive_inside(model, vehicle) -> None:
    margin = 0.05
    sc = scenario(model=model, vehicle=vehicle)
    zones = KeepOutZones(sc, margin=margin, slots=3, include_bounds=False)
    poses = random_poses(np.random.default_rng(7), 500)
    viol = zones.violation(poses)
    car = shapes(sc, poses)
    union = shapely.union_all([shapely.Polygon(p) for p in OBSTACLES])
    distance = shapely.distance(union, car)
    hit = shapely.intersects(union, car)
    clear = ~hit & (distance >= margin)
    near = ~hit & (distance < margin)
    assert clear.sum() > 100 and hit.sum() > 20
    assert np.all(viol[clear] == 0.0)
    assert np.all(viol[hit] > margin)
    np.testing.assert_allclose(viol[near], margin - distance[near], atol=1e-9)


def test_walls_from_bounds_act_as_obstacles() -> None:
    bounds = (-4.0, -3.0, 6.0, 5.0)
    sc = scenario(obstacles=(), model="point", bounds=bounds)
    zones = KeepOutZones(sc, margin=0.0, slots=3)
    assert zones.pieces == 4
    rng = np.random.default_rng(8)
    poses = random_poses(rng, 400, lo=-8.0, hi=8.0)
    box = shapely.box(*bounds)
    inside = shapely.contains_xy(box, poses[:, 0], poses[:, 1])
    to_wall = shapely.distance(box.exterior, shapely.points(poses[:, :2]))
    sep, _, _ = zones.separation(poses)
    np.testing.assert_allclose(sep.min(axis=1)[inside], to_wall[inside], atol=1e-9)
    assert np.all(sep.min(axis=1)[~inside] < 0)
    viol = zones.violation(poses)
    assert np.all(viol[inside] == 0.0)
    # outside, the depth inside the deepest wall: how far the point is past a side
    x, y = poses[:, 0], poses[:, 1]
    past = np.column_stack([bounds[0] - x, bounds[1] - y, x - bounds[2], y - bounds[3]])
    np.testing.assert_allclose(viol[~inside], past.max(axis=1)[~inside], atol=1e-9)
    beside = (past > 0).sum(axis=1) == 1  # off one side only: that is the distance
    np.testing.assert_allclose(viol[beside], to_wall[beside], atol=1e-9)
    # the same walls without the bounds: nothing to keep out
    assert KeepOutZones(sc, margin=0.0, slots=3, include_bounds=False).pieces == 0


def test_walls_keep_the_whole_footprint_inside() -> None:
    bounds = (-15.0, 0.0, 15.0, 12.5)
    sc = scenario(obstacles=(), model="footprint", vehicle=TPCAP_CAR, bounds=bounds)
    zones = KeepOutZones(sc, margin=0.0, slots=4)
    # rear axle inside the box, but the nose pokes through the wall x = 15
    # ... and, heading up with the axle 0.5 m off the wall y = 0, the tail pokes through
    poses = np.array([[13.0, 6.0, 0.0], [5.0, 6.0, 0.0], [5.0, 0.5, math.pi / 2]])
    viol = zones.violation(poses)
    nose = 13.0 + TPCAP_CAR.wheelbase + TPCAP_CAR.front_overhang - 15.0
    assert viol[0] == pytest.approx(nose, abs=1e-9)
    assert viol[1] == 0.0
    assert viol[2] == pytest.approx(TPCAP_CAR.rear_overhang - 0.5, abs=1e-9)
    # WorkspaceBounds, the paper-trigger form's wall rows, agree on the same poses
    wb = WorkspaceBounds(bounds, body_points(sc), margin=0.0)
    np.testing.assert_allclose(wb.violation(poses), viol, atol=1e-9)


def test_workspace_bounds_rows_at_reference_are_distances_to_the_sides() -> None:
    bounds = (-4.0, 0.0, 4.0, 5.0)
    sc = scenario(obstacles=(), model="point", bounds=bounds)
    wb = WorkspaceBounds(bounds, body_points(sc), margin=0.1)
    poses = np.array([[0.0, 1.0, 0.3], [3.0, 4.5, -2.0], [5.0, -1.0, 0.0]])
    rows = wb.rows(poses)
    value = np.einsum("nri,ni->nr", rows.G, poses) - rows.e
    x, y = poses[:, 0], poses[:, 1]
    want = np.column_stack([x + 4.0, y - 0.0, 4.0 - x, 5.0 - y]) - 0.1
    np.testing.assert_allclose(value, want, atol=1e-12)
    np.testing.assert_allclose(wb.violation(poses), np.maximum(-want.min(axis=1), 0.0))


def test_non_convex_obstacle_is_split_and_its_notch_stays_free() -> None:
    sc = scenario(obstacles=(L_SHAPE,), model="point")
    zones = KeepOutZones(sc, margin=0.0, slots=4, include_bounds=False)
    assert zones.pieces >= 2  # split by convex_parts
    L = shapely.Polygon(L_SHAPE)
    rng = np.random.default_rng(9)
    poses = random_poses(rng, 600, lo=-2.0, hi=6.0)
    sep, _, _ = zones.separation(poses)
    pts = shapely.points(poses[:, :2])
    inside = shapely.contains(L, pts)
    outside = ~shapely.intersects(L, pts)
    np.testing.assert_allclose(sep.min(axis=1)[outside], shapely.distance(L, pts[outside]),
                               atol=1e-9)
    viol = zones.violation(poses)
    assert np.all(viol[inside] > 0)
    assert np.all(viol[outside] == 0)
    notch = poses[:, 0] > 1.0
    notch &= poses[:, 1] > 1.0
    notch &= (poses[:, 0] < 4.0) & (poses[:, 1] < 4.0)
    assert notch.sum() > 20 and np.all(viol[notch] == 0)  # a convex hull would fill it


def test_non_convex_obstacle_footprint() -> None:
    sc = scenario(obstacles=(L_SHAPE,), model="footprint", vehicle=PAPER_CAR)
    zones = KeepOutZones(sc, margin=0.0, slots=4, include_bounds=False)
    L = shapely.Polygon(L_SHAPE)
    poses = random_poses(np.random.default_rng(10), 600, lo=-2.0, hi=6.0)
    car = shapes(sc, poses)
    hit = shapely.intersects(L, car)
    sep, _, _ = zones.separation(poses)
    np.testing.assert_allclose(sep.min(axis=1)[~hit], shapely.distance(L, car[~hit]),
                               atol=1e-9)
    assert np.all(sep.min(axis=1)[hit] < 0)


# ---------------------------------------------------------------------------- STC
def test_stc_function() -> None:
    g = np.array([-2.0, -2.0, -0.5, 0.0, 1.0, 3.0, -1.0])
    c = np.array([3.0, -1.0, 0.4, 5.0, 5.0, -2.0, 0.0])
    h = stc(g, c)
    np.testing.assert_allclose(h, [6.0, -2.0, 0.2, 0.0, 0.0, 0.0, 0.0])
    # positive exactly when the trigger fires (g < 0) and the constraint is violated (c > 0)
    assert np.array_equal(h > 0, (g < 0) & (c > 0))


PAPER_B, PAPER_GAP = 1.0, 2.0


def paper_h(X: np.ndarray) -> np.ndarray:
    x, y = X[:, 0], X[:, 1]
    return -np.minimum(np.minimum(x + PAPER_B, PAPER_B - x), 0.0) * (PAPER_GAP - y)


def paper_grid() -> np.ndarray:
    # offsets keep grid points off the blocks' edges x = +-1, y = 2
    xs = np.linspace(-7.95, 7.95, 81) + 0.013
    ys = np.linspace(0.05, 4.95, 41) + 0.007
    gx, gy = np.meshgrid(xs, ys)
    return np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])


def test_paper_trigger_h_is_the_papers_formula() -> None:
    X = paper_grid()
    trig = PaperReverseTrigger()
    np.testing.assert_allclose(trig.h(X), paper_h(X), atol=1e-12)
    np.testing.assert_allclose(trig.violation(X), np.maximum(paper_h(X), 0.0), atol=1e-12)
    # a few values by hand: deep in the right block, in the gap, above the blocks
    h = trig.h(np.array([[3.0, 0.5, 0.0], [0.0, 0.5, 0.0], [3.0, 3.0, 0.0], [-1.5, 1.0, 0.0]]))
    np.testing.assert_allclose(h, [2.0 * 1.5, 0.0, -2.0 * 1.0, 0.5 * 1.0])


def test_paper_trigger_positive_exactly_inside_the_blocks() -> None:
    sc = make_scene("paper_reverse")
    X = paper_grid()
    blocks = shapely.union_all([shapely.Polygon(p) for p in sc.obstacles])
    inside = shapely.contains_xy(blocks, X[:, 0], X[:, 1])
    assert 0 < inside.sum() < len(X)
    h = PaperReverseTrigger().h(X)
    assert np.array_equal(h > 0, inside)
    # ... which is the keep-out of the same two blocks as compound triggers
    zones = KeepOutZones(sc, margin=0.0, slots=2, include_bounds=False)
    assert np.array_equal(zones.violation(X) > 0, h > 0)


def test_paper_trigger_margin_narrows_the_gap_and_raises_the_blocks() -> None:
    trig = PaperReverseTrigger(half_gap=1.0, gap_depth=2.0, margin=0.1)
    assert trig.b == pytest.approx(0.9) and trig.y_gap == pytest.approx(2.1)
    X = np.array([[0.95, 1.0, 0.0], [0.85, 1.0, 0.0], [3.0, 2.05, 0.0], [3.0, 2.15, 0.0]])
    assert list(trig.violation(X) > 0) == [True, False, True, False]


def paper_states(rng: np.random.Generator, n: int) -> np.ndarray:
    X = np.column_stack([rng.uniform(-6, 6, n), rng.uniform(0, 5, n), rng.uniform(-3, 3, n)])
    # keep off the kinks of min(.) and of the trigger so h is differentiable there
    ok = (np.abs(np.abs(X[:, 0]) - PAPER_B) > 0.05) & (np.abs(X[:, 0]) > 0.05)
    return X[ok]


def test_linearised_trigger_rows_equal_h_at_the_reference() -> None:
    trig = PaperReverseTrigger()
    X = paper_states(np.random.default_rng(11), 300)
    rows = trig.rows(X)
    assert rows.e.shape[1] == trig.rows_per_node == 1
    value = np.einsum("nri,ni->nr", rows.G, X)[:, 0] - rows.e[:, 0]  # G X >= e  <=>  -h <= 0
    np.testing.assert_allclose(-value, trig.h(X), atol=1e-12)


def test_linearised_trigger_rows_have_the_gradient_of_h() -> None:
    trig = PaperReverseTrigger()
    X = paper_states(np.random.default_rng(12), 300)
    G = trig.rows(X).G[:, 0, :]
    eps = 1e-6
    fd = np.column_stack([(trig.h(X + eps * e) - trig.h(X - eps * e)) / (2 * eps)
                          for e in np.eye(3)])
    np.testing.assert_allclose(-G, fd, atol=1e-6)
    # where the trigger is inactive (in the gap, |x| < b) the gradient is zero: the
    # linearisation gives no warning of the blocks (the trap DESIGN.md describes)
    in_gap = np.abs(X[:, 0]) < PAPER_B
    assert in_gap.sum() > 10
    np.testing.assert_allclose(G[in_gap], 0.0)


def test_stack_rows_concatenates_providers() -> None:
    sc = make_scene("paper_reverse")
    X = paper_states(np.random.default_rng(13), 20)
    parts = [WorkspaceBounds(sc.bounds, body_points(sc), 0.0).rows(X),
             PaperReverseTrigger().rows(X)]
    rows = stack_rows(parts, len(X))
    assert rows.e.shape[1] == 4 + 1
    np.testing.assert_array_equal(rows.G[:, 4], parts[1].G[:, 0])
    assert stack_rows([], 7, columns=3).G.shape == (7, 0, 3)
    assert stack_rows([], 7).G.shape == (7, 0, 6)  # interval rows span both end poses


def test_separation_keeps_its_last_two_answers(monkeypatch) -> None:
    """A rejected candidate's query must not evict the kept path's: SCvx asks for the
    candidate's violation, then for the rows around the path it keeps."""
    zones = KeepOutZones(scenario(model="footprint", vehicle=TPCAP_CAR), 0.02, 3)
    rng = np.random.default_rng(5)
    kept, candidate, other = (random_poses(rng, 20) for _ in range(3))
    computed = []
    real = zones._separation
    monkeypatch.setattr(zones, "_separation", lambda X, X2=None: computed.append(1) or real(X, X2))
    first = zones.separation(kept[:-1], kept[1:])
    zones.separation(candidate[:-1], candidate[1:])
    again = zones.separation(kept[:-1], kept[1:])
    assert len(computed) == 2 and all(a is b for a, b in zip(first, again, strict=True))
    zones.separation(other)  # a third query evicts the oldest (the kept path)
    zones.separation(kept[:-1], kept[1:])
    assert len(computed) == 4
    fresh = real(kept[:-1], kept[1:])
    assert all(np.array_equal(a, b) for a, b in zip(first, fresh, strict=True))
