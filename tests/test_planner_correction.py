"""The correction onto the dynamics (planner.correction) and its place in the SCvx loop."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

import planner.scvx as scvx
from park_env.scenes import make_scene
from planner import Planner, PlannerSettings
from planner.conic import ConeDims, ConeProgram
from planner.constraints.rows import stack_rows
from planner.correction import BOUND_SLACK, bounds_as_rows, dynamics_correction
from planner.scvx import evaluate
from planner.solvers import solve_cone


@pytest.fixture(scope="module")
def corrected_points():
    """Every point the loop tried to correct while planning whole-car scenes with the
    rate-limited car (box bounds and rows between nodes) and the kinematic car, with the
    setup it was judged in."""
    seen = []
    original = scvx.dynamics_correction

    def spy(setup, X, U, sigma, disc):
        seen.append((setup, X.copy(), U.copy(), sigma.copy(), disc))
        return original(setup, X, U, sigma, disc)

    scvx.dynamics_correction = spy
    try:
        for seed, model in ((1, "rate_limited"), (4, "kinematic"), (5, "kinematic")):
            Planner().plan(make_scene("bay", seed), PlannerSettings(model=model))
    finally:
        scvx.dynamics_correction = original
    assert len(seen) >= 3
    return seen


def test_the_correction_cancels_the_defects_and_keeps_poses_and_bounds(corrected_points) -> None:
    kept = 0
    for setup, X, U, sigma, disc in corrected_points:
        moved = dynamics_correction(setup, X, U, sigma, disc)
        if moved is None:
            continue
        kept += 1
        before = np.abs(disc.defects / setup.scaling.Dx).max()
        after = evaluate(setup, [], *moved).defect.max()
        assert after < 0.1 * before or after < 1e-6  # of the order of the step squared
        Xc, Uc, sc = moved
        np.testing.assert_allclose(Xc[0, :3], setup.start, atol=1e-7)
        np.testing.assert_allclose(Xc[-1, :3], setup.goal, atol=1e-7)
        sub = setup.linearised(Xc, Uc, sc, evaluate(setup, [], *moved).disc,
                               stack_rows([], len(setup.point_a)), 0.0)
        C, d = bounds_as_rows(sub)
        z = np.concatenate([sub.X_ref.ravel(), sub.U_ref.ravel(), sub.sigma_ref.ravel()])
        assert np.all(C @ z >= d - 2 * BOUND_SLACK)
    assert kept >= 0.5 * len(corrected_points)


def test_bounds_as_rows_are_the_box_bounds_and_the_rows_between_nodes(corrected_points) -> None:
    """At a reference, ``C z - d`` is each box bound's distance and each between-node
    row's slack, as the subproblem reads them."""
    setup, X, U, sigma, disc = corrected_points[0]
    sub = setup.linearised(X, U, sigma, disc, stack_rows([], len(setup.point_a)), 0.0)
    C, d = bounds_as_rows(sub)
    z = np.concatenate([sub.X_ref.ravel(), sub.U_ref.ravel(), sub.sigma_ref.ravel()])
    slack = C @ z - d
    ref = np.concatenate([sub.X_ref.ravel(), sub.U_ref.ravel(), sub.sigma_ref])
    lo = np.concatenate([sub.x_lo.ravel(), sub.u_lo.ravel(), sub.sigma_lo])
    hi = np.concatenate([sub.x_hi.ravel(), sub.u_hi.ravel(), sub.sigma_hi])
    box = np.concatenate([(ref - lo)[np.isfinite(lo)], (hi - ref)[np.isfinite(hi)]])
    np.testing.assert_allclose(slack[: len(box)], box, atol=1e-12)
    held = sub.bound_rows
    assert held.count, "the rate-limited car holds speed and steering between nodes"
    a, b = sub.layout.interval_start, sub.layout.interval_end
    node = np.where(held.at_end[None, :], b[:, None], a[:, None])
    rows = (held.gx * sub.X_ref[node, held.state[None, :]]
            + held.ga * sub.U_ref[a][:, held.control] + held.gb * sub.U_ref[b][:, held.control]
            - held.e)
    np.testing.assert_allclose(slack[len(box):], rows.ravel(), atol=1e-12)


def test_the_correction_ends_plans_sooner_with_the_same_checks() -> None:
    scene = make_scene("bay", 1)
    corrected = Planner().plan(scene)
    plain = Planner().plan(scene, PlannerSettings(correct_defects=False))
    assert corrected.converged and plain.converged
    assert "defects corrected onto the dynamics" in corrected.reason
    assert len(corrected.iterations) < len(plain.iterations)
    assert corrected.collision_free and corrected.limits is not None and corrected.limits.ok
    assert corrected.goal_error_m <= 0.01
    assert any(r.correction_s > 0 for r in corrected.iterations)
    assert "defects corrected" not in plain.reason
    again = Planner().plan(scene)
    assert np.array_equal(again.X, corrected.X) and np.array_equal(again.U, corrected.U)


def test_a_quadratic_objective_is_solved_by_clarabel_and_qoco_and_refused_by_ecos() -> None:
    """min (z0^2 + z1^2) / 2  s.t.  z0 + z1 = 1: z = (0.5, 0.5)."""
    program = ConeProgram(np.zeros(2), sp.csc_matrix([[1.0, 1.0]]), np.array([1.0]),
                          ConeDims(1, 0, ()), sp.identity(2, format="csc"))
    for solver in ("clarabel", "qoco"):
        answer = solve_cone(program, solver)
        assert answer.usable, answer.status
        np.testing.assert_allclose(answer.z, [0.5, 0.5], atol=1e-6)
    with pytest.raises(ValueError, match="ECOS takes no quadratic objective"):
        solve_cone(program, "ecos")


@pytest.mark.parametrize("value", [-0.1, 1.5, float("nan")])
def test_correction_tolerance_must_be_a_fraction(value) -> None:
    with pytest.raises(ValueError, match="correction_tolerance"):
        PlannerSettings(correction_tolerance=value)


def test_no_correction_from_a_straight_line_nor_after_the_first_step(monkeypatch) -> None:
    """Those steps mostly remove the guess's defects: their small smooth gain says
    nothing about what is left to gain."""
    calls = []
    original = scvx.corrected_onto_dynamics
    monkeypatch.setattr(scvx, "corrected_onto_dynamics",
                        lambda *args: calls.append(1) or original(*args))
    straight = Planner().plan(make_scene("paper_reverse"), PlannerSettings(init="linear"))
    assert straight.converged and not calls
    routed = Planner().plan(make_scene("bay", 1))
    first = routed.iterations[0]
    assert first.accepted and not first.recovery  # neither a correction nor a recovery
    assert calls and first.correction_s == 0.0
    assert "defects corrected" in routed.reason and len(routed.iterations) >= 2
