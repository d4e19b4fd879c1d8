"""Every exit of the SCvx loop, on the paper's reverse scene with the real pieces."""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest

import planner.scvx as scvx
from park_env.scenes import make_scene
from planner.backend import SubproblemSolver
from planner.constraints import KeepOutZones
from planner.discretisation import Layout
from planner.model import KinematicCar
from planner.settings import PlannerSettings, TrustRegion
from planner.subproblem import SubproblemError, SubproblemSetup
from planner.warm_start import linear_guess, reeds_shepp_guesses

SCENE = make_scene("paper_reverse")


def run(settings: PlannerSettings | None = None, init: str = "rs",
        solver: SubproblemSolver | None = None, deadline: float = math.inf):
    settings = settings or PlannerSettings()
    layout = Layout.uniform(3, settings.nodes_per_section)
    start, goal = np.array(SCENE.start), np.array(SCENE.goal)
    if init == "rs":
        guess = next(reeds_shepp_guesses(layout, start, goal, 1.0, 1.0, alternatives=0))
    else:
        guess = linear_guess(layout, start, goal, (-1, 1, -1), 1.0)
    layout = Layout.uniform(len(guess.directions), settings.nodes_per_section)
    setup = SubproblemSetup.for_guess(KinematicCar(), layout, SCENE.vehicle, SCENE.bounds,
                                      start, guess.goal, guess.directions,
                                      max(float(np.mean(guess.sigma)), 0.5),
                                      settings.max_duration_s, settings.weights)
    X, U = setup.bounds.clip(guess.X, guess.U)
    return scvx.run_scvx(setup, solver or SubproblemSolver(),
                         [KeepOutZones(SCENE, settings.margin, settings.obstacle_slots)],
                         X, U, guess.sigma, settings, deadline, cold_start=init == "linear")


def test_converged() -> None:
    result = run()
    assert result.status == "converged" and result.reason.startswith("converged in")
    assert result.iterations[-1].accepted


def test_converged_when_stationary_but_the_end_check_misses(monkeypatch) -> None:
    """Every step counts as stationary (tolerance 1): the first accepted one stops the
    loop, converged because every defect is within tolerance."""
    monkeypatch.setattr(scvx, "_dynamically_feasible", lambda *args: False)
    result = run(PlannerSettings(stationary_tolerance=1.0))
    assert result.status == "converged" and "stationary" in result.reason


def test_stalled_when_stationary_and_infeasible(monkeypatch) -> None:
    monkeypatch.setattr(scvx, "_dynamically_feasible", lambda *args: False)
    result = run(PlannerSettings(stationary_tolerance=1.0, defect_tolerance=0.0))
    assert result.status == "local_minimum" and result.reason.startswith("stalled")


def test_an_attempt_that_stalls_infeasible_stops_there(monkeypatch) -> None:
    """Never feasible, and any plateau counts (fraction 1, over one step): the loop stops
    at its second accepted step, stalled; stall_steps 0 turns the rule off."""
    monkeypatch.setattr(scvx, "_dynamically_feasible", lambda *args: False)
    infeasible = PlannerSettings(defect_tolerance=0.0, stall_steps=1, stall_fraction=1.0)
    result = run(infeasible)
    assert result.status == "local_minimum", result.reason
    assert result.reason.startswith("stalled: the merit fell by at most 100% over the "
                                    "last 1 accepted steps")
    assert sum(r.accepted for r in result.iterations) == 2
    assert result.iterations[-1].accepted
    off = run(dataclasses.replace(infeasible, stall_steps=0))
    assert sum(r.accepted for r in off.iterations) > 2


def test_a_feasible_path_is_never_called_stalled() -> None:
    """The same loose rule on a path that becomes feasible: the plan is the default's."""
    loose, default = run(PlannerSettings(stall_steps=1, stall_fraction=1.0)), run()
    assert loose.status == default.status == "converged"
    np.testing.assert_array_equal(loose.X, default.X)


@pytest.mark.parametrize("bad", [{"stall_fraction": 1.5}, {"stall_fraction": math.nan},
                                 {"stall_steps": -1}])
