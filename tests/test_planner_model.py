"""The car model seam: a second model (speed and steering as states, rate-limited) runs
through the same discretisation, subproblem backends and SCvx loop as the paper's car."""

from __future__ import annotations

import time

import numpy as np
import pytest

from park_env.vehicle import TPCAP_CAR
from planner.backend import SubproblemSolver
from planner.discretisation import Layout, discretise
from planner.lifting import lift_guess
from planner.model import KinematicCar, RateLimitedCar, integrate_foh
from planner.scvx import evaluate, run_scvx
from planner.settings import PlannerSettings
from planner.warm_start import reeds_shepp_guesses


def reeds_shepp_guess(*args, **kwargs):
    """The first Reeds-Shepp warm start, or None."""
    return next(reeds_shepp_guesses(*args, alternatives=0, **kwargs), None)

CAR = TPCAP_CAR  # 2.5 m/s, 1 m/s^2, 0.7 rad, 0.5 rad/s


@pytest.mark.parametrize("model", [KinematicCar(), RateLimitedCar(CAR.wheelbase)],
                         ids=["kinematic", "rate_limited"])
def test_jacobians_match_finite_differences(model) -> None:
    rng = np.random.default_rng(0)
    x = rng.uniform(-0.6, 0.6, (5, model.n_x))
    u = rng.uniform(-0.5, 0.5, (5, model.n_u))
    sigma = rng.uniform(1, 3, 5)
    A, B, S = model.jacobians(x, u, sigma)
    eps = 1e-6

    def dilated(x, u, s):  # F = sigma * f
        return s[:, None] * model.dynamics(x, u)

    for j in range(model.n_x):
        dx = np.zeros_like(x)
        dx[:, j] = eps
        central = (dilated(x + dx, u, sigma) - dilated(x - dx, u, sigma)) / (2 * eps)
        np.testing.assert_allclose(A[:, :, j], central, atol=1e-6)
    for j in range(model.n_u):
        du = np.zeros_like(u)
        du[:, j] = eps
        central = (dilated(x, u + du, sigma) - dilated(x, u - du, sigma)) / (2 * eps)
        np.testing.assert_allclose(B[:, :, j], central, atol=1e-6)
    np.testing.assert_allclose(S, model.dynamics(x, u), atol=1e-12)


def test_the_general_rollout_matches_the_kinematic_closed_form() -> None:
    rng = np.random.default_rng(1)
    layout = Layout.uniform(2, 6)
    U = np.column_stack([rng.uniform(0, 1, 12), rng.uniform(-0.5, 0.5, 12)])
    sigma = np.array([3.0, 2.0])
    car = KinematicCar()
    exact = car.rollout(layout, np.zeros(3), U, sigma, 0.01).states[-1]
    general = integrate_foh(car, layout, np.zeros(3), U, sigma, 0.01, 1.0).states[-1]
    np.testing.assert_allclose(general, exact, atol=1e-8)


def rate_limited_guess():
    """A free query for the TPCAP car (start, goal) and its kinematic Reeds-Shepp guess,
    lifted to the rate-limited car's states (speed, steering) and controls (their rates)."""
    start, goal = np.array([0.0, 0.0, 0.0]), np.array([6.0, 4.0, 1.0])
    guess = lift_guess(reeds_shepp_guess(Layout.uniform(3, 16), start, goal, CAR.min_turning_radius,
                                         CAR.max_speed), CAR)
    return start, goal, guess


def rate_limited_problem():
    """The set-up of :func:`rate_limited_guess` for the rate-limited car, and the guess
    clipped."""
    from planner.subproblem import SubproblemSetup

    start, _, guess = rate_limited_guess()
    layout = Layout.uniform(len(guess.directions), 16)
    model = RateLimitedCar(CAR.wheelbase)
    settings = PlannerSettings(max_iterations=60)
    setup = SubproblemSetup.for_guess(model, layout, CAR, (-5, -5, 12, 12), start, guess.goal,
                                      guess.directions, float(np.mean(guess.sigma)), 60.0,
                                      settings.weights)
    X, U = setup.clip(guess.X, guess.U, guess.sigma)
    return setup, settings, X, U, guess.sigma


def test_a_rate_limited_car_plans_within_its_limits() -> None:
    setup, settings, X, U, sigma = rate_limited_problem()
    result = run_scvx(setup, SubproblemSolver(), [], X, U, sigma, settings,
                      time.perf_counter() + 60)
    assert result.status == "converged", result.reason
    # first-order hold: limits met at the nodes hold all along
    assert np.abs(result.U[:, 0]).max() <= CAR.max_acceleration + 1e-6
    assert np.abs(result.U[:, 1]).max() <= CAR.max_steer_rate + 1e-6
    assert np.abs(result.X[:, 4]).max() <= CAR.max_steer + 1e-6
    assert np.abs(result.X[:, 3]).max() <= CAR.max_speed + 1e-6
    assert abs(result.X[0, 3]) < 1e-6 and abs(result.X[-1, 3]) < 1e-6  # at rest at both ends
    dense = setup.model.rollout(setup.layout, result.X[0], result.U, result.sigma, 0.05)
    np.testing.assert_allclose(dense.states[-1, :3], setup.goal, atol=settings.end_tolerance_m)


