"""The planning call: Scenario + PlannerSettings -> Plan.

A plan is decided by iterations, attempts and convergence tests alone: the same
scenario and settings give the same plan, bit for bit, whatever the machine load and
whatever the same ``Planner`` planned before. ``time_budget_s`` is a safety net; when
it fires, the status (``"time_limit"``) says so. A call never raises from solver
internals. ``plan()`` is the one-shot convenience; a ``Planner`` only keeps cvxpy's
compiled problems when that backend is chosen.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import replace

import numpy as np
import shapely

from park_env.geometry import CollisionChecker
from park_env.kinematics import wrap_angle
from park_env.scenario import Scenario, ScenarioError
from planner.backend import SubproblemSolver
from planner.constraints import KeepOutZones, PaperReverseTrigger, WorkspaceBounds, body_points
from planner.constraints.rows import RowProvider
from planner.discretisation import Layout
from planner.lifting import lift_guess
from planner.limits import check_limits
from planner.model import CarModel, RateLimitedCar, car_model
from planner.result import Plan, Timings, count_cusps, resimulate
from planner.scvx import ScvxResult, run_scvx, safety_net_reason
from planner.search import FastCollisionChecker, search_route
from planner.settings import MAX_NODES_PER_SECTION, MAX_SECTIONS, PlannerSettings
from planner.subproblem import SubproblemSetup
from planner.warm_start import (
    Guess,
    clear_reeds_shepp_route,
    direction_candidates,
    linear_guess,
    reeds_shepp_guesses,
    route_guess,
)

log = logging.getLogger(__name__)


class NoRouteError(Exception):
    """The global search proved, at its finest resolution, that no route exists."""


def _unreachable_reason(scenario: Scenario) -> str | None:
    """A reason if start and goal lie in different free regions (even for a point)."""
    if not scenario.obstacles:
        return None
    obstacles = shapely.union_all([shapely.Polygon(p) for p in scenario.obstacles])
    if scenario.bounds is not None:
        region = shapely.box(*scenario.bounds)
    else:  # a box 10 m around the obstacles, the start and the goal
        xs = [obstacles.bounds[0], obstacles.bounds[2], scenario.start[0], scenario.goal[0]]
        ys = [obstacles.bounds[1], obstacles.bounds[3], scenario.start[1], scenario.goal[1]]
        region = shapely.box(min(xs) - 10.0, min(ys) - 10.0, max(xs) + 10.0, max(ys) + 10.0)
    free = region.difference(obstacles)
    start, goal = shapely.Point(scenario.start[:2]), shapely.Point(scenario.goal[:2])
    for part in shapely.get_parts(free):
        if part.covers(start):
            if part.covers(goal):
                return None
            return "goal unreachable: it is enclosed, cut off from the start"
    return None


#: The margin kept from obstacles is at most this share of the start's and the goal's
#: clearance: both poses are fixed, so a margin above their clearance could never be met.
ENDPOINT_MARGIN_SHARE = 0.5


def endpoint_margin(margin: float, endpoint_clearance: float) -> float:
    """``margin`` (m), or less where the start or the goal is closer than that to an
    obstacle or bound (``endpoint_clearance``, m): then ``ENDPOINT_MARGIN_SHARE`` of that
    clearance. A start 16 mm from a parked car, under the default 20 mm margin, left every
    attempt a violation of 3.5 mm at the first node that no step could remove (a local
    minimum, each time)."""
    if endpoint_clearance >= margin:
        return margin
    return ENDPOINT_MARGIN_SHARE * endpoint_clearance


class Planner:
    """Plans parking manoeuvres by SCvx (see the module docstring)."""

    def __init__(self, settings: PlannerSettings | None = None) -> None:
        self.settings = settings or PlannerSettings()
        self._solvers: dict[tuple[str, str, bool], SubproblemSolver] = {}

    def _solver(self, settings: PlannerSettings) -> SubproblemSolver:
        """The subproblem solver of these settings (cvxpy's compiled problems are kept)."""
        key = (settings.backend, settings.solver, settings.lazy_rows)
        if key not in self._solvers:
            self._solvers[key] = SubproblemSolver(*key)
        return self._solvers[key]

    # ------------------------------------------------------------------ public
    def plan(self, scenario: Scenario, settings: PlannerSettings | None = None) -> Plan:
        settings = settings or self.settings
        t_start = time.perf_counter()
        try:
            scenario.validate()
        except ScenarioError as error:
            return Plan("bad_input", str(error), scenario.name,
                        timings=Timings(total_s=time.perf_counter() - t_start))
        if (settings.obstacle_form == "paper_trigger"
                and not PaperReverseTrigger().describes(scenario)):
            return Plan("bad_input", "obstacle_form 'paper_trigger' encodes the paper's reverse "
                        "parking layout (point model, a 2 m x 2 m gap at x = 0); use 'keepout' "
                        "for other scenes", scenario.name,
                        timings=Timings(total_s=time.perf_counter() - t_start))
        reason = _unreachable_reason(scenario)
        if reason is not None:
            return Plan("infeasible", reason, scenario.name,
                        timings=Timings(total_s=time.perf_counter() - t_start))
        deadline = t_start + settings.time_budget_s
        return self._plan_attempts(scenario, settings, t_start, deadline)

    # ------------------------------------------------------------------ internals
    def _guesses(self, scenario: Scenario, settings: PlannerSettings, layout: Layout,
                 checker: FastCollisionChecker, notes: list[str]):
        """Yield (init name, Guess) in the order to try them.

        With ``init="rs"``: the shortest clear Reeds-Shepp word if there is one, else the
        route of the global search (Hybrid A*); then Reeds-Shepp detours and other gear
        patterns; then straight lines, except after a global search that found no route
        (unless ``linear_fallback``). A search that proves there is no route at its
        finest resolution raises :class:`NoRouteError`; one that ends without a route
        otherwise says why in ``notes``. With ``settings.first_direction`` every guess
        begins in that gear (and the proof is of no route that begins in it).
        """
        start, goal = np.array(scenario.start), np.array(scenario.goal)
        vehicle = scenario.vehicle
        first = settings.first_direction

        def begins_right(directions: tuple[int, ...]) -> bool:
            return first in (None, directions[0])

        if settings.directions is not None:
            patterns = [settings.directions]
        else:
            patterns = [p for p in direction_candidates(start, goal, settings.sections)
                        if begins_right(p)][:4]
        tried: set[tuple[int, ...]] = set()
        searched_in_vain = False  # the global search ran and found no route

        def wanted(guess: Guess) -> bool:
            ok = (guess.directions not in tried and begins_right(guess.directions)
                  and (settings.directions is None or guess.directions == settings.directions))
            tried.add(guess.directions)
            return ok

        if settings.init == "rs":
            R = vehicle.min_turning_radius
            # Reeds-Shepp words: a few hundred poses at once, which the exact checker
            # answers faster than the search's distance field can be built
            direct = clear_reeds_shepp_route(start, goal, R, checker.exact.collides,
                                             settings.max_sections, first_direction=first)
            if direct is None and scenario.obstacles:
                found = search_route(scenario, settings.search, settings.search_levels,
                                     checker, first_direction=first)
                log.info("global search: %s (%s)", found.status, found.reason)
                if found.status == "exhausted":
                    gear = "" if first is None else \
                        f" that begins {'forward' if first > 0 else 'in reverse'}"
                    raise NoRouteError(f"no route{gear}: the global search {found.reason}")
                if found.route is None:
                    notes.append(f"the global search found no route ({found.reason})")
                    searched_in_vain = True
                direct = found.route
                init = "search"
            else:
                init = "rs"
            if direct is not None and len(direct.groups) <= MAX_SECTIONS:
                guess = route_guess(Layout.uniform(max(layout.sections, len(direct.groups)),
                                                   settings.nodes_per_section), direct,
                                    start, goal, R, vehicle.max_speed)
                if wanted(guess):
                    yield init, guess
            for guess in reeds_shepp_guesses(layout, start, goal, R, vehicle.max_speed,
                                             checker.exact.collides,
                                             max_sections=settings.max_sections,
                                             car_length=vehicle.length,
                                             first_direction=first):
                if wanted(guess):
                    yield "rs", guess
            if searched_in_vain and tried and not settings.linear_fallback:
                return
        for pattern in patterns:
            if pattern not in tried:
                yield "linear", linear_guess(layout, start, goal, pattern, vehicle.max_speed)

    def _providers(self, scenario: Scenario, settings: PlannerSettings,
                   margin: float) -> list[RowProvider]:
        if settings.obstacle_form == "paper_trigger":
            body = body_points(scenario)
            return [WorkspaceBounds(scenario.bounds, body, margin),
                    PaperReverseTrigger(margin=margin)]
        return [KeepOutZones(scenario, margin, settings.obstacle_slots)]

    def _solve(self, model: CarModel, scenario: Scenario, settings: PlannerSettings,
               guess: Guess, margin: float, deadline: float,
               cold: bool) -> tuple[ScvxResult, float]:
        """One SCvx run from ``guess`` (on its layout); also the seconds spent compiling
        (cvxpy only)."""
        layout = guess.layout
        providers = self._providers(scenario, settings, margin)
        vehicle = scenario.vehicle
        box = scenario.bounds or _box_around(scenario, guess)
        nominal = max(float(np.mean(guess.sigma)), 0.5)
        setup = SubproblemSetup.for_guess(
            model, layout, vehicle, box, np.array(scenario.start), guess.goal,
            guess.directions, nominal, settings.max_duration_s, settings.weights,
            settings.trust_norm, settings.steer_continuous, settings.prune_rows)
        X, U = setup.clip(guess.X, guess.U, guess.sigma)
        solver = self._solver(settings)
        built = solver.build_s
        result = run_scvx(setup, solver, providers, X, U, guess.sigma, settings, deadline,
                          cold_start=cold)
        if result.status == "solver_error" and not result.iterations:
            # the first subproblem had no answer: a guess just outside the rows between
            # nodes may leave it no feasible point within the trust region (kerb-side
            # gaps, the steering at full lock), so solve it from inside them all
            inside = setup.clip(X, U, guess.sigma, exact=True)
            if not all(np.array_equal(new, old) for new, old in zip(inside, (X, U),
                                                                     strict=True)):
                log.info("first subproblem failed (%s); again from the guess clipped "
                         "inside the rows between nodes", result.reason)
                result = run_scvx(setup, solver, providers, *inside, guess.sigma, settings,
                                  deadline, cold_start=cold)
        return result, solver.build_s - built

    def _plan_attempts(self, scenario: Scenario, settings: PlannerSettings, t_start: float,
                       deadline: float) -> Plan:
        checker = CollisionChecker(scenario)
        fast = FastCollisionChecker(scenario, checker, settings.search.field_resolution_m)
        model = car_model(settings.model, scenario.vehicle, settings.obstacle_form)
        layout = Layout.uniform(settings.sections, settings.nodes_per_section)
        best: Plan | None = None
        attempts = 0
        totals = {"build": 0.0, "assembly": 0.0, "disc": 0.0, "solve": 0.0, "iterations": 0}
        fired = False
        notes: list[str] = []
        guesses = self._guesses(scenario, settings, layout, fast, notes)
        endpoint_clearance = float(np.min(checker.clearance(
            np.array([scenario.start, scenario.goal]))))
        if endpoint_clearance < settings.margin:
            log.info("margin %.3f m cut to %.3f m: the start or the goal is %.3f m from an "
                     "obstacle", settings.margin,
                     endpoint_margin(settings.margin, endpoint_clearance), endpoint_clearance)
        while True:
            try:
                init, guess = next(guesses)
            except StopIteration:
                break
            except NoRouteError as proof:
                return Plan("infeasible", str(proof), scenario.name,
                            timings=Timings(total_s=time.perf_counter() - t_start))
            if time.perf_counter() > deadline:
                fired = True
                break
            layouts = [guess.layout.section_nodes]
            if scenario.collision_model == "footprint":
                layouts = _layout_tries(guess, settings, checker.clearance(guess.X[:, :3]))
            for tried, nodes in enumerate(layouts):
                if tried and time.perf_counter() > deadline:
                    fired = True
                    break
                trial = guess
                if nodes != guess.layout.section_nodes:
                    trial = _refine(guess.X, guess.U, guess.sigma, guess, Layout(nodes))
                trial = _for_model(model, trial, scenario)
                plan, trial, solved_margin, attempts, cut = self._solve_with_repairs(
                    model, scenario, settings, trial, init, checker, endpoint_clearance,
                    attempts, totals, t_start, deadline)
                fired = fired or cut
                if plan.converged:
                    if settings.polish:
                        plan = self._polish(model, scenario, settings, plan, trial,
                                            solved_margin, checker, deadline, totals,
                                            t_start)
                    return plan
                if best is None or _rank(plan) > _rank(best):
                    best = plan
        if best is None:
            return Plan("time_limit", safety_net_reason(settings), scenario.name,
                        timings=Timings(total_s=time.perf_counter() - t_start))
        if notes:
            best = replace(best, reason="; ".join([best.reason, *notes]))
        if fired and best.status != "time_limit":
            best = replace(best, status="time_limit",
                           reason=f"{safety_net_reason(settings)}; best attempt: {best.status}"
                                  f" ({best.reason})")
        # the best attempt was stamped when it finished; the call went on after it
        return replace(best, total_iterations=int(totals["iterations"]),
                       timings=replace(best.timings, total_s=time.perf_counter() - t_start))

    def _solve_with_repairs(self, model: CarModel, scenario: Scenario,
                            settings: PlannerSettings, guess: Guess, init: str,
                            checker: CollisionChecker, endpoint_clearance: float,
                            attempts: int, totals: dict[str, float], t_start: float,
                            deadline: float) -> tuple[Plan, Guess, float, int, bool]:
        """SCvx from ``guess``, repaired while its dense path collides: the last plan, the
        guess and margin (m) it was solved from, the attempts counted so far, and whether
        the deadline cut the repairs short. Every margin is capped by
        :func:`endpoint_margin` (``endpoint_clearance``: the start's and goal's, m)."""
        margin = endpoint_margin(settings.margin, endpoint_clearance)
        plan: Plan | None = None
        cut = False
        for repair in range(settings.repair_attempts + 1):
            attempts += 1
            cold = init == "linear" and repair == 0
            result, build_s = self._solve(model, scenario, settings, guess, margin,
                                          deadline, cold)
            _add_times(totals, result, build_s)
            plan = self._finish(model, scenario, settings, result, guess, init,
                                checker, attempts, totals, t_start)
            log.info("attempt %d (%s, directions %s, %s car, nodes %s): %s — %s",
                     attempts, init, guess.directions, model.name,
                     guess.layout.section_nodes, plan.status, plan.reason)
            if plan.status != "collision" or repair == settings.repair_attempts:
                break
            if time.perf_counter() > deadline:
                cut = True
                break
            # Repair: the path is clear at nodes but not between them. Widen the
            # margin first (cheap), then also add nodes; warm-start from this result.
            margin = endpoint_margin(
                settings.repair_margin_growth * margin + settings.repair_margin_step_m,
                endpoint_clearance)
            nodes = guess.layout.section_nodes
            if repair >= 1:
                nodes = tuple(_rounded_node_count(int(k * settings.repair_node_growth))
                              for k in nodes)
            guess = _refine(result.X, result.U, result.sigma, guess, Layout(nodes))
        assert plan is not None  # the first solve always runs
        return plan, guess, margin, attempts, cut

    def _polish(self, model: CarModel, scenario: Scenario, settings: PlannerSettings,
                plan: Plan, guess: Guess, margin: float, checker: CollisionChecker,
                deadline: float, totals: dict[str, float], t_start: float) -> Plan:
        """``plan`` (solved from ``guess`` with ``margin``, m) solved once more from itself
        with ``settings.polish`` times the nodes per section (see
        ``PlannerSettings.polish``); the shorter converged plan."""
        assert plan.X is not None and plan.U is not None and plan.sigma is not None
        nodes = tuple(min(math.ceil(k * settings.polish), MAX_NODES_PER_SECTION)
                      for k in guess.layout.section_nodes)
        if sum(nodes) > settings.polish_max_nodes:
            return plan
        spent = f"; not polished: {safety_net_reason(settings)}"
        if time.perf_counter() > deadline:
            return replace(plan, reason=plan.reason + spent)
        finer = _refine(plan.X, plan.U, plan.sigma, guess, Layout(nodes))
        result, build_s = self._solve(model, scenario, settings, finer, margin, deadline,
                                      cold=False)
        _add_times(totals, result, build_s)
        polished = self._finish(model, scenario, settings, result, finer, plan.init, checker,
                                plan.attempts + 1, totals, t_start)
        log.info("polish (nodes %s): %s, %.3f m against %.3f m", nodes, polished.status,
                 polished.path_length_m, plan.path_length_m)
        if polished.converged and polished.path_length_m < plan.path_length_m:
            return replace(polished, iterations=plan.iterations + polished.iterations)
        reason = plan.reason + (spent if polished.status == "time_limit" else "")
        return replace(plan, reason=reason, attempts=plan.attempts + 1,
                       total_iterations=polished.total_iterations, timings=polished.timings)

    def _finish(self, model: CarModel, scenario: Scenario, settings: PlannerSettings,
                result: ScvxResult, guess: Guess, init: str,
                checker: CollisionChecker, attempts: int, totals: dict[str, float],
                t_start: float) -> Plan:
        layout = guess.layout
        traj = resimulate(model, layout, _start_state(model, scenario, result.X), result.U,
                          result.sigma, scenario, settings.dense_step_m)
        poses = traj.poses
        sampled = checker.clearance(poses)
        collides = checker.path_collides(poses, sampled)  # between the samples too
        clearance = float(np.min(sampled))
        end = poses[-1]
        goal_error = float(np.hypot(end[0] - scenario.goal[0], end[1] - scenario.goal[1]))
        heading_error = float(abs(wrap_angle(end[2] - scenario.goal[2])))
        limits = check_limits(traj.t, traj.v, traj.steer, scenario.vehicle)
        broken = [name for name in limits.violations if name in model.limits_kept]
        status, reason = result.status, result.reason
        if status == "converged" and collides.any():
            status = "collision"
            first = int(np.argmax(collides))
            reason = (f"nodes are clear but the dense re-simulation collides at t = "
                      f"{traj.t[first]:.2f} s ({int(collides.sum())} samples)")
        elif status == "converged" and broken:
            status = "limit_violation"
            reason = ("nodes are within the limits but the dense re-simulation exceeds "
                      + ", ".join(f"{name} ({getattr(limits, name):.3g} > "
                                  f"{getattr(scenario.vehicle, name):.3g})" for name in broken))
        lengths = np.hypot(np.diff(traj.x), np.diff(traj.y))
        return Plan(
            status=status, reason=reason, scenario_name=scenario.name,
            X=result.X, U=result.U, sigma=result.sigma, directions=guess.directions,
            section_nodes=layout.section_nodes, init=init,
            trajectory=traj, iterations=result.iterations, attempts=attempts,
            total_iterations=int(totals["iterations"]),
            timings=Timings(totals["build"], totals["assembly"], totals["disc"], totals["solve"],
                            time.perf_counter() - t_start),
            path_length_m=float(lengths.sum()), cusps=count_cusps(traj),
            min_clearance_m=clearance, collision_free=not bool(collides.any()),
            goal_error_m=goal_error, goal_heading_error_rad=heading_error,
            model=model.name, limits=limits,
        )


def _add_times(totals: dict[str, float], result: ScvxResult, build_s: float) -> None:
    """Add one SCvx run's compile time, per-iteration times (s) and iterations to
    ``totals``."""
    totals["build"] += build_s
    totals["iterations"] += len(result.iterations)
    for r in result.iterations:
        totals["assembly"] += r.assembly_s
        totals["disc"] += r.discretise_s
        totals["solve"] += r.solve_s


def _start_state(model: CarModel, scenario: Scenario, X: np.ndarray) -> np.ndarray:
    """The state the dense re-simulation starts from: the scenario's start pose, the
    model's resting entries at exactly zero, any other state as the first node has it."""
    start = np.array(X[0], dtype=float)
    start[:3] = scenario.start
    for kind, index in (*model.rest, *model.rest_at_start):
        if kind == "x":
            start[index] = 0.0
    return start


def _for_model(model: CarModel, guess: Guess, scenario: Scenario) -> Guess:
    """A warm start (always the kinematic car's, X (N, 3)) in ``model``'s states and
    controls, with as many nodes.

    The lifted guess is re-timed, so its nodes bunch where the car is slow or stands to
    steer and spread where it cruises. Choosing the node count from the largest step
    instead of the mean (no collision repairs in 60 bay and kerb plans instead of 11)
    cost more time in the larger subproblems than the repairs do: the count stays."""
    if isinstance(model, RateLimitedCar) and guess.X.shape[1] == 3:
        return lift_guess(guess, scenario.vehicle)
    return guess


def _rank(plan: Plan) -> tuple[int, float]:
    order = {"converged": 3, "collision": 2, "limit_violation": 2}
    last = plan.iterations[-1] if plan.iterations else None
    return order.get(plan.status, 0), -(last.defect + last.violation) if last else -math.inf


def _box_around(scenario: Scenario, guess: Guess) -> tuple[float, float, float, float]:
    pts = np.vstack([guess.X[:, :2], np.array(scenario.start)[None, :2]])
    lo, hi = pts.min(0) - 5.0, pts.max(0) + 5.0
    return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))


