"""The planner's settings record: one frozen dataclass, every knob with its unit."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Literal

from planner.search.hybrid_astar import SearchSettings

Init = Literal["linear", "rs"]
Backend = Literal["direct", "cvxpy"]
Solver = Literal["clarabel", "qoco", "ecos"]
TrustNorm = Literal["l1", "inf"]
ObstacleForm = Literal["keepout", "paper_trigger"]
ModelChoice = Literal["auto", "kinematic", "rate_limited"]


#: Most sections and nodes per section a plan may have: far beyond any manoeuvre (a
#: section per gear change, nodes every few decimetres), and a bound on the memory a
#: subproblem takes.
MAX_SECTIONS = 12
MAX_NODES_PER_SECTION = 200


@dataclass(frozen=True)
class CostWeights:
    """Weights of the paper's cost terms (eq. 'parking_cost'), on scaled variables.

    Attributes:
        duration: on the sum of section durations sigma (per scaled second).
        virtual_control: l1 penalty on the virtual control nu (dynamics defects).
        jerk: on the 2-norm of control differences along each section.
        length: on the path length, the sum of node-to-node distances (per metre).
        buffer: l1 penalty on the virtual buffer that relaxes obstacle and bound rows.
    """

    duration: float = 0.01
    virtual_control: float = 1e3
    jerk: float = 0.01
    length: float = 1.0
    buffer: float = 1e3


@dataclass(frozen=True)
class TrustRegion:
    """Mao et al.'s accept/reject schedule on the ratio of actual to predicted decrease.

    Attributes:
        initial: starting trust radius (l1 norm of the scaled step at one node) from a
            warm start; initial_cold: from the straight-line guess, which is far off.
        minimum / maximum: the radius never leaves this range.
        maximum_cold: from the straight-line guess the radius never grows above this.
            The first cold step's ratio is ~1 (the guess's defects are nearly linear
            about it), and doubling the radius then overshoots: the second step was
            rejected in nearly every straight-line plan of the paper's scenes.
        reject_below: ratio below which the step is rejected (rho_0).
        shrink_below: ratio below which an accepted step shrinks the radius (rho_1).
        grow_above: ratio above which the radius grows (rho_2).
        shrink: divisor applied when shrinking; grow: factor applied when growing.
    """

    initial: float = 0.1
    initial_cold: float = 1.0
    minimum: float = 1e-3
    maximum: float = 4.0
    maximum_cold: float = 1.0
    reject_below: float = 0.0
    shrink_below: float = 0.25
    grow_above: float = 0.9
    shrink: float = 2.0
    grow: float = 2.0


@dataclass(frozen=True)
class PlannerSettings:
    """Everything that shapes a planning call.

    Attributes:
        sections: number of curve sections stitched at joins (cusps happen at joins).
        max_sections: a warm start whose gear pattern needs more sections gets them, up
            to this many.
        nodes_per_section: discretisation nodes in each section (K), at least.
        node_spacing_m: for the whole-car model, sections get more nodes (up to 24) so
            that nodes of the first guess lie at most this far apart (m).
        tight_node_spacing_m, tight_clearance_m, tight_max_nodes: ... and at most
            ``tight_node_spacing_m`` apart when the guess passes closer than
            ``tight_clearance_m`` to an obstacle (m), unless that makes more than
            ``tight_max_nodes`` nodes in all. Each interval's body must keep to one side
            of a line at both its ends, which is conservative for a car turning between
            distant nodes in a tight gap.
        init: ``"linear"`` (the paper: straight-line states, zero controls) or ``"rs"``
            (warm start on a route that also fixes each section's driving direction: the
            shortest clear Reeds-Shepp word, else the global search's route).
        search: the global search's lattice and costs; search_levels: lattices tried,
            each twice as fine as the last, before the search gives up. A searched route
            gets a section per gear run, up to MAX_SECTIONS.
        directions: driving direction per section (+1 forward, -1 reverse); ``None``
            chooses it (from the Reeds-Shepp gear pattern, or by trying a few patterns).
        backend: ``"direct"`` (the subproblem assembled with numpy and handed to the
            solver's own API; no compilation) or ``"cvxpy"`` (the cvxpy specification,
            compiled once per problem shape; seconds per new shape).
        solver: ``"clarabel"`` (default), ``"qoco"`` or ``"ecos"`` (the paper's solver).
        trust_norm: the hard trust region, ``"l1"`` per node over its state, control and
            section duration, or ``"inf"`` (a box on every scaled entry).
        prune_rows: leave out of each subproblem the path rows and bounds that its trust
            region keeps from binding (exact: the optimum is the same; fewer rows).
        obstacle_form: ``"keepout"`` (compound-trigger keep-out zones of any polygon) or
            ``"paper_trigger"`` (the paper's reverse-parking trigger, its scene only).
        model: the car model (:mod:`planner.model`): ``"kinematic"`` (speed and
            curvature as controls, no acceleration or steering-rate limit),
            ``"rate_limited"`` (speed and steering as states, acceleration and steering
            rate as bounded controls), or ``"auto"``: rate-limited whenever the vehicle
            has a ``max_steer_rate``, except with the paper's trigger.
        weights: cost weights; trust_region: the radius schedule.
        max_iterations: SCvx iterations per attempt (no converged plan of the 200-seed
            bench needed more than 21; an attempt still going at 30 is crawling in a
            poor local minimum, and the next attempt does better). Iterations, attempts
            and the convergence tests decide the plan, never wall time.
        time_budget_s: a safety net (s): if a call runs this long it stops with status
            ``"time_limit"`` and says so. Generous, so that it never fires on a healthy
            machine; a plan stopped by it depends on the machine's speed.
        defect_tolerance: converged only when every dynamics defect is below it (m, rad).
        end_tolerance_m: ... and the re-simulated controls end this close to the goal
            (m, and rad for the heading).
        violation_tolerance: largest allowed obstacle / bound violation at nodes (m).
        step_tolerance: converged when the largest scaled node step is below it.
        cost_tolerance: ... or when the predicted merit decrease is below this fraction.
        stationary_tolerance: a step whose predicted merit decrease is below this
            fraction of the merit is stationary: the loop stops there, converged when the
            path is feasible at the nodes, stalled otherwise.
        margin: clearance kept from obstacles at nodes (m), on top of exact geometry.
        obstacle_slots: convex obstacle pieces (walls included) considered per node,
            nearest first.
        steer_continuous: also require equal steering at joins (the paper's demo option).
        max_duration_s: upper bound on each section's duration (s).
        dense_step_m: spacing of the dense re-simulated trajectory (m of travel).
        repair_attempts: re-solves with more margin / nodes when the dense check fails.
        repair_margin_growth, repair_margin_step_m: each repair keeps
            ``growth * margin + step`` (m) from obstacles at the nodes.
        repair_node_growth: from the second repair on, sections also get this many times
            the nodes (rounded down, then up to the next of the planner's node counts).
    """

    sections: int = 3
    max_sections: int = 5
    nodes_per_section: int = 12
    node_spacing_m: float = 0.5
    tight_node_spacing_m: float = 0.25
    tight_clearance_m: float = 0.15
    tight_max_nodes: int = 400
    init: Init = "rs"
    search: SearchSettings = field(default_factory=SearchSettings)
    search_levels: int = 2
    directions: tuple[int, ...] | None = None
    backend: Backend = "direct"
    solver: Solver = "clarabel"
    trust_norm: TrustNorm = "l1"
    prune_rows: bool = True
    obstacle_form: ObstacleForm = "keepout"
    model: ModelChoice = "auto"
    weights: CostWeights = field(default_factory=CostWeights)
    trust_region: TrustRegion = field(default_factory=TrustRegion)
    max_iterations: int = 30
    time_budget_s: float = 60.0
    defect_tolerance: float = 2e-3
    end_tolerance_m: float = 3e-3
    violation_tolerance: float = 1e-3
    step_tolerance: float = 1e-2
    cost_tolerance: float = 5e-2
    stationary_tolerance: float = 1e-4
    margin: float = 0.02
    obstacle_slots: int = 3
    steer_continuous: bool = False
    max_duration_s: float = 60.0
    dense_step_m: float = 0.05
    repair_attempts: int = 2
    repair_margin_growth: float = 2.0
    repair_margin_step_m: float = 0.03
    repair_node_growth: float = 1.5

    def __post_init__(self) -> None:
        for name, low, high in (("sections", 1, MAX_SECTIONS),
                                ("max_sections", 1, MAX_SECTIONS),
                                ("nodes_per_section", 3, MAX_NODES_PER_SECTION),
                                ("max_iterations", 1, 10_000),
                                ("search_levels", 1, 4)):
            value = getattr(self, name)
            if not (isinstance(value, int) and not isinstance(value, bool)
                    and low <= value <= high):
                raise ValueError(f"{name} must be a whole number in [{low}, {high}], "
                                 f"got {value!r}")
        if self.init not in ("linear", "rs"):
            raise ValueError(f"init must be 'linear' or 'rs', got {self.init!r}")
        for name, allowed in (("backend", ("direct", "cvxpy")),
                              ("solver", ("clarabel", "qoco", "ecos")),
                              ("trust_norm", ("l1", "inf")),
                              ("model", ("auto", "kinematic", "rate_limited"))):
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name} must be one of {allowed}, got {getattr(self, name)!r}")
        if not self.time_budget_s > 0:  # also refuses NaN
            raise ValueError(f"time_budget_s must be positive, got {self.time_budget_s}")
        if self.obstacle_form not in ("keepout", "paper_trigger"):
            raise ValueError("obstacle_form must be 'keepout' or 'paper_trigger', "
                             f"got {self.obstacle_form!r}")
        if self.directions is not None and (
                len(self.directions) != self.sections
                or any(d not in (1, -1) for d in self.directions)):
            raise ValueError(f"directions must be {self.sections} values of +1/-1, "
                             f"got {self.directions}")

    def with_(self, **changes: Any) -> PlannerSettings:
        return replace(self, **changes)
