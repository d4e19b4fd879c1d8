"""Bad input gets a status with a reason, quickly; solver failures never raise."""

from __future__ import annotations

import dataclasses
import json
import math
import time
import types

import clarabel
import cvxpy as cp
import numpy as np
import pytest

import planner.backend as planner_backend
from park_env.scenario import Scenario, ScenarioError
from park_env.scenes import make_scene
from park_env.vehicle import PAPER_CAR, TPCAP_CAR
from planner import Planner, PlannerSettings
from planner.backend import SubproblemSolver
from planner.subproblem import SubproblemError


@pytest.fixture(scope="module")
def planner() -> Planner:
    return Planner()


def timed_plan(planner: Planner, scenario: Scenario, settings: PlannerSettings | None = None):
    t0 = time.perf_counter()
    plan = planner.plan(scenario, settings)
    return plan, time.perf_counter() - t0


def check_refused(plan, status: str, elapsed: float, *words: str) -> None:
    assert plan.status == status, plan.reason
    assert not plan.converged
    for word in words:
        assert word in plan.reason, plan.reason
    assert elapsed < 1.0
    json.dumps(plan.to_dict(), allow_nan=False)  # the refusal is a valid PLAN.json too


# ---------------------------------------------------------------------------- NaN
@pytest.mark.parametrize("field", ["start", "goal"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_pose_is_refused_when_building_the_scenario(field, value) -> None:
    scene = make_scene("paper_reverse")
    pose = [value, 1.0, 0.0]
    with pytest.raises(ScenarioError) as info:
        scene.with_(**{field: pose})
    assert info.value.field == field
    assert "finite" in str(info.value)


def test_nan_heading_is_refused_too() -> None:
    with pytest.raises(ScenarioError, match="goal"):
        Scenario(start=(0.0, 0.0, 0.0), goal=(1.0, 1.0, math.nan), vehicle=PAPER_CAR)


# ---------------------------------------------------------------------------- collisions
@pytest.mark.parametrize(("name", "field", "pose"), [
    ("paper_reverse", "start", (-4.0, 1.0, 0.0)),   # rear axle inside the left block
    ("paper_reverse", "goal", (4.0, 1.0, 0.0)),     # goal inside the right block
    ("bay", "start", (2.8, 2.0, math.pi / 2)),      # footprint on the parked car
    ("bay", "goal", (-2.8, 6.0, -math.pi / 2)),     # rear axle clear, nose in a parked car
])
def test_pose_in_collision_is_bad_input(planner, name, field, pose) -> None:
    scene = make_scene(name).with_(**{field: pose})  # with_ does not validate
    plan, elapsed = timed_plan(planner, scene)
    check_refused(plan, "bad_input", elapsed, field, "collision")
    assert plan.trajectory is None and len(plan.iterations) == 0


def test_footprint_collision_is_judged_on_the_whole_car(planner) -> None:
    # the rear axle is clear of the parked car but the body is not
    scene = make_scene("bay")
    pose = (scene.goal[0] + 1.5, scene.goal[1], scene.goal[2])
    plan, elapsed = timed_plan(planner, scene.with_(goal=pose))
    check_refused(plan, "bad_input", elapsed, "goal", "footprint")


@pytest.mark.parametrize(("field", "pose"), [
    ("goal", (0.0, 6.0, math.pi / 2)),    # above the paper scene's y <= 5
    ("goal", (9.0, 3.0, 0.0)),
    ("start", (-3.0, 5.5, 0.0)),
])
def test_pose_outside_the_bounds_is_bad_input(planner, field, pose) -> None:
    scene = make_scene("paper_reverse").with_(**{field: pose})
    plan, elapsed = timed_plan(planner, scene)
    check_refused(plan, "bad_input", elapsed, field, "outside the bounds")


# ---------------------------------------------------------------------------- unreachable
def ring(centre: tuple[float, float], inner: float, thickness: float):
    """Four boxes walling in the square |x - cx|, |y - cy| < inner."""
    cx, cy = centre
    a, b = inner, inner + thickness

    def box(x0, y0, x1, y1):
        return ((cx + x0, cy + y0), (cx + x1, cy + y0), (cx + x1, cy + y1), (cx + x0, cy + y1))

    return (box(-b, -b, b, -a), box(-b, a, b, b), box(-b, -a, -a, a), box(a, -a, b, a))


def test_enclosed_goal_is_infeasible_quickly_point(planner) -> None:
    scene = Scenario(start=(-8.0, 0.0, 0.0), goal=(0.0, 0.0, 0.0), vehicle=PAPER_CAR,
                     obstacles=ring((0.0, 0.0), 2.0, 0.5), bounds=(-10.0, -10.0, 10.0, 10.0),
                     collision_model="point").validate()
    plan, elapsed = timed_plan(planner, scene)
    check_refused(plan, "infeasible", elapsed, "goal", "enclosed")


def test_enclosed_goal_is_infeasible_quickly_footprint(planner) -> None:
    scene = Scenario(start=(-10.5, 0.0, 0.0), goal=(-1.5, 0.0, 0.0), vehicle=TPCAP_CAR,
                     obstacles=ring((0.0, 0.0), 5.0, 0.5), bounds=(-12.0, -12.0, 12.0, 12.0),
                     collision_model="footprint").validate()
    plan, elapsed = timed_plan(planner, scene)
    check_refused(plan, "infeasible", elapsed, "goal")


def test_enclosed_start_is_infeasible_quickly(planner) -> None:
    scene = Scenario(start=(0.0, 0.0, 0.0), goal=(-8.0, 0.0, 0.0), vehicle=PAPER_CAR,
                     obstacles=ring((0.0, 0.0), 2.0, 0.5), bounds=(-10.0, -10.0, 10.0, 10.0),
                     collision_model="point").validate()
    plan, elapsed = timed_plan(planner, scene)
    assert plan.status == "infeasible" and plan.reason
    assert elapsed < 1.0


def test_a_ring_with_a_door_is_not_called_enclosed(planner) -> None:
    """A goal reachable through a gap is planned, not refused as enclosed."""
    walls = list(ring((0.0, 0.0), 2.0, 0.5))
    # cut a 2.5 m door into the left wall
    walls[2] = ((-2.5, -2.0), (-2.0, -2.0), (-2.0, -1.25), (-2.5, -1.25))
    walls.append(((-2.5, 1.25), (-2.0, 1.25), (-2.0, 2.0), (-2.5, 2.0)))
    scene = Scenario(start=(-8.0, 0.0, 0.0), goal=(0.0, 0.0, 0.0), vehicle=PAPER_CAR,
                     obstacles=tuple(walls), bounds=(-10.0, -10.0, 10.0, 10.0),
                     collision_model="point").validate()
    plan = planner.plan(scene)
    assert "enclosed" not in plan.reason
    assert plan.status == "converged", plan.reason
    assert plan.collision_free


# ---------------------------------------------------------------------------- solver
def test_subproblem_error_becomes_solver_error(planner, monkeypatch) -> None:
    calls = []

    def fail(self, sub):
        calls.append(sub.layout)
        raise SubproblemError("clarabel failed: injected")

    monkeypatch.setattr(SubproblemSolver, "solve", fail)
    plan, elapsed = timed_plan(planner, make_scene("paper_reverse"))
    assert calls, "the patched solve was never called"
    assert plan.status == "solver_error"
    assert "injected" in plan.reason
    assert elapsed < 5.0
    json.dumps(plan.to_dict(), allow_nan=False)


def test_cvxpy_solver_error_becomes_solver_error(planner, monkeypatch) -> None:
    """On the cvxpy backend, cvxpy's SolverError becomes a status."""
    def fail(self, *args, **kwargs):
        raise cp.error.SolverError("Solver 'ECOS' failed. Try another solver.")

    monkeypatch.setattr(cp.Problem, "solve", fail)
    plan = planner.plan(make_scene("paper_reverse"), PlannerSettings(backend="cvxpy",
                                                                     solver="ecos"))
    assert plan.status == "solver_error"
    assert "failed" in plan.reason


@pytest.mark.parametrize("status", ["infeasible", "unbounded", "solver_error"])
def test_non_optimal_cvxpy_status_becomes_solver_error(planner, monkeypatch, status) -> None:
    monkeypatch.setattr(cp.Problem, "solve", lambda self, *args, **kwargs: None)
    monkeypatch.setattr(cp.Problem, "status", property(lambda self: status))
    plan = planner.plan(make_scene("paper_reverse"), PlannerSettings(backend="cvxpy"))
    assert plan.status == "solver_error"
    assert status in plan.reason


class RustPanic(BaseException):
    """Stands in for pyo3's PanicException, which is not an Exception."""


@pytest.mark.parametrize("failure", [RustPanic("clarabel panicked"), RuntimeError("boom")])
def test_clarabel_exception_becomes_solver_error(planner, monkeypatch, failure) -> None:
    def fail(*args, **kwargs):
        raise failure

    monkeypatch.setattr(clarabel, "DefaultSolver", fail)
    plan = planner.plan(make_scene("paper_reverse"))
    assert plan.status == "solver_error"
    assert str(failure) in plan.reason


@pytest.mark.parametrize("status", ["PrimalInfeasible", "MaxIterations", "NumericalError"])
def test_clarabel_status_without_a_point_becomes_solver_error(planner, monkeypatch,
                                                              status) -> None:
    original = clarabel.DefaultSolver

    class GivesUp:
        def __init__(self, P, q, A, b, cones, settings):
            self.solver = original(P, q, A, b, cones, settings)

        def solve(self):
            result = self.solver.solve()
            return types.SimpleNamespace(status=status, x=result.x, obj_val=result.obj_val,
                                         iterations=result.iterations)

    monkeypatch.setattr(clarabel, "DefaultSolver", GivesUp)
    plan = planner.plan(make_scene("paper_reverse"))
    assert plan.status == "solver_error"
    assert status in plan.reason


def test_failed_fast_solve_is_retried_with_careful_options(planner, monkeypatch) -> None:
    """Clarabel runs without iterative refinement first; when that fails the same
    subproblem is solved again with refinement, and the plan does not notice."""
    original = planner_backend.solve_cone
    refinement = []

    def fast_fails(program, solver, options):
        refinement.append(options.get("iterative_refinement_enable", True))
        result = original(program, solver, options)
        if options.get("iterative_refinement_enable") is False:
            return dataclasses.replace(result, status="InsufficientProgress", usable=False)
        return result

    monkeypatch.setattr(planner_backend, "solve_cone", fast_fails)
    plan = planner.plan(make_scene("paper_reverse"))
    assert plan.status == "converged", plan.reason
    assert refinement[:2] == [False, True]


def test_solver_error_after_some_iterations_keeps_the_log(planner, monkeypatch) -> None:
    original = SubproblemSolver.solve
    count = {"n": 0}

    def flaky(self, sub):
        count["n"] += 1
        if count["n"] >= 3:
            raise SubproblemError("ecos failed: injected late")
        return original(self, sub)

    monkeypatch.setattr(SubproblemSolver, "solve", flaky)
    plan = planner.plan(make_scene("paper_reverse"), PlannerSettings(init="linear"))
    # the straight-line guess needs more than two iterations, so the third solve fails;
    # later attempts fail at once, and the attempt that got furthest is returned
    assert plan.status == "solver_error"
    assert "injected late" in plan.reason
    assert len(plan.iterations) == 2
    assert plan.trajectory is not None and len(plan.X) > 0  # its best iterate


def test_non_finite_subproblem_solution_never_raises(planner, monkeypatch) -> None:
    original = SubproblemSolver.solve

    def nan_point(self, sub):
        point, assembly_s = original(self, sub)
        return dataclasses.replace(point, Xh=np.full_like(point.Xh, np.nan)), assembly_s

    monkeypatch.setattr(SubproblemSolver, "solve", nan_point)
    plan = planner.plan(make_scene("paper_reverse"), PlannerSettings(init="linear"))
    assert plan.status in ("solver_error", "local_minimum", "iteration_limit")


def test_paper_trigger_refuses_another_layout(planner) -> None:
    """The paper's trigger encodes one layout; on another it would be silently wrong."""
    from planner.settings import PlannerSettings

    settings = PlannerSettings(obstacle_form="paper_trigger")
    assert planner.plan(make_scene("paper_reverse", 4), settings).status == "converged"
    plan = planner.plan(make_scene("paper_parallel"), settings)
    assert plan.status == "bad_input" and "paper_trigger" in plan.reason
