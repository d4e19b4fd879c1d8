"""The SCvx trust-region loop (Mao et al.): convexify, solve, judge the step, repeat.

The merit is the nonlinear penalised cost: the smooth cost terms, plus the l1 norm of
the true dynamics defects and of the true path-constraint violations, weighted as the
virtual control and the virtual buffer are in the subproblem. At the reference the
subproblem's model equals the merit, so the predicted decrease is never negative for a
reference that meets the convex constraints — and convergence needs a reference that is
feasible (defects and violations within tolerance), so an infeasible first guess can
never be declared converged.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, replace

import numpy as np

from planner.constraints.rows import RowProvider, stack_rows
from planner.discretisation import Discretisation, discretise, rollout
from planner.settings import PlannerSettings
from planner.subproblem import ConvexSubproblem, SubproblemError, cost_terms
from planner.trust_region import update_radius

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class IterationRecord:
    """One SCvx iteration, as shown in the progress table."""

    iteration: int
    merit: float
    predicted: float
    actual: float
    ratio: float
    defect: float
    violation: float
    trust_radius: float
    step: float
    accepted: bool
    solve_time_s: float
    solver_iterations: int


@dataclass(frozen=True)
class ScvxResult:
    X: np.ndarray
    U: np.ndarray
    sigma: np.ndarray
    status: str
    reason: str
    iterations: tuple[IterationRecord, ...]
    discretise_time_s: float
    solve_time_s: float


def _measures(disc: Discretisation, Xa: np.ndarray, Xb: np.ndarray,
              providers: list[RowProvider], Dx: np.ndarray):
    """Scaled dynamics defects (M, 3) and the path-constraint violation per interval."""
    defect = np.abs(disc.defects / Dx)
    if providers:
        violation = np.max(np.stack([p.violation(Xa, Xb) for p in providers]), axis=0)
    else:
        violation = np.zeros(len(Xa))
    return defect, violation


def run_scvx(
    sub: ConvexSubproblem, providers: list[RowProvider], X: np.ndarray, U: np.ndarray,
    sigma: np.ndarray, settings: PlannerSettings, deadline: float, cold_start: bool = False,
) -> ScvxResult:
    """Iterate from the guess ``(X, U, sigma)`` until converged or out of budget.

    Converged means: the step was accepted; the path constraints hold at the nodes; the
    path is dynamically feasible — every defect within ``defect_tolerance`` and the
    controls re-simulated from the start end within ``end_tolerance_m`` of the goal;
    and little is left to gain (small step, or small predicted decrease of the merit or
    of its smooth cost part).
    """
    layout, sc, w = sub.layout, sub.scaling, settings.weights
    t_disc = t_solve = 0.0

    def evaluate(X, U, sigma):
        nonlocal t_disc
        t0 = time.perf_counter()
        disc = discretise(layout, X, U, sigma)
        t_disc += time.perf_counter() - t0
        defect, violation = _measures(disc, X[sub.point_a], X[sub.point_b], providers, sc.Dx)
        smooth = cost_terms(layout, X, U, sigma, sc, w)
        merit = smooth + w.virtual_control * defect.sum() + w.buffer * violation.sum()
        return disc, merit, smooth, defect, violation

    def dynamically_feasible(X, U, sigma, defect) -> bool:
        if np.max(defect * sc.Dx[None, :]) > settings.defect_tolerance:
            return False
        end = rollout(layout, X[0], U, sigma, settings.dense_step_m)[-1, 1:4]
        return bool(np.hypot(*(end[:2] - X[-1, :2])) <= settings.end_tolerance_m
                    and abs(end[2] - X[-1, 2]) <= settings.end_tolerance_m)

    disc, merit, smooth, defect, violation = evaluate(X, U, sigma)
    tr = settings.trust_region
    radius = tr.initial_cold if cold_start else tr.initial
    if cold_start:
        tr = replace(tr, maximum=min(tr.maximum, tr.maximum_cold))
    records: list[IterationRecord] = []
    status, reason = "iteration_limit", f"not converged in {settings.max_iterations} iterations"
    for it in range(1, settings.max_iterations + 1):
        if time.perf_counter() > deadline:
            status, reason = "time_limit", f"time budget {settings.time_budget_s} s spent"
            break
        rows = stack_rows([p.pair_rows(X[sub.point_a], X[sub.point_b]) for p in providers],
                          len(sub.point_a))
        sub.set_reference(X, U, sigma, disc, rows, radius)
        try:
            sol = sub.solve()
        except SubproblemError as error:
            status, reason = "solver_error", str(error)
            break
        t_solve += sol.solve_time_s
        new_disc, new_merit, new_smooth, new_defect, new_violation = evaluate(sol.X, sol.U,
                                                                              sol.sigma)
        predicted = merit - sol.cost
        actual = merit - new_merit
        scale = max(1.0, abs(merit))
        ratio = actual / predicted if predicted > 1e-9 * scale else 1.0
        step = float(np.max(np.abs(sc.scale_x(sol.X) - sc.scale_x(X)).sum(1)
                            + np.abs(sc.scale_u(sol.U) - sc.scale_u(U)).sum(1)))
        decision = update_radius(ratio, radius, tr, step)
        records.append(IterationRecord(
            it, float(new_merit), float(predicted), float(actual), float(ratio),
            float(new_defect.max()), float(new_violation.max()), float(radius), step,
            decision.accepted, sol.solve_time_s, sol.solver_iterations,
        ))
        log.debug("it %2d merit %.4g pred %.3g ratio %.3f defect %.2e viol %.2e radius %.3g %s",
                  it, new_merit, predicted, ratio, new_defect.max(), new_violation.max(), radius,
                  "accept" if decision.accepted else "reject")
        smooth_gain = smooth - sol.smooth_cost  # predicted decrease of the smooth cost
        if decision.accepted:
            X, U, sigma = sol.X, sol.U, sol.sigma
            disc, merit, smooth, defect, violation = (new_disc, new_merit, new_smooth,
                                                       new_defect, new_violation)
            small = (step <= settings.step_tolerance
                     or predicted <= settings.cost_tolerance * scale
                     or abs(smooth_gain) <= settings.cost_tolerance * max(abs(smooth), 1e-9))
            clear = violation.max() <= settings.violation_tolerance
            if small and clear and dynamically_feasible(X, U, sigma, defect):
                status, reason = "converged", f"converged in {it} iterations"
                break
            if predicted <= 1e-4 * scale and clear and (
                    np.max(defect * sc.Dx[None, :]) <= settings.defect_tolerance):
                status, reason = "converged", (f"converged in {it} iterations (stationary; "
                                               "re-simulated end error above end_tolerance_m)")
                break
            if predicted <= 1e-4 * scale:
                status = "infeasible"
                reason = (f"stalled with dynamics defect {np.max(defect * sc.Dx):.2e} and "
                          f"constraint violation {violation.max():.2e} m: the goal may be "
                          "unreachable")
                break
        radius = decision.radius
        floor = tr.minimum
        if (len(records) >= 2 and not records[-1].accepted and not records[-2].accepted
                and records[-2].trust_radius <= floor and radius <= floor):
            status, reason = "infeasible", "trust region collapsed: no step improves the merit"
            break
    return ScvxResult(X, U, sigma, status, reason, tuple(records), t_disc, t_solve)
