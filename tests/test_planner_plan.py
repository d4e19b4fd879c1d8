"""Whole planning calls on the paper's scenes and a realistic bay, and the plan record.

One ``Planner`` is shared by the module (it caches the built convex subproblems), and
each scene is planned once and looked at by several tests.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from park_env.geometry import CollisionChecker
from park_env.kinematics import wrap_angle
from park_env.scenario import Scenario
from park_env.scenes import make_scene
from park_env.vehicle import TPCAP_CAR
from planner import Plan, Planner, PlannerSettings
from planner.discretisation import Layout
from planner.model import car_model
from planner.planner import ENDPOINT_MARGIN_SHARE, _layout_tries, _section_nodes
from planner.warm_start import Guess

SCENES = ("paper_reverse", "paper_parallel", "bay")
TRAJECTORY_KEYS = ("t", "x", "y", "heading", "v", "steer")


@pytest.fixture(scope="module")
def planner() -> Planner:
    return Planner()


@pytest.fixture(scope="module")
def plans(planner: Planner) -> dict[str, Plan]:
    return {name: planner.plan(make_scene(name)) for name in SCENES}


@pytest.fixture(scope="module")
def linear_plan(planner: Planner) -> Plan:
    return planner.plan(make_scene("paper_reverse"), PlannerSettings(init="linear"))


def layout_of(plan: Plan) -> Layout:
    return Layout(plan.section_nodes)


def check_converged_plan(plan: Plan, name: str) -> None:
    scene = make_scene(name)
    assert plan.status == "converged", plan.reason
    assert plan.converged and plan.reason
    traj = plan.trajectory
    assert traj is not None
    poses = traj.poses
    # obstacle-free, by the plan's own flag and by an independent dense check
    assert plan.collision_free
    assert not CollisionChecker(scene).collides(poses).any()
    assert plan.min_clearance_m >= 0
    # starts at the start; the dense re-simulation ends within 1 cm of the goal
    np.testing.assert_allclose(poses[0], scene.start, atol=1e-9)
    end_error = math.hypot(traj.x[-1] - scene.goal[0], traj.y[-1] - scene.goal[1])
    assert end_error <= 0.01
    assert plan.goal_error_m == pytest.approx(end_error)
    assert abs(wrap_angle(traj.heading[-1] - scene.goal[2])) <= 0.01
    # samples at most 0.1 m of travel apart (chord, and travel at the mean speed)
    dt = np.diff(traj.t)
    assert np.all(dt >= 0)
    chord = np.hypot(np.diff(traj.x), np.diff(traj.y))
    assert chord.max() <= 0.1
    travel = 0.5 * (np.abs(traj.v[1:]) + np.abs(traj.v[:-1])) * dt
    assert travel.max() <= 0.1 + 1e-9
    # the car is at rest at both ends (the rate-limited car's speed is a state: its
    # re-simulated end is as close to rest as the end check demands)
    rest = 1e-6 if plan.model == "kinematic" else PlannerSettings().end_tolerance_m
    assert traj.v[0] == pytest.approx(0.0, abs=1e-6) and traj.v[-1] == pytest.approx(0.0, abs=rest)
    # speeds and steering within the vehicle's limits; each section in its own gear
    vehicle = scene.vehicle
    assert np.abs(traj.v).max() <= vehicle.max_speed + 1e-6
    assert np.abs(traj.steer).max() <= vehicle.max_steer + 1e-6
    directions = np.array(plan.directions)[traj.section]
    assert np.all(traj.v * directions >= -max(rest, 1e-6))
    assert plan.path_length_m == pytest.approx(chord.sum())


@pytest.mark.parametrize("name", SCENES)
def test_plan_converges_collision_free_to_the_goal(plans, name) -> None:
    check_converged_plan(plans[name], name)


@pytest.mark.parametrize("name", ["paper_reverse", "bay"])
def test_reverse_parking_has_a_cusp(plans, name) -> None:
    # both goals are reversed into (nose out) from a start facing along the aisle: the
    # car must arrive in reverse, and it can only get its nose past the gap going forward
    plan = plans[name]
    assert plan.cusps >= 1
    assert plan.directions[-1] == -1
    assert 1 in plan.directions


def test_paper_parallel_arrives_in_reverse(plans) -> None:
    plan = plans["paper_parallel"]
    assert plan.directions[-1] == -1
    assert plan.cusps == sum(a != b for a, b in zip(plan.directions, plan.directions[1:],
                                                    strict=False))


def test_bay_is_a_footprint_plan(plans) -> None:
    # the whole car, not only the rear axle, stays clear of the parked cars
    assert make_scene("bay").collision_model == "footprint"
    assert plans["bay"].min_clearance_m > 0


@pytest.mark.parametrize("name", SCENES)
def test_dense_trajectory_is_resimulated_from_the_controls(plans, name) -> None:
    """Integrating the plan's first-order-hold controls with scipy lands where the dense
    trajectory does (it is a simulation, not an interpolation of the nodes)."""
    plan = plans[name]
    layout = layout_of(plan)
    scene = make_scene(name)
    model = car_model(plan.model, scene.vehicle)
    x = np.zeros(model.n_x)  # at rest, wheels straight
    x[:3] = scene.start
    for k, s, n in zip(layout.interval_start, layout.interval_section,
                       layout.intervals_in_section, strict=True):
        u0, u1, sg = plan.U[k], plan.U[k + 1], plan.sigma[s]

        def rhs(tau, x, u0=u0, u1=u1, sg=sg, n=n):
            lam = tau * n
            return sg * model.dynamics(x[None], ((1 - lam) * u0 + lam * u1)[None])[0]

        x = solve_ivp(rhs, (0.0, 1.0 / n), x, rtol=1e-10, atol=1e-10).y[:, -1]
    np.testing.assert_allclose(plan.trajectory.poses[-1], x[:3], atol=1e-3)
    assert plan.trajectory.t[-1] == pytest.approx(plan.sigma.sum())


def test_linear_initialisation_converges(linear_plan) -> None:
    """The paper's initialisation: straight-line states, zero controls."""
    assert linear_plan.init == "linear"
    check_converged_plan(linear_plan, "paper_reverse")
    assert linear_plan.cusps >= 1


