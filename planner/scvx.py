"""The SCvx trust-region loop (Mao et al.): convexify, solve, judge the step, repeat.

The merit is the nonlinear penalised cost: the smooth cost terms, plus the l1 norm of
the true dynamics defects and of the true path-constraint violations, weighted as the
virtual control and the virtual buffer are in the subproblem. At the reference the
subproblem's model equals the merit, so the predicted decrease is never negative for a
reference that meets the convex constraints — and convergence needs a reference that is
feasible (defects and violations within tolerance), so an infeasible first guess can
never be declared converged.

When the last step gained little and the path is clear but not yet dynamically feasible,
the loop first tries to move it onto the dynamics in one small QP
(:mod:`planner.correction`) and stops converged if that passes the same tests; otherwise
it goes on. Not after the first accepted step, nor from a straight-line guess: those
steps mostly remove the guess's defects, and their small effect on the smooth cost says
nothing about what is left to gain (stopping there left some plans several per cent
longer).

An attempt whose merit has stopped falling (at most ``stall_fraction`` over its last
``stall_steps`` accepted steps) while its path is still infeasible ends there, stalled:
such attempts otherwise crawl on to a trust-region collapse, and the planner's next warm
start does better.

A rejected step gets two cheap retries before the subproblem is solved again with a
smaller radius (:func:`recover`): when only its defects made it worse, moved onto the
dynamics linearised at its end (the same QP; Nocedal & Wright's second-order
correction, the remedy for the Maratos effect), then cut to half its length
(``TrustRegion.backtrack``). Each is a merit evaluation (and one small QP) in place of
a solve. The stopping test still reads the subproblem's own step and predictions.

Every decision is made on iterations, merits and tolerances. Wall time is measured and
reported, and decides nothing except the safety net (``time_budget_s``), whose firing
the status says.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Literal

import numpy as np

from planner.backend import SubproblemSolver
from planner.constraints.rows import RowProvider, stack_rows
from planner.correction import dynamics_correction
from planner.discretisation import Discretisation, discretise, propagate
from planner.settings import PlannerSettings, TrustRegion
from planner.subproblem import SubproblemError, SubproblemSetup, SubproblemSolution
from planner.trust_region import Decision, update_radius

log = logging.getLogger(__name__)

#: How an accepted step was found: "" the subproblem's own, "corrected" moved onto the
#: dynamics after a rejection, "shortened" cut to ``TrustRegion.backtrack`` of its length.
RecoveryKind = Literal["", "corrected", "shortened"]


@dataclass(frozen=True)
class IterationRecord:
    """One SCvx iteration (one row of the ``-v`` iteration log).

    Times (s): assembly_s builds the solver's data, solve_s is the solver call,
    discretise_s the merit's evaluation of the candidate (its nodes'
    propagation) and the dense end check, correction_s the correction
    onto the dynamics and the recovery of a rejected step (zero when neither was tried),
    wall_s the whole iteration. ``recovery``:
    :data:`RecoveryKind`: "" for the subproblem's own step, else how :func:`recover`
    found an acceptable point near a rejected one (merit, predicted, actual, ratio and
    step are then that point's).
    """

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
    solver_iterations: int
    assembly_s: float
    solve_s: float
    discretise_s: float
    wall_s: float
    correction_s: float = 0.0
    recovery: RecoveryKind = ""


@dataclass(frozen=True)
class ScvxResult:
    X: np.ndarray
    U: np.ndarray
    sigma: np.ndarray
    status: str
    reason: str
    iterations: tuple[IterationRecord, ...]


@dataclass(frozen=True)
class Evaluation:
    """A path ``(X, U, sigma)`` judged by the nonlinear merit: its merit and smooth cost,
    scaled dynamics defects (M, n_x), the merit's share from them (``defect_penalty``)
    and the path-constraint violation of each interval (m). Its FOH model, ``disc``, is
    computed when first asked for (unless ``known_disc`` holds it already): the merit needs
    only the propagation, and most judged paths are never linearised (rejected steps, the
    converged one)."""

    setup: SubproblemSetup
    X: np.ndarray
    U: np.ndarray
    sigma: np.ndarray
    merit: float
    smooth: float
    defect: np.ndarray
    violation: np.ndarray
    defect_penalty: float
    known_disc: Discretisation | None = None

    @cached_property
    def disc(self) -> Discretisation:
        if self.known_disc is not None:
            return self.known_disc
        return discretise(self.setup.model, self.setup.layout, self.X, self.U, self.sigma)


def evaluate(setup: SubproblemSetup, providers: list[RowProvider], X: np.ndarray,
             U: np.ndarray, sigma: np.ndarray, linearise: bool = False) -> Evaluation:
    """The merit of ``(X, U, sigma)`` (see the module docstring). ``linearise``: the path
    is certain to be linearised about (the loop's first reference), so its FOH model is
    computed now and its end states, the same numbers, taken from it."""
    disc = discretise(setup.model, setup.layout, X, U, sigma) if linearise else None
    ends = disc.propagated if disc is not None else propagate(setup.model, setup.layout, X,
                                                              U, sigma)
    defects = ends - X[setup.layout.interval_end]
    defect = np.abs(defects / setup.scaling.Dx)
    Xa, Xb = X[setup.point_a], X[setup.point_b]
    if providers:
        violation = np.max(np.stack([p.violation(Xa, Xb) for p in providers]), axis=0)
    else:
        violation = np.zeros(len(Xa))
    smooth = setup.cost_terms(X, U, sigma)
    w = setup.weights
    defect_penalty = float(w.virtual_control * defect.sum())
    merit = smooth + defect_penalty + w.buffer * violation.sum()
    return Evaluation(setup, X, U, sigma, float(merit), smooth, defect, violation,
                      defect_penalty, disc)


def run_scvx(
    setup: SubproblemSetup, solver: SubproblemSolver, providers: list[RowProvider],
    X: np.ndarray, U: np.ndarray, sigma: np.ndarray, settings: PlannerSettings,
    deadline: float, cold_start: bool = False,
) -> ScvxResult:
    """Iterate from the guess ``(X, U, sigma)`` until converged or out of iterations.

    Converged means: the step was accepted; the path constraints hold at the nodes; the
    path is dynamically feasible — every defect within ``defect_tolerance`` and the
    controls re-simulated from the start end within ``end_tolerance_m`` of the goal;
    and little is left to gain (small step, or small predicted decrease of the merit or
    of its smooth cost part). ``deadline`` (a ``time.perf_counter()`` value) is the
    safety net only.
    """
    sc = setup.scaling
    current = evaluate(setup, providers, X, U, sigma, linearise=True)
    tr = settings.trust_region
    radius = tr.initial_cold if cold_start else tr.initial
    if cold_start:
        tr = replace(tr, maximum=min(tr.maximum, tr.maximum_cold))
    records: list[IterationRecord] = []
    # the correction onto the dynamics may end the loop, except from a straight line (see
    # the module docstring)
    correcting = settings.correct_defects and not cold_start
    status, reason = "iteration_limit", f"not converged in {settings.max_iterations} iterations"
    log.debug("%s", TABLE_HEADER)
    for it in range(1, settings.max_iterations + 1):
        t_iteration = time.perf_counter()
        if t_iteration > deadline:
            status, reason = "time_limit", safety_net_reason(settings)
            break
        rows = stack_rows([p.pair_rows(X[setup.point_a], X[setup.point_b]) for p in providers],
                          len(setup.point_a))
        sub = setup.linearised(X, U, sigma, current.disc, rows, radius)
        try:
            point, assembly_s = solver.solve(sub)
        except SubproblemError as error:
            status, reason = "solver_error", str(error)
            break
        sol = setup.unscaled(point)
        t0 = time.perf_counter()
        candidate = evaluate(setup, providers, sol.X, sol.U, sol.sigma)
        discretise_s = time.perf_counter() - t0
        if not (math.isfinite(sol.cost) and math.isfinite(candidate.merit)):
            status, reason = "solver_error", "the subproblem's solution has a non-finite cost"
            break
        predicted = current.merit - sol.cost
        actual = current.merit - candidate.merit
        scale = max(1.0, abs(current.merit))
        ratio = actual / predicted if predicted > 1e-9 * scale else 1.0
        step = float(np.max(np.abs(sc.scale_x(sol.X) - sub.X_ref).sum(1)
                            + np.abs(sc.scale_u(sol.U) - sub.U_ref).sum(1)))
        decision = update_radius(ratio, radius, tr, step)
        smooth_gain = current.smooth - sol.smooth_cost  # predicted decrease of the smooth cost
        taken = (predicted, actual, ratio, step)  # what the iteration log records
        recovery, correction_s = "", 0.0
        if not decision.accepted:
            t0 = time.perf_counter()
            found = recover(setup, providers, current, (X, U, sigma), sol, candidate, tr,
                            radius, step, predicted, scale)
            correction_s = time.perf_counter() - t0
            if found is not None:
                recovery = found.kind
                sol = replace(sol, X=found.X, U=found.U, sigma=found.sigma)
                candidate, decision = found.evaluation, found.decision
                taken = (found.predicted, found.actual, found.ratio, found.step)
        verdict = None
        if decision.accepted:
            X, U, sigma, current = sol.X, sol.U, sol.sigma, candidate
            # judged on the subproblem's own step and predictions, also after a recovery:
            # they say how much the model sees left to gain within the radius
            t0 = time.perf_counter()
            verdict = stopping_test(setup, settings, current, X, U, sigma, step, predicted,
                                    scale, smooth_gain)
            discretise_s += time.perf_counter() - t0
            if (verdict is None and correcting and any(r.accepted for r in records)
                    and abs(smooth_gain) <= settings.correction_tolerance
                    * max(abs(current.smooth), 1e-9)
                    and current.violation.max() <= settings.violation_tolerance):
                t0 = time.perf_counter()
                corrected = corrected_onto_dynamics(setup, settings, providers, X, U, sigma,
                                                    current.disc)
                correction_s += time.perf_counter() - t0
                if corrected is not None:
                    X, U, sigma, current = corrected
                    verdict = ("converged", "converged in {it} iterations (defects corrected "
                               "onto the dynamics)")
        records.append(IterationRecord(
            it, candidate.merit, *(float(v) for v in taken[:3]),
            float(candidate.defect.max()), float(candidate.violation.max()), float(radius),
            float(taken[3]), decision.accepted, point.iterations, assembly_s, point.solve_s,
            discretise_s, time.perf_counter() - t_iteration, correction_s, recovery,
        ))
        if log.isEnabledFor(logging.DEBUG):  # the row's formatting costs ~0.1 ms
            log.debug("%s", _table_row(records[-1]))
        if verdict is None and decision.accepted and stalled(records, settings) and not (
                current.violation.max() <= settings.violation_tolerance
                and _dynamically_feasible(setup, settings, X, U, sigma, current.defect)):
            verdict = ("local_minimum", f"stalled: the merit fell by at most "
                       f"{settings.stall_fraction:.0%} over the last {settings.stall_steps} "
                       f"accepted steps, with dynamics defect "
                       f"{np.max(current.defect * sc.Dx):.2e} and constraint violation "
                       f"{current.violation.max():.2e} m (a local minimum that is not a "
                       "feasible path)")
        if verdict is not None:
            status, reason = verdict[0], verdict[1].format(it=it)
            break
        radius = decision.radius
        if trust_region_collapsed(records, radius, tr.minimum):
            status, reason = ("local_minimum", "trust region collapsed: no step improves the "
                              "merit (a local minimum of the merit that is not a feasible path)")
            break
    return ScvxResult(X, U, sigma, status, reason, tuple(records))


@dataclass(frozen=True)
class Recovery:
    """A point near a rejected step that passes the ratio test: how it was found
    (:data:`RecoveryKind`), the point, its evaluation, the predicted and actual
    decrease of the merit, their ratio, the step's length (scaled l1 norm at the node
    that moves most) and the trust-region decision."""

    kind: RecoveryKind
    X: np.ndarray
    U: np.ndarray
    sigma: np.ndarray
    evaluation: Evaluation
    predicted: float
    actual: float
    ratio: float
    step: float
    decision: Decision


def recover(setup: SubproblemSetup, providers: list[RowProvider], current: Evaluation,
            reference: tuple[np.ndarray, np.ndarray, np.ndarray], sol: SubproblemSolution,
            candidate: Evaluation, rule: TrustRegion, radius: float, step: float,
            predicted: float, scale: float) -> Recovery | None:
    """An acceptable point near the rejected step from ``reference`` to ``sol``, or None
    (the subproblem is then solved again with a smaller radius).

    First, when the step would pass but for its defects, its end moved onto the dynamics
    linearised there (:func:`~planner.correction.dynamics_correction`) and judged
    against the step's own predicted decrease: most rejected steps fail on the defects
    that the curvature of the dynamics adds, not on their cost
    (``rule.second_order_correction``). Then the step cut to ``rule.backtrack`` of its
    length: the convex model's decrease there is at least that fraction of the predicted
    one, so the ratio against it errs on the side of shrinking, and the radius is
    scheduled from the shorter step. A recovered step never grows the radius: the model
    was wrong at the subproblem's own step.
    """
    if not math.isfinite(candidate.merit):
        return None
    # only a step that its defects alone made worse can be saved by removing them
    if (rule.second_order_correction
            and candidate.merit - candidate.defect_penalty < current.merit):
        moved = dynamics_correction(setup, sol.X, sol.U, sol.sigma, candidate.disc)
        if moved is not None:
            found = _judged("corrected", setup, providers, current, moved, predicted, step,
                            radius, rule, scale)
            if found is not None:
                return found
    if rule.backtrack > 0:
        a = rule.backtrack
        X, U, sigma = reference
        moved = (X + a * (sol.X - X), U + a * (sol.U - U), sigma + a * (sol.sigma - sigma))
        return _judged("shortened", setup, providers, current, moved, a * predicted, a * step,
                       min(radius, a * step), rule, scale)
    return None


def _judged(kind: RecoveryKind, setup: SubproblemSetup, providers: list[RowProvider],
            current: Evaluation, moved: tuple[np.ndarray, np.ndarray, np.ndarray],
            predicted: float, step: float, radius: float, rule: TrustRegion, scale: float
            ) -> Recovery | None:
    """``moved`` as a :class:`Recovery` if the ratio test accepts it, else None."""
    judged = evaluate(setup, providers, *moved)
    if not judged.merit < current.merit:  # also refuses NaN
        return None
    actual = current.merit - judged.merit
    ratio = actual / predicted if predicted > 1e-9 * scale else 1.0
    decision = update_radius(ratio, radius, rule, step)
    if not decision.accepted:
        return None
    decision = replace(decision, radius=min(decision.radius, radius))
    return Recovery(kind, *moved, judged, predicted, actual, ratio, step, decision)


def corrected_onto_dynamics(setup: SubproblemSetup, settings: PlannerSettings,
                            providers: list[RowProvider], X: np.ndarray, U: np.ndarray,
                            sigma: np.ndarray, disc: Discretisation
                            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, Evaluation] | None:
    """The path moved onto the dynamics (:func:`dynamics_correction`) and its
    evaluation, if it is clear at the nodes and dynamically feasible; else None."""
    moved = dynamics_correction(setup, X, U, sigma, disc)
    if moved is None:
        return None
    judged = evaluate(setup, providers, *moved)
    if (judged.violation.max() <= settings.violation_tolerance
            and _dynamically_feasible(setup, settings, *moved, judged.defect)):
        return (*moved, judged)
    return None


def _dynamically_feasible(setup: SubproblemSetup, settings: PlannerSettings, X: np.ndarray,
                          U: np.ndarray, sigma: np.ndarray, defect: np.ndarray) -> bool:
    """Every defect within tolerance, and the controls re-simulated from the start end
    within ``end_tolerance_m`` of the last node."""
    Dx = setup.scaling.Dx
    if np.max(defect * Dx[None, :]) > settings.defect_tolerance:
        return False
    end = setup.model.rollout(setup.layout, X[0], U, sigma, settings.dense_step_m).states[-1]
    return bool(np.hypot(*(end[:2] - X[-1, :2])) <= settings.end_tolerance_m
                and np.all(np.abs(end[2:] - X[-1, 2:]) <= settings.end_tolerance_m))


def little_to_gain(settings: PlannerSettings, current: Evaluation, step: float,
                   predicted: float, scale: float, smooth_gain: float) -> bool:
    """A small step, or a small predicted decrease of the merit or of its smooth part."""
    return (step <= settings.step_tolerance
            or predicted <= settings.cost_tolerance * scale
            or abs(smooth_gain) <= settings.cost_tolerance * max(abs(current.smooth), 1e-9))


def stationary(settings: PlannerSettings, predicted: float, scale: float) -> bool:
    """The subproblem predicts (almost) no decrease of the merit: SCvx has stopped."""
    return predicted <= settings.stationary_tolerance * scale


def stalled(records: list[IterationRecord], settings: PlannerSettings) -> bool:
    """The merit fell by at most ``stall_fraction`` of itself over the last
    ``stall_steps`` accepted steps (0 steps: never)."""
    merits = [r.merit for r in records if r.accepted]
    steps = settings.stall_steps
    if steps == 0 or len(merits) <= steps:
        return False
    before, now = merits[-steps - 1], merits[-1]
    return before - now <= settings.stall_fraction * abs(before)


def trust_region_collapsed(records: list[IterationRecord], radius: float,
                           floor: float) -> bool:
    """The last two steps were rejected at the smallest radius, and it stays there."""
    return (len(records) >= 2 and not records[-1].accepted and not records[-2].accepted
            and records[-2].trust_radius <= floor and radius <= floor)


def stopping_test(setup: SubproblemSetup, settings: PlannerSettings, current: Evaluation,
                  X: np.ndarray, U: np.ndarray, sigma: np.ndarray, step: float,
                  predicted: float, scale: float, smooth_gain: float) -> tuple[str, str] | None:
    """After an accepted step: ``(status, reason)`` to stop with, or None to go on.

    Converged when little is left to gain and the path is feasible (clear at the nodes
    and dynamically feasible); converged too when stationary with every defect within
    tolerance (the re-simulated end may then miss ``end_tolerance_m``); stalled when
    stationary otherwise.
    """
    Dx = setup.scaling.Dx
    clear = current.violation.max() <= settings.violation_tolerance
    if (little_to_gain(settings, current, step, predicted, scale, smooth_gain) and clear
            and _dynamically_feasible(setup, settings, X, U, sigma, current.defect)):
        return "converged", "converged in {it} iterations"
    if not stationary(settings, predicted, scale):
        return None
    if clear and np.max(current.defect * Dx[None, :]) <= settings.defect_tolerance:
        return "converged", ("converged in {it} iterations (stationary; re-simulated end "
                             "error above end_tolerance_m)")
    return "local_minimum", (f"stalled with dynamics defect {np.max(current.defect * Dx):.2e} "
                             f"and constraint violation {current.violation.max():.2e} m: a "
                             "local minimum that is not a feasible path")


#: The iteration table logged at DEBUG (``python -m planner -v plan ...``).
TABLE_HEADER = (" it      merit  predicted     actual  ratio   defect violation  radius"
                "    step  acc  ipm  solve ms")


#: The iteration table's "acc" column for an accepted step, by its recovery.
ACCEPTED: dict[str, str] = {"": "yes", "corrected": "cor", "shortened": "cut"}


def _table_row(r: IterationRecord) -> str:
    return (f"{r.iteration:3d} {r.merit:10.4g} {r.predicted:10.3g} {r.actual:10.3g} "
            f"{r.ratio:6.3f} {r.defect:8.1e} {r.violation:9.1e} {r.trust_radius:7.3g} "
            f"{r.step:7.3g} {ACCEPTED[r.recovery] if r.accepted else ' no'} "
            f"{r.solver_iterations:4d} {r.solve_s * 1e3:9.2f}")


def safety_net_reason(settings: PlannerSettings) -> str:
    return (f"safety net fired: the time budget of {settings.time_budget_s} s was spent "
            "(this result depends on the machine's speed; raise time_budget_s)")