def test_stall_settings_are_checked(bad) -> None:
    with pytest.raises(ValueError, match="stall_"):
        PlannerSettings(**bad)


def test_trust_region_collapse() -> None:
    """A solver whose every step makes the merit worse: rejected until the radius is at
    its floor twice."""
    class Worse(SubproblemSolver):
        def solve(self, sub):
            point, assembly_s = super().solve(sub)
            return dataclasses.replace(point, Xh=point.Xh + 0.05, cost=point.cost - 1.0), \
                assembly_s

    # without the retries of a rejected step: moved back onto the dynamics, this solver's
    # offset point can be better than the reference
    no_retries = TrustRegion(second_order_correction=False, backtrack=0.0)
    result = run(PlannerSettings(trust_region=no_retries), solver=Worse())
    assert result.status == "local_minimum" and "trust region collapsed" in result.reason
    assert not any(r.accepted for r in result.iterations)
    assert result.iterations[-1].trust_radius == PlannerSettings().trust_region.minimum


def recovered(result, kind: str) -> list[int]:
    return [i for i, r in enumerate(result.iterations) if r.recovery == kind]


def check_recovered_steps(result, kind: str) -> None:
    """Each recovered step was accepted, lowered the merit below the last accepted one,
    and logs its own decrease and ratio."""
    for i in recovered(result, kind):
        r = result.iterations[i]
        assert r.accepted and r.actual > 0 and r.predicted > 0
        assert r.ratio == pytest.approx(r.actual / r.predicted)
        before = [p.merit for p in result.iterations[:i] if p.accepted]
        if before:
            assert r.merit < before[-1]


def test_a_rejected_step_is_corrected_onto_the_dynamics_before_another_solve() -> None:
    """From the straight line some full steps overshoot on the dynamics' curvature; moved
    back onto the dynamics they lower the merit and are taken without solving again."""
    result = run(init="linear")
    assert result.status == "converged"
    assert recovered(result, "corrected")
    check_recovered_steps(result, "corrected")


def test_a_rejected_step_is_cut_in_half_without_the_correction() -> None:
    """Without the correction, rejected steps are cut to half their length instead (the
    half step lies within half the radius); with neither retry none is recovered."""
    halving = TrustRegion(second_order_correction=False)
    result = run(PlannerSettings(trust_region=halving), init="linear")
    assert result.status == "converged"
    assert recovered(result, "shortened")
    check_recovered_steps(result, "shortened")
    for i in recovered(result, "shortened"):
        r = result.iterations[i]
        assert r.step <= r.trust_radius * (1 + 1e-6) / 2 + 1e-9
    neither = TrustRegion(second_order_correction=False, backtrack=0.0)
    off = run(PlannerSettings(trust_region=neither), init="linear")
    assert off.status == "converged"
    assert not any(r.recovery for r in off.iterations)


def test_backtrack_must_be_a_fraction() -> None:
    for bad in (1.0, -0.5, math.nan):
        with pytest.raises(ValueError, match="backtrack"):
            TrustRegion(backtrack=bad)


def test_iteration_limit() -> None:
    result = run(PlannerSettings(max_iterations=2), init="linear")
    assert result.status == "iteration_limit" and len(result.iterations) == 2


def test_solver_error_keeps_the_iterations_so_far() -> None:
    class FailsSecond(SubproblemSolver):
        calls = 0

        def solve(self, sub):
            self.calls += 1
            if self.calls == 2:
                raise SubproblemError("clarabel failed: injected")
            return super().solve(sub)

    result = run(init="linear", solver=FailsSecond())
    assert result.status == "solver_error" and "injected" in result.reason
    assert len(result.iterations) == 1


def test_safety_net() -> None:
    result = run(deadline=time.perf_counter() - 1.0)
    assert result.status == "time_limit" and "safety net" in result.reason
    assert result.iterations == ()


@pytest.mark.parametrize("tolerance", [1e-4, 1.0])
def test_stationary_tolerance_is_a_setting(tolerance) -> None:
    assert scvx.stationary(PlannerSettings(stationary_tolerance=tolerance), 0.5, 1.0) == (
        tolerance >= 0.5)