def test_tight_kerb_gap_is_entered_on_the_searched_route(planner) -> None:
    """A 1.35-car-length gap: no Reeds-Shepp word is clear; the global search's route,
    with a gear change, gets in at the first attempt."""
    scene = make_scene("parallel", 150)
    assert scene.extras["gap"] / scene.vehicle.length < 1.36
    plan = planner.plan(scene)
    assert plan.status == "converged", plan.reason
    assert plan.collision_free and plan.goal_error_m < 0.01
    assert plan.init == "search" and plan.attempts == 1
    assert len(set(plan.directions)) == 2  # forward and reverse sections


@pytest.mark.parametrize("model", ["kinematic", "rate_limited"])
@pytest.mark.parametrize("gap_m", [0.01, 0.015])
def test_a_start_closer_to_an_obstacle_than_the_margin_is_planned(planner, model,
                                                                   gap_m) -> None:
    """The start 10-15 mm beside a wall, under the default 20 mm margin: the margin
    is cut to half the start's clearance (a margin the fixed start breaks could never be
    met: every attempt ended in a local minimum before), and the plan keeps that much."""
    half = TPCAP_CAR.width / 2
    wall = ((-3.0, -3.0), (3.0, -3.0), (3.0, -half - gap_m), (-3.0, -half - gap_m))
    scenario = Scenario(start=(0.0, 0.0, 0.0), goal=(9.0, 2.0, 0.3), vehicle=TPCAP_CAR,
                        obstacles=(wall,), bounds=(-10.0, -5.0, 16.0, 8.0))
    checker = CollisionChecker(scenario)
    assert checker.clearance(np.array([scenario.start]))[0] == pytest.approx(gap_m)
    plan = planner.plan(scenario, PlannerSettings(model=model))
    assert plan.converged and plan.collision_free, plan.reason
    assert checker.clearance(plan.X[1:, :3]).min() >= ENDPOINT_MARGIN_SHARE * gap_m - 1e-3


