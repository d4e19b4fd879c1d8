"""The global front end (planner.search): distance field, fast collision test, Hybrid A*."""

import math

import numpy as np
import pytest

from park_env.geometry import CollisionChecker
from park_env.kinematics import arc_step
from park_env.scenario import Scenario
from park_env.scenes import make_scene
from park_env.vehicle import TPCAP_CAR
from planner import Planner
from planner.search import FastCollisionChecker, HybridAStar, SearchSettings, search_route
from planner.search.field import DistanceField


def box(x0, y0, x1, y1):
    return ((x0, y0), (x1, y0), (x1, y1), (x0, y1))


def wall_scene() -> Scenario:
    """A wall across the middle with one car-wide opening near the top: the straight
    line and every short Reeds-Shepp word are blocked."""
    return Scenario(start=(-8.0, -6.0, 0.0), goal=(8.0, -6.0, 0.0), vehicle=TPCAP_CAR,
                    obstacles=(box(-1.0, -10.0, 1.0, 3.0),), bounds=(-14.0, -10.0, 14.0, 10.0),
                    collision_model="footprint", name="wall").validate()


def narrow_door_scene() -> Scenario:
    """The goal is in a room behind a 1.5 m door: a point gets there, the car's body
    (1.94 m wide) cannot."""
    return Scenario(start=(-6.0, 0.0, 0.0), goal=(6.0, 0.0, 0.0), vehicle=TPCAP_CAR,
                    obstacles=(box(0.0, 0.75, 1.0, 6.0), box(0.0, -6.0, 1.0, -0.75)),
                    bounds=(-10.0, -6.0, 12.0, 6.0), collision_model="footprint",
                    name="door").validate()


@pytest.mark.parametrize("scene", [wall_scene(), make_scene("bay", 3), make_scene("parallel", 7),
                                   make_scene("paper_reverse")], ids=lambda s: s.name)
def test_fast_checker_agrees_with_the_exact_one(scene: Scenario) -> None:
    rng = np.random.default_rng(0)
    b = scene.bounds or (-10.0, -10.0, 10.0, 10.0)
    poses = np.column_stack([rng.uniform(b[0], b[2], 5000), rng.uniform(b[1], b[3], 5000),
                             rng.uniform(-4.0, 4.0, 5000)])
    fast = FastCollisionChecker(scene)
    assert "field" not in vars(fast)  # built on first use: a plan without search skips it
    exact = CollisionChecker(scene).collides(poses)
    np.testing.assert_array_equal(fast.collides(poses), exact)
    assert "field" in vars(fast)
    assert 0 < exact.mean() < 1
    assert fast.exact_checks < 0.5 * len(poses)  # the field decides most poses
    # with the disc bounds looked up once (as the search does), per pose in any shape
    grid = poses.reshape(50, 100, 3)
    low, high = fast.disc_bounds(grid)
    np.testing.assert_array_equal(fast.collides(grid, (low, high)), exact.reshape(50, 100))
    np.testing.assert_array_equal(fast.room(grid, low), fast.room(grid))


@pytest.mark.parametrize("scene", [wall_scene(), make_scene("bay", 3), make_scene("lot", 2)],
                         ids=lambda s: s.name)
def test_path_and_first_collision_tests_agree_with_the_pose_test(scene: Scenario) -> None:
    """``paths_collide`` and ``first_collision`` skip exact tests the field makes needless;
    their answers are those of the pose-by-pose test."""
    rng = np.random.default_rng(2)
    b = scene.bounds
    starts = np.column_stack([rng.uniform(b[0], b[2], 60), rng.uniform(b[1], b[3], 60),
                              rng.uniform(-4.0, 4.0, 60)])
    s = np.linspace(0.0, 6.0, 40)
    paths = np.stack([arc_step(np.broadcast_to(p, (len(s), 3)), s, k, 1.0)
                      for p, k in zip(starts, rng.uniform(-0.2, 0.2, 60), strict=True)])
    fast = FastCollisionChecker(scene)
    each = fast.collides(paths)  # (60, 40)
    assert 0 < each.any(axis=1).mean() < 1
    np.testing.assert_array_equal(fast.paths_collide(paths), each.any(axis=1))
    np.testing.assert_array_equal(fast.paths_collide(paths.reshape(6, 10, 40, 3)),
                                  each.any(axis=1).reshape(6, 10))
    for path, hits in zip(paths, each, strict=True):
        first = fast.first_collision(path, chunk=3)
        assert first == (int(np.argmax(hits)) if hits.any() else None)