def _refine(X: np.ndarray, U: np.ndarray, sigma: np.ndarray, guess: Guess,
            layout: Layout) -> Guess:
    """Nodes re-interpolated in normalised time, each section of ``guess`` onto its
    count of nodes in ``layout`` (the same layout: the nodes as they are)."""
    if layout == guess.layout:
        return Guess(X.copy(), U.copy(), sigma.copy(), guess.directions, guess.goal, layout)
    Xs, Us = [], []
    for Xs_in, Us_in, K in zip(guess.layout.split(X), guess.layout.split(U),
                               layout.section_nodes, strict=True):
        t0, t1 = np.linspace(0, 1, len(Xs_in)), np.linspace(0, 1, K)
        Xs.append(np.stack([np.interp(t1, t0, x) for x in Xs_in.T], 1))
        Us.append(np.stack([np.interp(t1, t0, u) for u in Us_in.T], 1))
    return Guess(np.concatenate(Xs), np.concatenate(Us), sigma.copy(), guess.directions,
                 guess.goal, layout)


#: Node counts per section that the planner rounds up to, so that few subproblem shapes
#: occur (the cvxpy backend compiles one problem per shape).
NODE_COUNTS = (12, 18, 24)


def _rounded_node_count(needed: int) -> int:
    """``needed`` rounded up to NODE_COUNTS (beyond them: as is), at most
    MAX_NODES_PER_SECTION."""
    return min(next((k for k in NODE_COUNTS if k >= needed), needed), MAX_NODES_PER_SECTION)