def test_ecos_solver(planner) -> None:
    plan = planner.plan(make_scene("paper_reverse"), PlannerSettings(solver="ecos"))
    check_converged_plan(plan, "paper_reverse")


def test_paper_trigger_form_on_the_paper_scene(planner) -> None:
    plan = planner.plan(make_scene("paper_reverse"),
                        PlannerSettings(obstacle_form="paper_trigger"))
    check_converged_plan(plan, "paper_reverse")


# ---------------------------------------------------------------------------- budgets
@pytest.mark.parametrize("max_iterations", [1, 2])
def test_plan_never_exceeds_max_iterations(planner, max_iterations) -> None:
    settings = PlannerSettings(init="linear", max_iterations=max_iterations)
    t0 = time.perf_counter()
    plan = planner.plan(make_scene("paper_reverse"), settings)
    assert time.perf_counter() - t0 < 5.0
    assert 1 <= len(plan.iterations) <= max_iterations
    # the straight-line guess needs more than two iterations (three)
    assert plan.status == "iteration_limit"
    assert str(max_iterations) in plan.reason
    assert not plan.converged


def test_the_safety_net_stops_between_iterations(planner, linear_plan, monkeypatch) -> None:
    """With a clock that advances 10 ms at every reading, a 0.1 s budget fires after a
    few iterations of the straight-line plan (which needs more): deterministic, whatever
    the machine's speed."""
    import types

    import planner.planner as planner_module
    import planner.scvx as scvx_module

    readings = iter(range(10**6))
    clock = types.SimpleNamespace(perf_counter=lambda: 0.01 * next(readings))
    monkeypatch.setattr(planner_module, "time", clock)
    monkeypatch.setattr(scvx_module, "time", clock)
    plan = planner.plan(make_scene("paper_reverse"),
                        PlannerSettings(init="linear", time_budget_s=0.1))
    assert plan.status == "time_limit", plan.reason
    assert "safety net" in plan.reason
    assert 1 <= len(plan.iterations) < len(linear_plan.iterations)


def test_tiny_time_budget(planner) -> None:
    t0 = time.perf_counter()
    plan = planner.plan(make_scene("paper_reverse"), PlannerSettings(time_budget_s=1e-4))
    assert time.perf_counter() - t0 < 0.5
    assert plan.status == "time_limit"
    assert "budget" in plan.reason
    json.dumps(plan.to_dict(), allow_nan=False)


# ---------------------------------------------------------------------------- record
def test_plan_to_dict_is_the_plan_json(plans) -> None:
    plan = plans["paper_reverse"]
    data = json.loads(json.dumps(plan.to_dict(), allow_nan=False))
    assert data["status"] == "converged"
    assert data["iterations"] == len(plan.iterations) >= 1
    assert data["planning_time_s"] == pytest.approx(plan.timings.total_s)
    assert data["planning_time_s"] > 0
    assert data["path_length_m"] == pytest.approx(plan.path_length_m) and data["path_length_m"] > 0
    assert data["cusps"] == plan.cusps >= 1
    traj = data["trajectory"]
    lengths = {key: len(traj[key]) for key in TRAJECTORY_KEYS}
    assert len(set(lengths.values())) == 1 and lengths["t"] > 10, lengths
    assert traj["x"][-1] == pytest.approx(plan.trajectory.x[-1])
    assert all(isinstance(v, float) for key in TRAJECTORY_KEYS for v in traj[key])
    # node arrays and section durations are there too
    assert len(data["nodes"]["sigma"]) == len(plan.directions)
    assert len(data["nodes"]["x"]) == len(plan.X)


def test_plan_timings_add_up(plans) -> None:
    timings = plans["bay"].timings
    assert timings.total_s > 0
    assert 0 <= timings.solve_s <= timings.total_s
    assert 0 <= timings.discretise_s <= timings.total_s
    assert timings.build_s + timings.solve_s + timings.discretise_s <= timings.total_s + 1e-6