def test_distance_field_bounds_the_true_distance() -> None:
    scene = wall_scene()
    field = DistanceField.of(scene, 0.1)
    rng = np.random.default_rng(1)
    points = np.column_stack([rng.uniform(-14, 14, 2000), rng.uniform(-10, 10, 2000)])
    import shapely

    walls = shapely.union_all([shapely.Polygon(p) for p in scene.obstacles]
                              + [shapely.box(*scene.bounds).exterior])
    true = shapely.distance(walls, shapely.points(points))
    inside = shapely.contains_xy(shapely.Polygon(scene.obstacles[0]), points[:, 0], points[:, 1])
    true[inside] = 0.0
    low, high = field.distance_bounds(points)
    assert np.all(low <= true + 1e-9) and np.all(high >= true - 1e-9)


def test_search_finds_a_clear_route_through_the_opening() -> None:
    scene = wall_scene()
    result = search_route(scene)
    assert result.status == "found", result.reason
    route = result.route
    assert not CollisionChecker(scene).collides(route.poses).any()
    np.testing.assert_allclose(route.poses[0], scene.start, atol=1e-9)
    np.testing.assert_allclose(route.poses[-1, :2], scene.goal[:2], atol=1e-6)
    assert math.isclose(math.remainder(route.poses[-1, 2] - scene.goal[2], 2 * math.pi), 0.0,
                        abs_tol=1e-6)
    assert route.poses[:, 1].max() > 3.0  # it went round the wall's end
    assert route.length == pytest.approx(sum(length for _, length in route.groups))


def test_search_is_deterministic() -> None:
    scene = wall_scene()
    a, b = search_route(scene), search_route(scene)
    assert a.expansions == b.expansions
    np.testing.assert_array_equal(a.route.poses, b.route.poses)


def test_search_reports_a_blocked_start() -> None:
    scene = wall_scene()
    result = HybridAStar(scene).search(start=np.array([0.0, 0.0, 0.0]))
    assert result.status == "start_blocked" and result.route is None


def test_search_exhausts_when_the_body_cannot_fit_and_the_planner_says_infeasible() -> None:
    scene = narrow_door_scene()
    coarse = SearchSettings(xy_resolution_m=1.0, heading_bins=36, step_m=1.2)
    result = search_route(scene, coarse, levels=1)
    assert result.status == "exhausted", result.reason
    plan = Planner().plan(scene, Planner().settings.with_(search=coarse, search_levels=1))
    assert plan.status == "infeasible" and "global search" in plan.reason


def test_expansion_limit_is_a_count_not_a_clock() -> None:
    scene = wall_scene()
    result = search_route(scene, SearchSettings(max_expansions=3), levels=1)
    assert result.status == "expansion_limit"
    assert result.expansions == 2 * 3  # searched from each end


def test_a_plan_that_fails_after_a_search_without_a_route_says_so() -> None:
    settings = Planner().settings.with_(search=SearchSettings(max_expansions=3),
                                        search_levels=1)
    plan = Planner().plan(wall_scene(), settings)
    assert not plan.converged and plan.status != "infeasible"  # nothing is proven
    assert "the global search found no route (no route within 3 expansions)" in plan.reason
    # after a search without a route the straight lines (which ignore the wall) are not
    # tried, unless asked for
    assert plan.init == "rs"
    fallback = Planner().plan(wall_scene(), settings.with_(linear_fallback=True))
    assert fallback.attempts > plan.attempts and fallback.init == "linear"


def test_straight_lines_follow_a_route_that_fails(monkeypatch) -> None:
    """When SCvx fails from the searched route (here: made to), the straight lines are
    still tried, because the search found a route; on bay 35 one converges."""
    from dataclasses import replace

    original = Planner._solve_with_repairs

    def routes_fail(self, model, scenario, settings, guess, init, *rest):
        plan, *more = original(self, model, scenario, settings, guess, init, *rest)
        if init == "search":
            plan = replace(plan, status="local_minimum", reason="made to fail")
        return (plan, *more)

    assert Planner().plan(make_scene("bay", 35)).init == "search"
    monkeypatch.setattr(Planner, "_solve_with_repairs", routes_fail)
    plan = Planner().plan(make_scene("bay", 35))
    assert plan.converged and plan.init == "linear", plan.reason


def test_a_lot_is_planned_for_the_whole_car_within_the_rate_limits() -> None:
    """A far start at any heading in a lot: the searched route, refined by SCvx with the
    rate-limited car (the TPCAP car has a steering-rate limit)."""
    scene = make_scene("lot", 4)
    plan = Planner().plan(scene)
    assert plan.status == "converged", plan.reason
    assert plan.collision_free and plan.goal_error_m < 0.01
    assert plan.limits is not None and plan.limits.ok, plan.limits
    assert plan.init in ("search", "rs")


@pytest.mark.slow
def test_forty_lots_converge_clean_within_the_limits() -> None:
    failures = []
    for seed in range(40):
        plan = Planner().plan(make_scene("lot", seed))
        if not (plan.converged and plan.collision_free and plan.limits.ok):
            failures.append((seed, plan.status, plan.reason))
    assert not failures


