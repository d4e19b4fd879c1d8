"""First guesses: Reeds-Shepp routes and warm starts, straight lines, direction patterns."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import rsplan
import shapely

from park_env.kinematics import arc_step, wrap_angle
from planner.discretisation import Layout, discretise
from planner.model import KinematicCar
from planner.warm_start import (
    Route,
    clear_reeds_shepp_route,
    direction_candidates,
    linear_guess,
    reeds_shepp_candidates,
    reeds_shepp_guesses,
    reeds_shepp_length,
    reeds_shepp_path,
)


def reeds_shepp_guess(*args, **kwargs):
    """The first Reeds-Shepp warm start, or None."""
    return next(reeds_shepp_guesses(*args, alternatives=0, **kwargs), None)


def random_queries(seed: int, n: int):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        start = np.array([*rng.uniform(-5, 5, 2), rng.uniform(-np.pi, np.pi)])
        goal = np.array([*rng.uniform(-5, 5, 2), rng.uniform(-np.pi, np.pi)])
        yield start, goal, float(rng.uniform(0.8, 5.0))


QUERIES = list(random_queries(0, 25))
PAPER_START, PAPER_GOAL = np.array([-3.0, 4.0, 0.0]), np.array([0.0, 1.0, math.pi / 2])


def merged(directions) -> list[int]:
    """Consecutive equal directions collapsed: the gear pattern."""
    return [d for d, _ in itertools.groupby(directions)]


def same_heading(a: float, b: float, atol: float) -> bool:
    return abs(wrap_angle(a - b)) <= atol


# ---------------------------------------------------------------------------- Route
@pytest.mark.parametrize(("start", "goal", "radius"), QUERIES)
def test_route_from_rs_ends_at_the_goal(start, goal, radius) -> None:
    path = reeds_shepp_path(start, goal, radius)
    route = Route.from_rs(path)
    np.testing.assert_allclose(route.poses[0], start, atol=1e-12)
    end = route.poses[-1]
    np.testing.assert_allclose(end[:2], goal[:2], atol=1e-6)
    assert same_heading(end[2], goal[2], 1e-6)
    # heading continuous (unwrapped), arc length increasing, samples <= step apart
    assert np.all(np.abs(np.diff(route.poses[:, 2])) < 0.1 / radius + 1e-9)
    assert np.all(np.diff(route.s) > 0)
    assert np.all(np.hypot(*np.diff(route.poses[:, :2], axis=0).T) <= 0.1 + 1e-9)
    assert route.length == pytest.approx(path.total_length, abs=1e-9)


@pytest.mark.parametrize(("start", "goal", "radius"), QUERIES[:10])
def test_route_from_rs_follows_rsplans_own_waypoints(start, goal, radius) -> None:
    """The analytic sampling agrees with rsplan's sampling of the same path (so left /
    right in reverse gear are turned the right way)."""
    path = reeds_shepp_path(start, goal, radius)
    route = Route.from_rs(path)
    line = shapely.LineString(route.poses[:, :2])
    pts = shapely.points([(w.x, w.y) for w in path.waypoints()])
    # chords of 0.1 m on an arc of radius R stray from it by at most 0.1^2 / (8 R)
    assert shapely.distance(line, pts).max() < 0.1**2 / (8 * radius) + 1e-9


@pytest.mark.parametrize(("start", "goal", "radius"), QUERIES[:10])
@pytest.mark.parametrize("step", [0.1, 0.5])
def test_route_from_rs_is_each_segment_sampled_on_its_own_arc(start, goal, radius,
                                                              step) -> None:
    """The vectorised sampling gives the numbers of sampling each segment alone:
    ``np.linspace`` along it, one ``arc_step`` from where the segment before ended."""
    for path in reeds_shepp_candidates(start, goal, radius)[:4]:
        pose, poses, s, travelled = np.asarray(path.start_pose, float), [], [0.0], 0.0
        poses.append(pose[None])
        for seg in path.segments:
            length = abs(float(seg.length))
            if length <= 1e-9:
                continue
            kappa = {"left": 1.0, "right": -1.0, "straight": 0.0}[seg.type] / seg.turn_radius
            ds = np.linspace(0.0, length, max(2, math.ceil(length / step) + 1))[1:]
            poses.append(arc_step(np.broadcast_to(pose, (len(ds), 3)),
                                  int(seg.direction) * ds, kappa, 1.0))
            pose = poses[-1][-1]
            s.extend(travelled + ds)
            travelled += length
        route = Route.from_rs(path, step=step)
        assert np.array_equal(route.poses, np.vstack(poses))
        assert np.array_equal(route.s, np.array(s))


@pytest.mark.parametrize(("start", "goal", "radius"), QUERIES)
def test_route_groups_are_the_gear_pattern(start, goal, radius) -> None:
    path = reeds_shepp_path(start, goal, radius)
    route = Route.from_rs(path)
    gears = [int(seg.direction) for seg in path.segments if abs(seg.length) > 1e-9]
    assert [d for d, _ in route.groups] == merged(gears)
    assert len(route.groups) == path.number_of_cusp_points + 1
    # alternating gears; lengths add up to the route's length
    assert all(a[0] != b[0] for a, b in itertools.pairwise(route.groups))
    assert sum(length for _, length in route.groups) == pytest.approx(route.length)
    assert all(length > 0 for _, length in route.groups)


def test_route_groups_of_a_known_manoeuvre() -> None:
    # the paper's reverse parking: forward left, then reverse right-straight-left
    route = Route.from_rs(reeds_shepp_path(PAPER_START, PAPER_GOAL, 1.0))
    assert [d for d, _ in route.groups] == [1, -1]
    forward, reverse = route.groups[0][1], route.groups[1][1]
    assert forward == pytest.approx(math.acos(0.6))  # 0.927 rad of arc at R = 1
    assert reverse == pytest.approx(math.pi / 2 + 2.0 + math.acos(0.6))


def test_route_then_joins_two_routes() -> None:
    via = np.array([2.0, 0.0, 0.0])
    a = Route.from_rs(reeds_shepp_path(np.zeros(3), via, 1.0))
    b = Route.from_rs(reeds_shepp_path(via, np.array([2.0, -3.0, math.pi]), 1.0))
    joined = a.then(b)
    assert joined.length == pytest.approx(a.length + b.length)
    turn = a.poses[-1, 2] - b.poses[0, 2]  # b's heading continued from a's end
    np.testing.assert_allclose(joined.poses[-1], b.poses[-1] + [0.0, 0.0, turn])
    assert merged(d for d, _ in joined.groups) == [d for d, _ in joined.groups]


# ---------------------------------------------------------------------------- RS guess
def check_guess_on_query(start, goal, radius, max_speed=1.0):
    layout = Layout.uniform(3, 12)
    guess = reeds_shepp_guess(layout, start, goal, radius, max_speed, max_sections=5)
    assert guess is not None
    route = Route.from_rs(reeds_shepp_path(start, goal, radius))
    S = len(guess.directions)
    assert 3 <= S <= 5
    assert len(route.groups) <= S
    lay = Layout.uniform(S, 12)
    assert guess.X.shape == (lay.nodes, 3) and guess.U.shape == (lay.nodes, 2)
    assert guess.sigma.shape == (S,) and np.all(guess.sigma > 0)
    # node 0 = start; last node = goal, heading unwrapped by 2 pi k
    np.testing.assert_allclose(guess.X[0], start, atol=1e-12)
    np.testing.assert_allclose(guess.X[-1, :2], goal[:2], atol=1e-9)
    np.testing.assert_allclose(guess.X[-1], guess.goal, atol=1e-12)
    turns = (guess.goal[2] - goal[2]) / (2 * math.pi)
    assert turns == pytest.approx(round(turns), abs=1e-9)
    # directions: the gear pattern, speeds of that sign, zero at both ends of a section
    assert merged(guess.directions) == [d for d, _ in route.groups]
    V = guess.U[:, 0].reshape(S, 12)
    assert np.all(V * np.array(guess.directions)[:, None] >= 0)
    np.testing.assert_allclose(V[:, [0, -1]], 0.0)
    assert np.all(np.abs(guess.U[:, 0]) <= max_speed + 1e-12)
    assert np.all(np.abs(guess.U[:, 1]) <= 1 / radius + 1e-12)
    # joins are continuous in state
    for s in range(S - 1):
        np.testing.assert_allclose(guess.X[s * 12 + 11], guess.X[s * 12 + 12], atol=1e-12)
    # nearly dynamically feasible: the FOH model carries each node to the next
    defects = discretise(KinematicCar(), lay, guess.X, guess.U, guess.sigma).defects
    assert np.linalg.norm(defects[:, :2], axis=1).sum() <= 0.02 * route.length
    turning = route.length / radius  # an upper bound on the total heading change
    assert np.abs(defects[:, 2]).sum() <= 0.05 * turning + 1e-6
    return guess, route


@pytest.mark.parametrize(("start", "goal", "radius"), QUERIES)
def test_reeds_shepp_guess_random_queries(start, goal, radius) -> None:
    check_guess_on_query(start, goal, radius)


def test_reeds_shepp_guess_on_the_paper_scene_has_one_cusp() -> None:
    guess, _ = check_guess_on_query(PAPER_START, PAPER_GOAL, 1.0)
    assert guess.directions in ((1, -1, -1), (1, 1, -1))


def test_reeds_shepp_guess_unwraps_the_goal_heading() -> None:
    start = np.array([0.0, 0.0, 3.0])
    goal = np.array([4.0, 1.0, -3.0])  # 0.28 rad from the start heading, across +-pi
    guess, _ = check_guess_on_query(start, goal, 1.0)
    # the guess turns by the short way: 2 pi - 6 rad, not -6 rad
    assert abs(guess.X[-1, 2] - start[2]) < math.pi


def test_reeds_shepp_guess_respects_max_sections() -> None:
    # a pure sideways shift needs several gear changes
    start, goal = np.zeros(3), np.array([0.0, 0.6, 0.0])
    route = Route.from_rs(reeds_shepp_path(start, goal, 1.0))
    groups = len(route.groups)
    assert groups >= 3
    layout = Layout.uniform(1, 12)
    # a layout with fewer sections than gear groups grows up to max_sections ...
    guess = reeds_shepp_guess(layout, start, goal, 1.0, 1.0, max_sections=groups)
    assert guess is not None and len(guess.directions) == groups
    # ... and gives up (None) when no word fits
    assert reeds_shepp_guess(layout, start, goal, 1.0, 1.0, max_sections=1) is None


# ---------------------------------------------------------------------------- collisions
COLLISION_START, COLLISION_GOAL = np.zeros(3), np.array([3.0, 2.0, math.pi / 2])


def disc_on_shortest_word():
    """A disc of radius 0.3 m on the middle of the shortest word's path."""
    shortest = Route.from_rs(reeds_shepp_candidates(COLLISION_START, COLLISION_GOAL, 1.0)[0])
    centre = shortest.poses[len(shortest.poses) // 2, :2]

    def collides(poses):
        poses = np.atleast_2d(poses)
        return np.hypot(poses[:, 0] - centre[0], poses[:, 1] - centre[1]) < 0.3

    return collides


def test_collision_aware_choice_picks_the_shortest_clear_word() -> None:
    collides = disc_on_shortest_word()
    candidates = reeds_shepp_candidates(COLLISION_START, COLLISION_GOAL, 1.0)
    routes = [Route.from_rs(p) for p in candidates]
    hits = [bool(collides(r.poses).any()) for r in routes]
    # the premise: the shortest word collides and a longer word with <= 3 gears does not
    assert hits[0]
    clear = [r for r, h in zip(routes, hits, strict=True) if not h and len(r.groups) <= 3]
    assert clear
    expected = clear[0]
    assert expected.length > routes[0].length + 0.5

    layout = Layout.uniform(3, 12)
    blind = reeds_shepp_guess(layout, COLLISION_START, COLLISION_GOAL, 1.0, 1.0)
    aware = reeds_shepp_guess(layout, COLLISION_START, COLLISION_GOAL, 1.0, 1.0,
                              collides=collides)
    assert blind is not None and aware is not None
    assert collides(blind.X).any()  # without the check: straight through the disc
    assert not collides(aware.X).any()
    assert merged(aware.directions) == [d for d, _ in expected.groups]
    # the nodes lie on the expected word's path
    line = shapely.LineString(expected.poses[:, :2])
    assert shapely.distance(line, shapely.points(aware.X[:, :2])).max() < 1e-6


def test_collision_aware_choice_detours_when_every_word_collides() -> None:
    """A block across the straight line between start and goal: every RS word from
    (0, 0, 0) to (6, 0, 0) runs through it, so the guess goes through an intermediate pose.
    """
    start, goal = np.zeros(3), np.array([6.0, 0.0, 0.0])

    def collides(poses):
        poses = np.atleast_2d(poses)
        return (np.abs(poses[:, 0] - 3.0) < 0.5) & (np.abs(poses[:, 1]) < 0.3)

    words = reeds_shepp_candidates(start, goal, 1.0)
    assert all(collides(Route.from_rs(p).poses).any() for p in words)
    guess = reeds_shepp_guess(Layout.uniform(3, 12), start, goal, 1.0, 1.0, collides=collides,
                              max_sections=5)
    assert guess is not None
    assert not collides(guess.X).any()
    np.testing.assert_allclose(guess.X[0], start)
    np.testing.assert_allclose(guess.X[-1], goal, atol=1e-9)


def test_alternatives_follow_the_best_guess_with_other_gear_patterns() -> None:
    """After the first guess (reeds_shepp_guess's), the alternatives are clear routes
    whose direction patterns differ from every guess before them, at most as many as
    asked for, and only computed when asked for."""
    start, goal = np.zeros(3), np.array([6.0, 0.0, 0.0])
    checked = []

    def collides(poses):
        poses = np.atleast_2d(poses)
        checked.append(len(poses))
        return (np.abs(poses[:, 0] - 3.0) < 0.5) & (np.abs(poses[:, 1]) < 0.3)

    args = (Layout.uniform(3, 12), start, goal, 1.0, 1.0, collides)
    guesses = reeds_shepp_guesses(*args, max_sections=5, car_length=1.5, alternatives=2)
    first = next(guesses)
    before = len(checked)
    rest = list(guesses)
    assert len(checked) > before  # the alternatives were searched only now
    expected = reeds_shepp_guess(*args, max_sections=5, car_length=1.5)
    np.testing.assert_array_equal(first.X, expected.X)
    assert 1 <= len(rest) <= 2
    patterns = [g.directions for g in (first, *rest)]
    assert len(set(patterns)) == len(patterns)
    for guess in rest:
        assert not collides(guess.X).any()
        np.testing.assert_allclose(guess.X[0], start)
        np.testing.assert_allclose(guess.X[-1], goal, atol=1e-9)


def test_no_alternatives_without_a_collision_check() -> None:
    guesses = list(reeds_shepp_guesses(Layout.uniform(3, 12), PAPER_START, PAPER_GOAL, 1.0, 1.0))
    assert len(guesses) == 1


# ---------------------------------------------------------------------------- linear guess
@pytest.mark.parametrize("directions", [(1, 1, -1), (-1,), (1, -1, 1, -1)])
def test_linear_guess_is_a_straight_line_with_zero_controls(directions) -> None:
    S, K = len(directions), 8
    layout = Layout.uniform(S, K)
    start, goal = np.array([-3.0, 4.0, 0.0]), np.array([0.0, 1.0, math.pi / 2 + 2 * math.pi])
    guess = linear_guess(layout, start, goal, directions, max_speed=1.0)
    assert guess.directions == directions
    np.testing.assert_array_equal(guess.U, np.zeros((S * K, 2)))
    assert guess.sigma.shape == (S,) and np.all(guess.sigma > 0)
    # heading unwrapped to the nearest copy of the goal heading
    np.testing.assert_allclose(guess.goal, [0.0, 1.0, math.pi / 2])
    np.testing.assert_allclose(guess.X[0], start)
    np.testing.assert_allclose(guess.X[-1], guess.goal)
    # every node on the segment start -> goal (in all three coordinates), in order
    t = (guess.X[:, 0] - start[0]) / (guess.goal[0] - start[0])
    np.testing.assert_allclose(guess.X, start + t[:, None] * (guess.goal - start), atol=1e-12)
    assert np.all(np.diff(t) >= -1e-12)
    # sections meet at the same node, equally spaced in between
    for s in range(S - 1):
        np.testing.assert_allclose(guess.X[s * K + K - 1], guess.X[(s + 1) * K])
        np.testing.assert_allclose(t[(s + 1) * K], (s + 1) / S)


# ---------------------------------------------------------------------------- directions
@pytest.mark.parametrize("sections", [1, 2, 3, 4])
def test_direction_candidates_returns_every_pattern_once(sections: int) -> None:
    patterns = direction_candidates(PAPER_START, PAPER_GOAL, sections)
    assert len(patterns) == 2 ** sections
    assert set(patterns) == set(itertools.product((1, -1), repeat=sections))


def cusps(p) -> int:
    return sum(a != b for a, b in itertools.pairwise(p))


def test_direction_candidates_reverse_parking_first() -> None:
    # paper scene: goal ahead of the start, start in front of the goal pose -> drive
    # forward first, arrive in reverse, one cusp
    patterns = direction_candidates(PAPER_START, PAPER_GOAL, 3)
    first = patterns[0]
    assert first[0] == 1 and first[-1] == -1 and cusps(first) == 1
    # implausible patterns (backing away from the goal, arriving forward) come last
    assert patterns[-1][0] == -1 and patterns[-1][-1] == 1


@pytest.mark.parametrize(("start", "goal", "best"), [
    # straight ahead, goal facing away from the start: all forward
    (np.array([0.0, 0.0, 0.0]), np.array([5.0, 0.0, 0.0]), (1, 1, 1)),
    # goal straight behind, same heading: all reverse
    (np.array([0.0, 0.0, 0.0]), np.array([-5.0, 0.0, 0.0]), (-1, -1, -1)),
])
def test_direction_candidates_no_cusp_when_none_needed(start, goal, best) -> None:
    assert direction_candidates(start, goal, 3)[0] == best


def test_direction_candidates_sorted_by_plausibility() -> None:
    start, goal = PAPER_START, PAPER_GOAL
    patterns = direction_candidates(start, goal, 4)

    def score(p):
        return (p[0] != 1) + (p[-1] != -1) + 0.1 * cusps(p)

    scores = [score(p) for p in patterns]
    assert scores == sorted(scores)


# ---------------------------------------------------------------------------- RS length
@pytest.mark.parametrize(("start", "goal", "radius"), QUERIES)
def test_reeds_shepp_length_is_rsplans_exact_optimum(start, goal, radius) -> None:
    length = reeds_shepp_length(start, goal, radius)
    words = reeds_shepp_candidates(start, goal, radius)
    assert length == pytest.approx(min(p.total_length for p in words), abs=1e-9)
    # never longer than rsplan's default choice (which prefers fewer segments)
    default = rsplan.path(tuple(start), tuple(goal), radius, 0.0, 0.05)
    assert length <= default.total_length + 1e-9
    # and never shorter than the straight-line distance
    assert length >= np.hypot(*(goal[:2] - start[:2])) - 1e-9


def test_reeds_shepp_length_closed_forms() -> None:
    assert reeds_shepp_length(np.zeros(3), np.array([5.0, 0.0, 0.0]), 1.0) == pytest.approx(5.0)
    assert reeds_shepp_length(np.zeros(3), np.array([-2.0, 0.0, 0.0]), 3.0) == pytest.approx(2.0)
    # a half circle to the left: heading change pi needs pi * R of arc at least
    half = reeds_shepp_length(np.zeros(3), np.array([0.0, 4.0, math.pi]), 2.0)
    assert half == pytest.approx(2.0 * math.pi)


def test_exact_optimum_is_sometimes_shorter_than_rsplans_default() -> None:
    """DESIGN.md: rsplan's default length_tolerance returns a longer word on about a
    third of random queries; the exact length must be strictly shorter on some."""
    shorter = 0
    for start, goal, radius in random_queries(1, 40):
        default = rsplan.path(tuple(start), tuple(goal), radius, 0.0, 0.05)
        if reeds_shepp_length(start, goal, radius) < default.total_length - 1e-6:
            shorter += 1
    assert shorter >= 3


@pytest.mark.parametrize(("scene", "seed"), [("paper_reverse", 1), ("bay", 0), ("parallel", 2)])
def test_a_plan_for_a_moving_car_begins_in_its_gear(scene: str, seed: int) -> None:
    """The free plan of each scene begins in reverse; asked to, the planner drives on
    forward first (Reeds-Shepp words, the search's route and straight lines alike)."""
    from park_env.scenes import make_scene
    from planner import Planner, PlannerSettings

    scenario = make_scene(scene, seed=seed)
    planner = Planner()
    free = planner.plan(scenario)
    assert free.converged and free.directions[0] == -1
    for gear in (1, -1):
        plan = planner.plan(scenario, PlannerSettings(first_direction=gear))
        assert plan.converged and plan.collision_free, plan.reason
        assert plan.directions[0] == gear
    again = planner.plan(scenario, PlannerSettings(first_direction=-1))
    assert again.path_length_m == free.path_length_m  # the free plan's gear: the same plan


def test_reeds_shepp_words_can_be_asked_to_begin_in_a_gear() -> None:
    start, goal = np.array([0.0, 0.0, 0.0]), np.array([-3.0, 1.0, 0.3])
    for gear in (1, -1):
        route = clear_reeds_shepp_route(start, goal, 4.0, lambda p: np.zeros(len(p), bool), 3,
                                        first_direction=gear)
        assert route is not None and route.groups[0][0] == gear


def test_first_direction_is_checked() -> None:
    from planner import PlannerSettings

    with pytest.raises(ValueError, match="first_direction must be"):
        PlannerSettings(first_direction=0)
    with pytest.raises(ValueError, match="begin against first_direction"):
        PlannerSettings(sections=3, directions=(1, -1, -1), first_direction=-1)