def test_iteration_log(plans, linear_plan) -> None:
    for plan in (plans["bay"], linear_plan):
        log = plan.to_dict()["iteration_log"]
        assert len(log) == len(plan.iterations) >= 1
        for entry in log:
            for key in ("merit", "defect", "trust_radius", "ratio", "accepted"):
                assert key in entry
            assert isinstance(entry["accepted"], bool)
            assert entry["trust_radius"] > 0 and entry["defect"] >= 0
            assert math.isfinite(entry["merit"]) and math.isfinite(entry["ratio"])
        assert [e["iteration"] for e in log] == list(range(1, len(log) + 1))
        assert log[-1]["accepted"]  # converged on an accepted step
    # from the straight line the merit falls over the accepted iterations
    accepted = [r.merit for r in linear_plan.iterations if r.accepted]
    assert accepted[-1] < accepted[0]


def test_trust_radius_follows_the_schedule(linear_plan) -> None:
    """Each logged radius is the previous one updated by the previous ratio and step (a
    step cut to half schedules from its own length, and no recovered step grows it);
    from the straight-line guess it never grows above ``maximum_cold``."""
    from dataclasses import replace

    from planner.trust_region import update_radius

    rule = PlannerSettings().trust_region
    records = linear_plan.iterations
    assert len(records) >= 3
    assert max(r.trust_radius for r in records) <= rule.maximum_cold
    rule = replace(rule, maximum=rule.maximum_cold)
    for prev, cur in zip(records, records[1:], strict=False):
        shortened = prev.recovery == "shortened"
        region = min(prev.trust_radius, prev.step) if shortened else prev.trust_radius
        decision = update_radius(prev.ratio, region, rule, prev.step)
        assert decision.accepted == prev.accepted
        # a recovered step never grows the radius
        expected = min(decision.radius, prev.trust_radius) if prev.recovery else decision.radius
        assert cur.trust_radius == pytest.approx(expected)


def test_obstacle_free_unbounded_query_matches_reeds_shepp(planner) -> None:
    """No obstacles and no bounds: nothing to keep out, and the plan is as short as the
    Reeds-Shepp optimum (the obstacle-free lower bound) within 1 %."""
    from park_env.vehicle import TPCAP_CAR
    from planner.warm_start import reeds_shepp_length

    scenario = Scenario(start=(0.0, 0.0, 0.0), goal=(6.0, 4.0, 1.0), vehicle=TPCAP_CAR)
    plan = planner.plan(scenario)
    assert plan.converged, plan.reason
    optimum = reeds_shepp_length(np.zeros(3), np.array(scenario.goal),
                                 TPCAP_CAR.min_turning_radius)
    assert optimum <= plan.path_length_m <= 1.01 * optimum
    assert plan.goal_error_m <= 0.01


# ---------------------------------------------------------------------------- determinism
@pytest.mark.parametrize("target", [("bay", 5), ("paper_reverse", 2)])
def test_a_plan_does_not_depend_on_what_was_planned_before(target) -> None:
    """Bit for bit the same plan, fresh or after other scenes on the same Planner: no
    solver state carries over and nothing depends on wall time."""
    fresh = Planner().plan(make_scene(*target))
    planner = Planner()
    for other in [("parallel", 1), ("paper_parallel", None), ("bay", 9)]:
        planner.plan(make_scene(*other))
    again = planner.plan(make_scene(*target))
    assert fresh.status == again.status == "converged"
    for name in ("X", "U", "sigma"):
        assert np.array_equal(getattr(fresh, name), getattr(again, name)), name
    assert np.array_equal(fresh.trajectory.poses, again.trajectory.poses)
    assert [r.merit for r in fresh.iterations] == [r.merit for r in again.iterations]


def test_the_safety_net_says_when_it_fired() -> None:
    plan = Planner().plan(make_scene("bay", 0), PlannerSettings(time_budget_s=1e-9))
    assert plan.status == "time_limit"
    assert "safety net" in plan.reason


