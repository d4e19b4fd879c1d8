"""Plans within a real car's acceleration and steering-rate limits: the model choice,
the lifting of kinematic warm starts, the between-node steering rows and the limit
report of every plan."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from park_env.geometry import CollisionChecker
from park_env.scenes import make_scene
from park_env.vehicle import HIGHWAY_CAR, PAPER_CAR, TPCAP_CAR
from planner import Planner, PlannerSettings
from planner.discretisation import Layout
from planner.lifting import lift_guess
from planner.limits import check_limits
from planner.model import KinematicCar, RateLimitedCar, car_model, integrate_foh
from planner.warm_start import Guess, reeds_shepp_guesses


@pytest.fixture(scope="module")
def planner() -> Planner:
    return Planner()


@pytest.fixture(scope="module")
def plans(planner: Planner) -> dict[str, object]:
    return {name: planner.plan(make_scene(name)) for name in ("bay", "parallel")}


# ---------------------------------------------------------------------------- the choice
def test_auto_is_rate_limited_exactly_when_the_vehicle_has_a_steering_rate_limit() -> None:
    assert isinstance(car_model("auto", TPCAP_CAR), RateLimitedCar)
    assert isinstance(car_model("auto", PAPER_CAR), KinematicCar)
    assert isinstance(car_model("auto", HIGHWAY_CAR), KinematicCar)
    # the paper's trigger is the paper's model
    assert isinstance(car_model("auto", TPCAP_CAR, "paper_trigger"), KinematicCar)
    assert isinstance(car_model("kinematic", TPCAP_CAR), KinematicCar)
    assert car_model("rate_limited", PAPER_CAR).wheelbase == PAPER_CAR.wheelbase


def test_a_model_name_that_does_not_exist_is_refused() -> None:
    with pytest.raises(ValueError, match="model must be one of"):
        PlannerSettings(model="bicycle")
    with pytest.raises(ValueError, match="model must be one of"):
        car_model("bicycle", TPCAP_CAR)


def test_the_scenes_choose_their_model(planner: Planner, plans) -> None:
    assert plans["bay"].model == plans["parallel"].model == "rate_limited"
    assert planner.plan(make_scene("paper_reverse")).model == "kinematic"


# ---------------------------------------------------------------------------- lifting
def _kinematic_guess() -> Guess:
    start, goal = np.array([0.0, 0.0, 0.0]), np.array([6.0, 4.0, 1.0])
    return next(reeds_shepp_guesses(Layout.uniform(3, 16), start, goal,
                                    TPCAP_CAR.min_turning_radius, TPCAP_CAR.max_speed,
                                    alternatives=0))


def test_a_lifted_guess_keeps_the_limits_and_starts_standing_with_straight_wheels() -> None:
    kinematic = _kinematic_guess()
    guess = lift_guess(kinematic, TPCAP_CAR)
    S, K = len(guess.directions), len(guess.X) // len(guess.directions)
    assert guess.X.shape == (len(kinematic.X), 5) and guess.U.shape == (len(kinematic.X), 2)
    assert guess.directions == kinematic.directions
    v, steer, a, omega = guess.X[:, 3], guess.X[:, 4], guess.U[:, 0], guess.U[:, 1]
    assert v[0] == 0.0 and steer[0] == 0.0 and abs(v[-1]) < 1e-9
    assert np.abs(v).max() <= TPCAP_CAR.max_speed
    assert np.abs(steer).max() <= TPCAP_CAR.max_steer + 1e-9
    assert np.abs(a).max() <= TPCAP_CAR.max_acceleration + 1e-9
    assert np.abs(omega).max() <= TPCAP_CAR.max_steer_rate + 1e-9
    # each section in its gear, at rest where it ends; joins are one state
    gear = np.repeat(np.array(guess.directions), K)
    assert np.all(v * gear >= -1e-9)
    for s in range(S - 1):
        np.testing.assert_allclose(guess.X[s * K + K - 1], guess.X[(s + 1) * K], atol=1e-9)
    # the same path: start, goal and the kinematic nodes' poses
    np.testing.assert_allclose(guess.X[0, :3], kinematic.X[0], atol=1e-12)
    np.testing.assert_allclose(guess.X[-1, :3], kinematic.X[-1], atol=1e-9)
    # speed and steering are the first-order-hold integrals of their rates
    dt = np.repeat(guess.sigma / (K - 1), K - 1)
    starts = Layout.uniform(S, K).interval_start
    np.testing.assert_allclose(guess.X[starts + 1, 3:] - guess.X[starts, 3:],
                               dt[:, None] * (guess.U[starts] + guess.U[starts + 1]) / 2,
                               atol=1e-9)


def test_lifting_stretches_time_for_the_steering() -> None:
    """Turning the wheels from straight to the path's first angle takes time at a
    standstill: the first section lasts at least that long."""
    kinematic = _kinematic_guess()
    guess = lift_guess(kinematic, TPCAP_CAR)
    first = abs(math.atan(kinematic.U[0, 1] * TPCAP_CAR.wheelbase))
    assert guess.sigma[0] >= first / TPCAP_CAR.max_steer_rate
    assert guess.sigma.sum() > kinematic.sigma.sum()
    # an unlimited steering rate costs no standing time
    free = lift_guess(kinematic, replace(TPCAP_CAR, max_steer_rate=None))
    assert free.sigma.sum() < guess.sigma.sum()


def test_lifting_refuses_what_is_not_a_kinematic_guess() -> None:
    lifted = lift_guess(_kinematic_guess(), TPCAP_CAR)
    with pytest.raises(ValueError, match="kinematic guess"):
        lift_guess(lifted, TPCAP_CAR)


# ---------------------------------------------------------------------------- rollout
def test_the_rate_limited_closed_form_rollout_matches_rk4() -> None:
    rng = np.random.default_rng(1)
    layout = Layout.uniform(2, 6)
    U = np.column_stack([rng.uniform(-1, 1, 12), rng.uniform(-0.5, 0.5, 12)])
    sigma = np.array([3.0, 2.0])
    car = RateLimitedCar(TPCAP_CAR.wheelbase)
    start = np.array([1.0, 2.0, 0.3, 0.5, 0.1])
    exact = car.rollout(layout, start, U, sigma, 0.05)
    reference = integrate_foh(car, layout, start, U, sigma, 0.001, 5.0)
    np.testing.assert_allclose(exact.states[-1], reference.states[-1], atol=1e-7)
    assert exact.t[-1] == pytest.approx(sigma.sum())


# ---------------------------------------------------------------------------- plans
@pytest.mark.parametrize("name", ["bay", "parallel"])
def test_bay_and_kerb_plans_keep_the_tpcap_cars_limits(plans, name) -> None:
    plan = plans[name]
    scene = make_scene(name)
    assert scene.vehicle == TPCAP_CAR
    assert plan.status == "converged", plan.reason
    assert plan.collision_free
    assert not CollisionChecker(scene).collides(plan.trajectory.poses).any()
    assert plan.goal_error_m <= 0.01
    assert plan.limits is not None and plan.limits.ok, plan.limits
    traj = plan.trajectory
    # an independent check of the dense trajectory, and steering straight at the start
    assert check_limits(traj.t, traj.v, traj.steer, TPCAP_CAR).ok
    assert traj.steer[0] == 0.0 and traj.v[0] == 0.0
    assert plan.X.shape[1] == 5 and plan.U.shape[1] == 2
    # the steering is the model's state, and the curvature it gives
    np.testing.assert_allclose(traj.curvature, np.tan(traj.steer) / TPCAP_CAR.wheelbase)
    # each section in its gear between nodes too
    gear = np.array(plan.directions)[traj.section]
    assert np.all(traj.v * gear >= -1e-3)


@pytest.mark.parametrize("name", ["bay", "parallel"])
def test_a_kinematic_plan_of_the_same_scene_breaks_the_steering_rate_limit(planner,
                                                                           name) -> None:
    plan = planner.plan(make_scene(name), PlannerSettings(model="kinematic"))
    assert plan.converged and plan.model == "kinematic"
    traj = plan.trajectory
    report = check_limits(traj.t, traj.v, traj.steer, TPCAP_CAR)
    assert "max_steer_rate" in report.violations
    assert report.max_steer_rate > 2 * TPCAP_CAR.max_steer_rate
    # the plan says so itself; the kinematic car keeps no rate limit, so it is converged
    assert plan.limits == report


def test_the_plan_json_holds_the_limit_report(plans) -> None:
    plan = plans["bay"]
    text = json.dumps(plan.to_dict(), allow_nan=False)  # valid JSON, no Infinity
    data = json.loads(text)
    assert data["model"] == "rate_limited"
    assert data["limits"] == plan.limits.to_dict()
    assert data["limits"]["ok"] is True and data["limits"]["violations"] == []
    assert len(data["nodes"]["x"][0]) == 5


def test_an_infinite_steering_rate_is_null_in_json(planner) -> None:
    plan = planner.plan(make_scene("bay"), PlannerSettings(model="kinematic"))
    data = json.loads(json.dumps(plan.to_dict(), allow_nan=False))
    if plan.limits.max_steer_rate == math.inf:
        assert data["limits"]["max_steer_rate"] is None
    assert "max_steer_rate" in data["limits"]["violations"]


def test_rate_limited_plans_are_deterministic(plans) -> None:
    again = Planner().plan(make_scene("parallel"))
    first = plans["parallel"]
    assert again.status == first.status
    for field in ("X", "U", "sigma"):
        assert np.array_equal(getattr(again, field), getattr(first, field))
    assert np.array_equal(again.trajectory.steer, first.trajectory.steer)


@pytest.mark.slow
def test_the_cvxpy_backend_plans_the_same_rate_limited_car() -> None:
    # the cvxpy statement keeps every row, so it is held against the direct assembly of
    # every row: leaving out rows that cannot bind keeps each subproblem's optimum but
    # not the solver's rounding, and six iterations later the path may differ by ~1 %
    scene = make_scene("parallel")
    direct = Planner(PlannerSettings(prune_rows=False)).plan(scene)
    cvx = Planner(PlannerSettings(backend="cvxpy")).plan(scene)
    assert cvx.status == "converged" and cvx.limits.ok
    assert cvx.path_length_m == pytest.approx(direct.path_length_m, rel=1e-2)


# ---------------------------------------------------------------------------- bound rows
def test_the_between_node_rows_keep_the_dense_steering_and_gear_within_bounds() -> None:
    """Random first-order-hold steering rates and accelerations: whenever a trajectory
    meets the rows at its nodes, its dense steering stays within full lock and its speed
    in its gear; some that do not meet them overshoot (the rows are needed)."""
    from planner.subproblem import SubproblemSetup

    model = RateLimitedCar(TPCAP_CAR.wheelbase)
    layout = Layout.uniform(1, 6)
    setup = SubproblemSetup.for_guess(model, layout, TPCAP_CAR, (-20, -20, 20, 20),
                                      np.zeros(3), np.zeros(3), (1,), 5.0, 60.0,
                                      PlannerSettings().weights)
    rng = np.random.default_rng(3)
    a, b = layout.interval_start, layout.interval_end
    held = overshot = 0
    for _ in range(400):
        sigma = np.array([rng.uniform(1.0, 8.0)])
        U = np.column_stack([rng.uniform(-1, 1, 6), rng.uniform(-0.5, 0.5, 6)])
        start = np.array([0.0, 0.0, 0.0, rng.uniform(0.0, 1.0), rng.uniform(-0.7, 0.7)])
        dense = model.rollout(layout, start, U, sigma, 0.01)
        nodes = np.searchsorted(dense.t, np.linspace(0, sigma[0], 6) - 1e-9)
        X = dense.states[nodes]
        if np.any(np.abs(X[:, 4]) > TPCAP_CAR.max_steer) or np.any(X[:, 3] < 0):
            continue  # the node bounds themselves are broken
        rows = setup.bound_rows(sigma)
        node = np.where(rows.at_end[None, :], b[:, None], a[:, None])
        value = (rows.gx * X[node, rows.state[None, :]] + rows.ga * U[a][:, rows.control]
                 + rows.gb * U[b][:, rows.control])
        outside = (np.abs(dense.states[:, 4]).max() > TPCAP_CAR.max_steer + 1e-9
                   or dense.states[:, 3].min() < -1e-9)
        if np.all(value >= rows.e - 1e-12):
            held += 1
            assert not outside
        else:
            overshot += outside
    assert held > 50 and overshot >= 5


# ---------------------------------------------------------------------------- polish
@pytest.mark.parametrize("name", ["bay", "parallel"])
def test_a_polished_plan_is_a_shorter_verified_plan_on_finer_nodes(planner, plans,
                                                                     name) -> None:
    """``polish=1.5`` solves the converged plan again on 1.5 times the nodes and keeps
    the shorter converged plan (bay 13.05 -> 12.98 m, parallel 7.36 -> 7.13 m)."""
    plain = plans[name]
    polished = planner.plan(make_scene(name), PlannerSettings(polish=1.5))
    assert polished.status == "converged", polished.reason
    assert polished.collision_free and polished.limits.ok
    assert polished.goal_error_m <= 0.01
    assert polished.path_length_m < plain.path_length_m
    assert polished.section_nodes == tuple(math.ceil(1.5 * k) for k in plain.section_nodes)
    assert polished.attempts == plain.attempts + 1
    assert len(polished.iterations) > len(plain.iterations)
    assert polished.total_iterations > plain.total_iterations >= len(plain.iterations)
    assert polished.timings.total_s >= polished.timings.solve_s > 0


def test_no_polish_beyond_its_node_cap(planner, plans) -> None:
    plain = plans["bay"]
    capped = planner.plan(make_scene("bay"), PlannerSettings(polish=1.5, polish_max_nodes=60))
    assert capped.section_nodes == plain.section_nodes
    assert capped.path_length_m == plain.path_length_m and capped.attempts == plain.attempts


@pytest.mark.parametrize("polish", [0.5, 5.0, math.nan, -1.0])
def test_a_polish_factor_outside_1_to_4_is_refused(polish) -> None:
    with pytest.raises(ValueError, match="polish"):
        PlannerSettings(polish=polish)