def test_both_backends_agree_on_a_five_state_subproblem() -> None:
    from planner.constraints.rows import stack_rows

    setup, settings, X, U, sigma = rate_limited_problem()
    ev = evaluate(setup, [], X, U, sigma)
    assert ev.disc.A.shape[1:] == (5, 5)
    rows = stack_rows([], len(setup.point_a))
    sub = setup.linearised(X, U, sigma, ev.disc, rows, 0.5)
    from planner.conic import assemble
    from planner.solvers import solve_cone
    from planner.subproblem_cvxpy import CvxpySubproblem

    tight = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}
    direct = solve_cone(assemble(sub)[0], "clarabel", tight)
    reference = CvxpySubproblem(sub).solve(sub, "clarabel", tight)
    assert direct.usable and not isinstance(reference, str)
    assert direct.cost == pytest.approx(reference.cost, rel=1e-7)
    assert discretise(setup.model, setup.layout, X, U, sigma).defects.shape == (
        setup.layout.intervals, 5)


def between_node_slack(setup, X: np.ndarray, U: np.ndarray, sigma: np.ndarray) -> float:
    """The smallest slack of the guess in the rows between nodes (negative: broken)."""
    rows = setup.bound_rows(sigma)
    a, b = setup.layout.interval_start, setup.layout.interval_end
    node = np.where(rows.at_end[None, :], b[:, None], a[:, None])
    value = (rows.gx * X[node, rows.state[None, :]] + rows.ga * U[a][:, rows.control]
             + rows.gb * U[b][:, rows.control] - rows.e)
    return float(value.min())


def test_bounded_changes_meets_every_bound_when_exact() -> None:
    from planner.subproblem import bounded_changes

    rng = np.random.default_rng(3)
    a = np.concatenate([np.arange(0, 9), np.arange(10, 19)])  # two sections of 10 nodes
    b = a + 1
    for _ in range(200):
        u = rng.normal(size=20)
        allowed = rng.uniform(0.0, 0.5, len(a)) * (rng.uniform(size=len(a)) > 0.3)
        rough = bounded_changes(u, a, b, allowed)
        exact = bounded_changes(u, a, b, allowed, exact=True)
        assert np.all(np.abs(exact[a] - exact[b]) <= allowed + 1e-12)
        # a change within its bound is left alone, the input is not written to
        assert not np.shares_memory(exact, u)
        ok = np.abs(u[a] - u[b]) <= allowed
        if ok.all():
            assert np.array_equal(rough, u) and np.array_equal(exact, u)


def test_an_exact_clip_puts_the_guess_inside_the_rows_between_nodes() -> None:
    setup, _, _, _, sigma = rate_limited_problem()
    _, _, guess = rate_limited_guess()
    X, U = setup.clip(guess.X.copy(), guess.U.copy(), sigma)
    assert between_node_slack(setup, X, U, sigma) < -1e-3  # two sweeps leave some
    X, U = setup.clip(guess.X.copy(), guess.U.copy(), sigma, exact=True)
    assert between_node_slack(setup, X, U, sigma) >= -1e-9


def test_a_first_subproblem_without_answer_is_solved_again_from_an_exact_clip() -> None:
    """Kerb-side gap seed 9: the searched route, clipped by two sweeps, left the first
    subproblem infeasible and the plan fell back on a Reeds-Shepp detour; clipped
    exactly, the searched route converges in the first attempt."""
    from park_env.scenes import make_scene
    from planner.planner import Planner

    plan = Planner(PlannerSettings()).plan(make_scene("parallel", 9))
    assert plan.converged and plan.collision_free, plan.reason
    assert plan.attempts == 1 and plan.init == "search"


def test_a_stalled_single_gear_attempt_gives_way_to_the_next_warm_start(caplog) -> None:
    """Kerb-side gap seed 147: the clear Reeds-Shepp word in one gear (reverse only) has
    no rate-limited plan in the gap; its attempt stalls infeasible and ends there, and the
    next gear pattern converges. Solved with every row that can bind (no lazy rows), the
    attempt ends on the stall test; with lazy rows its slightly different steps end it
    on the trust region's collapse after as many iterations, and the same next pattern
    converges."""
    import logging

    from park_env.scenes import make_scene
    from planner.planner import Planner

    for lazy_rows, ending in ((False, "stalled"), (True, "")):
        caplog.clear()
        with caplog.at_level(logging.INFO, logger="planner.planner"):
            plan = Planner(PlannerSettings(lazy_rows=lazy_rows)).plan(make_scene("parallel",
                                                                              147))
        attempts = [r.getMessage() for r in caplog.records
                    if r.getMessage().startswith("attempt")]
        assert "directions (-1, -1, -1)" in attempts[0] and "local_minimum" in attempts[0]
        assert ending in attempts[0]
        assert plan.converged and plan.collision_free and plan.attempts == 2, plan.reason