def test_planning_time_covers_the_whole_call_when_no_attempt_converges(planner) -> None:
    """The returned best attempt is stamped with the call's time, not its own."""
    settings = PlannerSettings(init="linear", max_iterations=2, repair_attempts=0)
    t0 = time.perf_counter()
    plan = planner.plan(make_scene("bay"), settings)
    elapsed = time.perf_counter() - t0
    assert not plan.converged and plan.attempts >= 2
    assert plan.timings.total_s == pytest.approx(elapsed, rel=0.2, abs=0.05)


def _straight_guess(lengths: list[float], nodes: int = 12) -> Guess:
    """A guess along the x axis, one section of each length (m), ``nodes`` a section."""
    layout = Layout.uniform(len(lengths), nodes)
    ends = np.concatenate([[0.0], np.cumsum(lengths)])
    x = np.concatenate([np.linspace(a, b, nodes)
                        for a, b in zip(ends[:-1], ends[1:], strict=True)])
    X = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    return Guess(X, np.zeros((layout.nodes, 2)), np.ones(len(lengths)),
                 (1,) * len(lengths), X[-1], layout)


def test_section_nodes_follow_each_section_length() -> None:
    settings = PlannerSettings()
    far = np.full(36, 5.0)  # clearance (m) of every node
    # a 40 m run before two 2 m wiggles: 81 nodes (0.5 m apart) for the run, the shared
    # count (at most shared_nodes_max) for the others
    shared = settings.shared_nodes_max
    counts = _section_nodes(_straight_guess([40.0, 2.0, 2.0]), settings, far, shared)
    assert counts == (81, shared, shared)
    # sections of similar length share one count
    assert len(set(_section_nodes(_straight_guess([9.0, 6.0, 2.0]), settings, far, shared))) == 1
    # 0.25 m spacing only in the section that passes close to an obstacle
    close = far.copy()
    close[30] = 0.05  # a node of the last section
    counts = _section_nodes(_straight_guess([40.0, 2.0, 20.0]), settings, close, shared)
    assert counts == (81, shared, 81)
    # ... and 0.5 m apart when it does not (41 nodes, raised to the shared count)
    counts = _section_nodes(_straight_guess([40.0, 2.0, 20.0]), settings, far, shared)
    assert counts == (81, shared, shared)


def test_a_guess_is_tried_with_fewer_shared_nodes_first() -> None:
    settings = PlannerSettings()
    far = np.full(36, 5.0)
    # a 40 m run before two 2 m wiggles: the wiggles first share 24 nodes, then 48
    tries = _layout_tries(_straight_guess([40.0, 2.0, 2.0]), settings, far)
    assert tries == [(81, settings.shared_nodes_first, settings.shared_nodes_first),
                     (81, settings.shared_nodes_max, settings.shared_nodes_max)]
    # sections that need no more than the first share: one try
    assert len(_layout_tries(_straight_guess([9.0, 6.0, 2.0]), settings, far)) == 1
    # shared_nodes_first at or above shared_nodes_max: the one layout of shared_nodes_max
    same = settings.with_(shared_nodes_first=64)
    assert _layout_tries(_straight_guess([40.0, 2.0, 2.0]), same, far) == [tries[1]]


def test_a_guess_that_does_not_converge_on_the_lean_layout_is_solved_again(monkeypatch) -> None:
    """The first solve of a lot guess (a 0.7 m and a 2.6 m section before a 28 m one)
    shares 24 nodes; when it does not converge, the guess is solved on 48."""
    scene = make_scene("lot", 144)
    solved: list[tuple[int, ...]] = []
    real = Planner._solve_with_repairs

    def first_fails(self, model, scenario, settings, guess, *args):
        plan, *rest = real(self, model, scenario, settings, guess, *args)
        solved.append(guess.layout.section_nodes)
        if len(solved) == 1:
            plan = dataclasses.replace(plan, status="local_minimum", reason="made to fail")
        return plan, *rest

    monkeypatch.setattr(Planner, "_solve_with_repairs", first_fails)
    plan = Planner().plan(scene)
    assert plan.converged, plan.reason
    lean, full = solved[:2]
    assert max(lean[:2]) == PlannerSettings().shared_nodes_first
    assert max(full[:2]) == PlannerSettings().shared_nodes_max
    assert plan.section_nodes == full
