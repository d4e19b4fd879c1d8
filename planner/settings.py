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
    """Weights of the paper's cost terms (eq. 'parking_cost'), on scaled variables."""

    duration: float = 0.01  #: on the sum of section durations sigma (per scaled second)
    virtual_control: float = 1e3  #: l1 penalty on the virtual control nu (dynamics defects)
    jerk: float = 0.01  #: on the 2-norm of control differences along each section
    length: float = 1.0  #: on the path length, the sum of node-to-node distances (per metre)
    buffer: float = 1e3  #: l1 penalty on the virtual buffer that relaxes obstacle and bound rows


@dataclass(frozen=True)
class TrustRegion:
    """Mao et al.'s accept/reject schedule on the ratio of actual to predicted decrease.

    Radii are l1 norms of the scaled step at one node.
    """

    initial: float = 0.1  #: starting trust radius from a warm start
    initial_cold: float = 1.0
    """Starting trust radius from the straight-line guess, which is far off."""
    minimum: float = 1e-3  #: the radius never shrinks below this
    maximum: float = 4.0  #: the radius never grows above this
    maximum_cold: float = 1.0
    """From the straight-line guess the radius never grows above this. The first cold
    step's ratio is ~1 (the guess's defects are nearly linear about it), and doubling the
    radius then overshoots: the second step was rejected in nearly every straight-line plan
    of the paper's scenes."""
    reject_below: float = 0.0  #: ratio below which the step is rejected (rho_0)
    shrink_below: float = 0.25  #: ratio below which an accepted step shrinks the radius (rho_1)
    grow_above: float = 0.9  #: ratio above which the radius grows (rho_2)
    shrink: float = 2.0  #: divisor applied to the radius when shrinking
    grow: float = 2.0  #: factor applied to the radius when growing
    second_order_correction: bool = True
    """A rejected step is first moved onto the dynamics linearised at its end (one small
    QP and a merit evaluation, 3-5 ms with the whole car, in place of a solve, 10-15 ms) and
    judged again against its own predicted decrease (:func:`planner.scvx.recover`)."""
    backtrack: float = 0.5
    """Then it is tried at this fraction of its length (the point on the segment from the
    reference to the subproblem's solution), accepted if the merit falls there; the
    radius continues from that shorter step. 0 turns it off."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.backtrack < 1.0:  # also refuses NaN
            raise ValueError(f"backtrack must be a fraction in [0, 1), got {self.backtrack!r}")


@dataclass(frozen=True)
class PlannerSettings:
    """Everything that shapes a planning call."""

    sections: int = 3
    """Number of curve sections stitched at joins (cusps happen at joins)."""
    max_sections: int = 5
    """A warm start whose gear pattern needs more sections gets them, up to this many."""
    nodes_per_section: int = 12
    """Discretisation nodes in each section (K), at least."""
    node_spacing_m: float = 0.5
    """For the whole-car model, a section gets more nodes so that nodes of the first
    guess lie at most this far apart (m)."""
    tight_node_spacing_m: float = 0.25
    """... and at most this far apart (m) when the guess passes closer than
    ``tight_clearance_m`` to an obstacle, unless that makes more than ``tight_max_nodes``
    nodes in all. Each interval's body must keep to one side of a line at both its ends,
    which is conservative for a car turning between distant nodes in a tight gap."""
    tight_clearance_m: float = 0.15
    """Clearance of the guess (m) below which ``tight_node_spacing_m`` applies."""
    tight_max_nodes: int = 400
    """Most nodes in all that ``tight_node_spacing_m`` may make."""
    shared_nodes_max: int = 48
    """Every section gets as many nodes as the section that needs the most, up to this
    many; beyond it only a section's own length adds nodes. Sections of very different
    lengths then do not all pay for the longest (a 36 m aisle run before 7 short
    wiggles), while sections of similar length keep equal counts (a short section of
    the guess may have to grow: at 24, 4 of 200 lot plans were local minima)."""
    shared_nodes_first: int = 24
    """... but a guess is solved first with sections sharing at most this many nodes, and
    again with ``shared_nodes_max`` only if that does not converge: six 0.8 m wiggles of
    TPCAP Case 19 took 48 nodes each."""
    init: Init = "rs"
    """``"linear"`` (the paper: straight-line states, zero controls) or ``"rs"`` (warm
    start on a route that also fixes each section's driving direction: the shortest clear
    Reeds-Shepp word, else the global search's route)."""
    linear_fallback: bool = False
    """With ``init="rs"``, straight-line guesses follow the route-based ones, except after
    a global search that found no route within its expansions: the obstacles then leave
    no easy way, and straight lines ignore them (TPCAP Case 7 spent 1.5 s of its give-up
    on them). True tries them there too. Where a route was found but SCvx failed from
    it, they are still tried. Over 420 obstacle scenes with the settings of f8da337 they
    never converged where the routes had not (``benchmarks/linear_fallback.py``)."""
    search: SearchSettings = field(default_factory=SearchSettings)
    """The global search's lattice and costs. A searched route gets a section per gear
    run, up to MAX_SECTIONS."""
    search_levels: int = 2
    """Lattices tried at most, each twice as fine as the last; a finer one only when the
    search from both ends was exhausted on the coarser (see ``search_route``)."""
    directions: tuple[int, ...] | None = None
    """Driving direction per section (+1 forward, -1 reverse); ``None`` chooses it (from
    the Reeds-Shepp gear pattern, or by trying a few patterns)."""
    first_direction: int | None = None
    """The first section's driving direction (+1 forward, -1 reverse; ``None``: free):
    for a car that is already moving, the gear it moves in, so that the plan drives on
    rather than braking to turn back. Every warm start (Reeds-Shepp words, the global
    search's route, straight lines) then begins in this gear."""
    backend: Backend = "direct"
    """``"direct"`` (the subproblem assembled with numpy and handed to the solver's own
    API; no compilation) or ``"cvxpy"`` (the cvxpy specification, compiled once per
    problem shape; seconds per new shape)."""
    solver: Solver = "clarabel"
    """``"clarabel"`` (default), ``"qoco"`` or ``"ecos"`` (the paper's solver)."""
    trust_norm: TrustNorm = "l1"
    """The hard trust region, ``"l1"`` per node over its state, control and section
    duration, or ``"inf"`` (a box on every scaled entry)."""
    prune_rows: bool = True
    """Leave out of each subproblem the path rows and bounds that its trust region keeps
    from binding: fewer rows, the same optimal value (where the optimum is not unique the
    solver's point, and so the plan, can differ a little)."""
    lazy_rows: bool = True
    """Direct backend: solve each subproblem first with only the path rows nearest to
    binding, and again with the rows its answer breaks, if any (see
    :mod:`planner.backend`): the same optimal value, fewer solver iterations."""
    correct_defects: bool = True
    """When the last step changed the smooth cost by at most ``correction_tolerance`` and
    the path is clear but its dynamics defects or re-simulated end are not yet within
    tolerance, try the least-norm correction onto the dynamics (:mod:`planner.correction`,
    a small QP) before more subproblems; the loop stops converged if the corrected path
    passes the same tests, and goes on from the uncorrected one if not. Never after the
    first accepted step nor from a straight-line guess (see :mod:`planner.scvx`)."""
    correction_tolerance: float = 1e-2
    """Stricter than ``cost_tolerance``: the subproblems the correction saves used to
    shorten the path a little too, and a looser tolerance stops sooner with longer paths
    (the bench's ``uncorrected`` reference suites show the difference)."""
    obstacle_form: ObstacleForm = "keepout"
    """``"keepout"`` (compound-trigger keep-out zones of any polygon) or
    ``"paper_trigger"`` (the paper's reverse-parking trigger, its scene only)."""
    model: ModelChoice = "auto"
    """The car model (:mod:`planner.model`): ``"kinematic"`` (speed and curvature as
    controls, no acceleration or steering-rate limit), ``"rate_limited"`` (speed and
    steering as states, acceleration and steering rate as bounded controls), or
    ``"auto"``: rate-limited whenever the vehicle has a ``max_steer_rate``, except with
    the paper's trigger."""
    weights: CostWeights = field(default_factory=CostWeights)
    """Cost weights."""
    trust_region: TrustRegion = field(default_factory=TrustRegion)
    """The trust radius schedule."""
    max_iterations: int = 30
    """SCvx iterations per attempt (no converged plan of the 200-seed bench needed more
    than 21; an attempt still going at 30 is crawling in a poor local minimum, and the
    next attempt does better). Iterations, attempts and the convergence tests decide the
    plan, never wall time."""
    time_budget_s: float = 60.0
    """A safety net (s): if a call runs this long it stops with status ``"time_limit"``
    and says so. Generous, so that it never fires on a healthy machine; a plan stopped by
    it depends on the machine's speed."""
    defect_tolerance: float = 2e-3
    """Converged only when every dynamics defect is below it (m, rad)."""
    end_tolerance_m: float = 3e-3
    """... and the re-simulated controls end this close to the goal (m, and rad for the
    heading)."""
    violation_tolerance: float = 1e-3
    """Largest allowed obstacle / bound violation at nodes (m)."""
    step_tolerance: float = 1e-2
    """Converged when the largest scaled node step is below it."""
    cost_tolerance: float = 5e-2
    """... or when the predicted merit decrease is below this fraction."""
    stationary_tolerance: float = 1e-4
    """A step whose predicted merit decrease is below this fraction of the merit is
    stationary: the loop stops there, converged when the path is feasible at the nodes,
    stalled otherwise."""
    stall_steps: int = 3
    stall_fraction: float = 0.02
    """An attempt whose merit fell by at most ``stall_fraction`` of itself over its last
    ``stall_steps`` accepted steps, with a path that is not yet feasible, stops there
    (``"local_minimum"``, stalled) and the next warm start is tried: such attempts crawl
    on to a trust-region collapse, several more iterations, without reaching a feasible
    path. On the 200-seed bench it changes no plan and saves up to 7 % of the iterations
    (README) (0 steps: off)."""
    margin: float = 0.02
    """Clearance kept from obstacles at nodes (m), on top of exact geometry."""
    obstacle_slots: int = 3
    """Convex obstacle pieces (walls included) considered per node, nearest first."""
    steer_continuous: bool = False
    """Also require equal steering at joins (the paper's demo option)."""
    max_duration_s: float = 60.0
    """Upper bound on each section's duration (s)."""
    dense_step_m: float = 0.05
    """Spacing of the dense re-simulated trajectory (m of travel)."""
    repair_attempts: int = 2
    """Re-solves with more margin / nodes when the dense check fails."""
    repair_margin_growth: float = 2.0
    """Each repair keeps ``repair_margin_growth * margin + repair_margin_step_m`` (m) from
    obstacles at the nodes."""
    repair_margin_step_m: float = 0.03
    """See ``repair_margin_growth`` (m)."""
    repair_node_growth: float = 1.5
    """From the second repair on, sections also get this many times the nodes (rounded
    down, then up to the next of the planner's node counts)."""
    polish: float = 0.0
    """After the first converged plan, solve once more from it with this many times the
    nodes in every section (0: off; e.g. 1.5), and return the shorter of the two
    converged plans. SCvx stops at a local optimum of its discretisation; the finer one,
    started there with a fresh trust region, shortened all 19 TPCAP plans (by up to 1.1
    m), for about the time of the first solve."""
    polish_max_nodes: int = 400
    """No polish when it would make more nodes than this in all."""

    def __post_init__(self) -> None:
        for name, low, high in (("sections", 1, MAX_SECTIONS),
                                ("max_sections", 1, MAX_SECTIONS),
                                ("nodes_per_section", 3, MAX_NODES_PER_SECTION),
                                ("shared_nodes_max", 3, MAX_NODES_PER_SECTION),
                                ("shared_nodes_first", 3, MAX_NODES_PER_SECTION),
                                ("max_iterations", 1, 10_000),
                                ("stall_steps", 0, 10_000),
                                ("search_levels", 1, 4),
                                ("polish_max_nodes", 3, 10_000)):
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
        if not (self.polish == 0.0 or 1.0 <= self.polish <= 4.0):  # also refuses NaN
            raise ValueError(f"polish must be 0 (off) or a node factor in [1, 4], "
                             f"got {self.polish!r}")
        if not 0.0 <= self.stall_fraction <= 1.0:  # also refuses NaN
            raise ValueError("stall_fraction must be a fraction in [0, 1], "
                             f"got {self.stall_fraction!r}")
        if not 0.0 <= self.correction_tolerance <= 1.0:  # also refuses NaN
            raise ValueError("correction_tolerance must be a fraction in [0, 1], "
                             f"got {self.correction_tolerance!r}")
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
        if self.first_direction not in (None, 1, -1):
            raise ValueError(f"first_direction must be +1, -1 or None, "
                             f"got {self.first_direction!r}")
        if (self.first_direction is not None and self.directions is not None
                and self.directions[0] != self.first_direction):
            raise ValueError(f"directions {self.directions} begin against first_direction "
                             f"{self.first_direction}")

    def with_(self, **changes: Any) -> PlannerSettings:
        return replace(self, **changes)