def _layout_tries(guess: Guess, settings: PlannerSettings,
                  clearance: np.ndarray) -> list[tuple[int, ...]]:
    """Nodes per section to solve ``guess`` with, in order: sections sharing at most
    ``shared_nodes_first`` nodes, then (if that differs) at most ``shared_nodes_max``."""
    lean = _section_nodes(guess, settings, clearance,
                          min(settings.shared_nodes_first, settings.shared_nodes_max))
    full = _section_nodes(guess, settings, clearance, settings.shared_nodes_max)
    return [lean] if lean == full else [lean, full]


def _section_nodes(guess: Guess, settings: PlannerSettings, clearance: np.ndarray,
                   shared_max: int) -> tuple[int, ...]:
    """Nodes in each section of ``guess``, whose nodes have ``clearance`` (m).

    Constraints hold at nodes only; a whole car moving far between two nodes can cut an
    obstacle's corner. So nodes lie at most ``node_spacing_m`` apart along the guess,
    and ``tight_node_spacing_m`` in a section that passes closer than
    ``tight_clearance_m`` to an obstacle (unless that makes more than
    ``tight_max_nodes`` in all). Every section gets at least ``nodes_per_section``,
    and as many as the section that needs the most up to ``shared_max``.
    """
    sections = guess.layout.split(guess.X[:, :2])
    lengths = [float(np.hypot(*np.diff(p, axis=0).T).sum()) for p in sections]
    close = [float(c.min()) < settings.tight_clearance_m
             for c in guess.layout.split(clearance)]

    def counts(spacing: list[float]) -> tuple[int, ...]:
        needed = [max(math.ceil(length / s) + 1, settings.nodes_per_section)
                  for length, s in zip(lengths, spacing, strict=True)]
        floor = min(_rounded_node_count(max(needed)), shared_max)
        return tuple(_rounded_node_count(max(k, floor)) for k in needed)

    tight = counts([settings.tight_node_spacing_m if c else settings.node_spacing_m
                    for c in close])
    if sum(tight) <= settings.tight_max_nodes:
        return tight
    return counts([settings.node_spacing_m] * len(lengths))


def plan(scenario: Scenario, settings: PlannerSettings | None = None) -> Plan:
    """Plan one manoeuvre with a fresh ``Planner`` (as fast as a kept one, unless the
    cvxpy backend is chosen, whose compiled problems a kept ``Planner`` reuses)."""
    return Planner(settings).plan(scenario)