def slot_scene() -> Scenario:
    """The goal between two parked cars, 1 m behind it and 0.8 m ahead: every Reeds-Shepp
    shot that arrives along a longer last segment hits one of them."""
    front = TPCAP_CAR.wheelbase + TPCAP_CAR.front_overhang
    rear = -TPCAP_CAR.rear_overhang
    return Scenario(start=(-2.0, 5.0, 0.0), goal=(0.0, 0.0, 0.0), vehicle=TPCAP_CAR,
                    obstacles=(box(front + 0.8, -1.0, front + 4.8, 1.0),
                               box(rear - 5.0, -1.0, rear - 1.0, 1.0)),
                    bounds=(-12.0, -6.0, 14.0, 10.0), collision_model="footprint",
                    name="slot").validate()


def test_approach_room_is_the_clear_reach_back_from_the_goal() -> None:
    scene = slot_scene()
    room = HybridAStar(scene).approach_room(np.array(scene.goal))
    # arriving forward, the car comes from behind the goal: 1 m free there, 0.8 m ahead
    assert 1.0 - 1e-9 <= room[1, "straight"] <= 1.05 + 1e-9
    assert 0.8 - 1e-9 <= room[-1, "straight"] <= 0.85 + 1e-9
    # an arc swings a corner into a parked car no later than the straight line does
    assert all(0.0 < value <= room[d, "straight"] for (d, _), value in room.items())


def test_the_approach_check_only_skips_shots_that_collide() -> None:
    """A shot held against the approach room gives the same answer as one without it."""
    scene = slot_scene()
    search = HybridAStar(scene)
    goal = np.array(scene.goal)
    room = search.approach_room(goal)
    unbounded = dict.fromkeys(room, math.inf)
    rng = np.random.default_rng(3)
    poses = np.column_stack([rng.uniform(-6, 10, 300), rng.uniform(1.5, 6, 300),
                             rng.uniform(-math.pi, math.pi, 300)])
    poses = poses[~CollisionChecker(scene).collides(poses)]
    found = 0
    for pose in poses:
        with_room, without = search._shot(pose, goal, room), search._shot(pose, goal, unbounded)
        assert (with_room is None) == (without is None)
        if without is not None:
            found += 1
            np.testing.assert_array_equal(with_room.poses, without.poses)
    assert 0 < found < len(poses)


def test_a_finer_lattice_follows_only_a_search_exhausted_both_ways() -> None:
    # out of expansions: the finer lattice (shorter steps) would cover less ground still
    limited = search_route(wall_scene(), SearchSettings(max_expansions=3), levels=2)
    assert limited.status == "expansion_limit" and limited.expansions == 2 * 3
    # exhausted from both ends: the finer lattice is searched too, and exhausted as well
    coarse = SearchSettings(xy_resolution_m=2.0, heading_bins=18, step_m=2.4)
    one = search_route(narrow_door_scene(), coarse, levels=1)
    two = search_route(narrow_door_scene(), coarse, levels=2)
    assert one.status == two.status == "exhausted"
    assert two.expansions > one.expansions


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_searched_route_begins_in_the_gear_asked_for(seed: int) -> None:
    """Bay 0 and 1 are searched out of the bay (from the goal) in reverse, bay 2 forward:
    each gear asked for is the route's first, from whichever end it was found."""
    scene = make_scene("bay", seed)
    free = search_route(scene)
    for gear in (1, -1):
        result = search_route(scene, first_direction=gear)
        assert result.status == "found", result.reason
        assert result.route.groups[0][0] == gear
        assert not CollisionChecker(scene).collides(result.route.poses).any()
        if gear == free.route.groups[0][0]:
            np.testing.assert_array_equal(result.route.poses, free.route.poses)


def test_no_route_in_the_gear_asked_for_is_proven_for_that_gear_only() -> None:
    """Nose to a wall 0.3 m ahead with the goal behind: no route leaves forward."""
    scene = Scenario(start=(0.0, 0.0, 0.0), goal=(-8.0, 0.0, 0.0), vehicle=TPCAP_CAR,
                     obstacles=(box(TPCAP_CAR.front_overhang + TPCAP_CAR.wheelbase + 0.3, -9.0,
                                    9.0, 9.0),),
                     bounds=(-12.0, -9.0, 12.0, 9.0), collision_model="footprint",
                     name="nose_to_wall").validate()
    coarse = SearchSettings(xy_resolution_m=1.0, heading_bins=36, step_m=1.2)
    assert search_route(scene, coarse, levels=1, first_direction=-1).status == "found"
    blocked = search_route(scene, coarse, levels=1, first_direction=1)
    assert blocked.status == "other_gear"  # found from the goal, leaving forward: no proof
    assert blocked.route is None
