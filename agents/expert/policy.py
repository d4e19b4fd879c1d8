"""The planner as an expert policy: plan on each new episode, track, replan when needed.

    >>> import gymnasium as gym, park_env
    >>> from agents.expert import ExpertPolicy
    >>> env = gym.make("ParkEnv/Bay-v0")
    >>> policy = ExpertPolicy(env)
    >>> obs, info = env.reset(seed=0)
    >>> action, _ = policy.predict(obs)

On the first call of each episode (a reset is detected from the env's step counter and
episode objects, from SB3's ``episode_start``, or signalled by :meth:`ExpertPolicy.reset`)
the policy reads the true start, goal, walls and parked cars through an adapter
(:mod:`agents.expert.adapters`), plans with :class:`planner.Planner` (footprint model, as the
scenario says) and tracks the plan with :class:`~agents.expert.tracking.TrackingController`.

* A plan that does not converge is retried with the fallbacks of
  :attr:`ExpertSettings.fallbacks` (linear warm start, more sections, a larger time
  budget) before the policy gives up.
* When the tracking error exceeds ``replan_error_m`` / ``replan_heading_rad``, the car
  brakes to a stop (following the plan's path while it brakes) and a new plan starts
  from where it stands.
* The expert keeps its margin (:mod:`agents.expert.margin`, ``ExpertSettings.margin``):
  every plan's body clearance is measured along its dense path, and the car never passes
  a point faster than the tracking error bound allows there (a speed envelope that also
  brakes in time for the tight points ahead). Where not even creeping keeps the margin,
  the plan is made again with the planner's ``margin`` raised to the bound (at planning
  time, or, when the perturbations seen in the episode have grown the bound, after
  braking to a stop along the path); the margin is halved, then quartered, when no plan
  keeps it. When no such plan can be had the car creeps on along the plan it has, at
  ``min_speed`` where the margin is short.
* When the car has stopped at the end of the plan but fails the strict parking test
  (0.1 m, 3 deg), one corrective plan from there is tried (``goal_corrections``).
* After giving up the car brakes and stays stopped.

Nothing here raises into the rollout loop: planner errors become statuses, reported in
:attr:`ExpertPolicy.info` (:class:`~agents.policies.contract.PolicyInfo`) together with
the planning times; :attr:`ExpertPolicy.tracking_error` gives the tracking errors.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import gymnasium as gym
import numpy as np

from agents.expert.adapters import EnvAdapter, EnvReadError, make_adapter
from agents.expert.margin import (
    ErrorBound,
    MarginSettings,
    SteeringNoise,
    body_deviation,
    body_reach,
    choose,
    planner_margin,
    speed_envelope,
)
from agents.expert.tracking import (
    Reference,
    TrackerSettings,
    TrackingController,
    TrackingError,
    VehicleState,
)
from agents.policies.contract import PlanRecord, PolicyInfo
from park_env.checks import check_count, check_non_negative, check_positive
from park_env.geometry import CollisionChecker
from park_env.scenario import Scenario
from park_env.vehicle import Vehicle
from planner import Plan, Planner, PlannerSettings

log = logging.getLogger(__name__)

#: The most of the largest curvature the expert withholds from the planner, noise included.
MAX_CURVATURE_MARGIN = 0.5
#: Default fallback chain: changes applied to the planner settings, tried in order.
#: The key ``"curvature_margin"`` is the expert's own (see ExpertSettings); the others are
#: fields of :class:`planner.PlannerSettings`.
DEFAULT_FALLBACKS: tuple[Mapping[str, Any], ...] = (
    {},
    {"init": "linear"},
    {"sections": 4},
    {"sections": 5},
    {"curvature_margin": 0.0},
    {"curvature_margin": 0.0, "nodes_per_section": 18},
)


@dataclass(frozen=True)
class ExpertSettings:
    """Knobs of :class:`ExpertPolicy`.

    Attributes:
        curvature_margin: fraction of the car's largest curvature withheld from the
            planner (it plans with ``(1 - margin) * max_curvature``), so the tracker
            keeps steering authority to correct errors on full-lock arcs. A fallback
            entry may override it (``{"curvature_margin": 0.0}``). The README's Agents
            section gives its measured effect.
        noise_curvature_share: with noisy steering the planner withholds, on top of
            ``curvature_margin``, this many times the steering's RMS curvature error
            (:class:`~agents.expert.margin.SteeringNoise`) as a share of the largest
            curvature: wheels clipped at full lock bend less than commanded on average,
            and the tracker needs room to correct. When the noise seen asks for
            ``noise_replan_step`` more than the plan being driven withholds, the car
            brakes and replans (a margin replan). 0 turns this off.
        noise_replan_step: see ``noise_curvature_share`` (a share of the largest
            curvature); noise asking for less is ignored.
        max_planning_time_s: a safety net: wall time (s) after which no further
            fallback is tried for the same planning event (the plans themselves never
            depend on wall time; this fires only on a machine far slower than usual).
        replan_error_m: replan when the lateral tracking error exceeds this (m).
        replan_heading_rad: ... or when the heading error exceeds this (rad).
        max_replans: tracking-error replans allowed per episode.
        goal_corrections: corrective plans allowed per episode when the car stops at
            the plan's end outside the strict parking tolerance.
        fallbacks: planner-settings changes tried in order until a plan converges;
            the first entry is normally ``{}`` (the settings as given).
        stop_speed: speed below which the car counts as stopped before replanning (m/s).
        compensate_discretisation: let the highway-env adapter model that env's Euler
            substeps (see :class:`agents.expert.adapters.HighwayEnvAdapter`).
        accept_unconverged: use a non-converged plan that is collision-free and ends
            within ``unconverged_goal_error_m`` of the goal when every fallback failed.
        unconverged_goal_error_m: see ``accept_unconverged`` (m).
        keep_margin: apply the margin rule (see the module doc); ``False`` drives every
            plan at the tracker's speed whatever its clearance.
        margin: the margin rule's settings (:class:`agents.expert.margin.MarginSettings`;
            a dict of its fields is accepted).
    """

    curvature_margin: float = 0.08
    noise_curvature_share: float = 1.0
    noise_replan_step: float = 0.03
    max_planning_time_s: float = 60.0
    replan_error_m: float = 0.5
    replan_heading_rad: float = math.radians(20.0)
    max_replans: int = 3
    goal_corrections: int = 1
    fallbacks: tuple[Mapping[str, Any], ...] = DEFAULT_FALLBACKS
    stop_speed: float = 0.02
    compensate_discretisation: bool = True
    accept_unconverged: bool = False
    unconverged_goal_error_m: float = 0.05
    keep_margin: bool = True
    margin: MarginSettings = field(default_factory=MarginSettings)

    def __post_init__(self) -> None:
        if isinstance(self.margin, Mapping):
            object.__setattr__(self, "margin", MarginSettings(**self.margin))
        if not isinstance(self.margin, MarginSettings):
            raise TypeError(f"margin must be MarginSettings or a dict of its fields, "
                            f"got {type(self.margin).__name__}")
        check_positive(self, ("replan_error_m", "replan_heading_rad", "stop_speed",
                              "unconverged_goal_error_m", "max_planning_time_s",
                              "noise_replan_step"))
        check_non_negative(self, ("noise_curvature_share",))
        if not (0.0 <= self.curvature_margin < 1.0):
            raise ValueError(f"curvature_margin must be in [0, 1), got {self.curvature_margin!r}")
        check_count(self, ("max_replans", "goal_corrections"), minimum=0)
        if not self.fallbacks:
            raise ValueError("fallbacks must hold at least one entry ({} = settings as given)")
        object.__setattr__(self, "fallbacks", tuple(dict(f) for f in self.fallbacks))


@dataclass
class _Episode:
    """Per-episode state of the policy."""

    token: object = None
    steps: float = -1.0
    phase: str = "new"  # new | tracking | braking | done | gave_up
    tracker: TrackingController | None = None
    plan: Plan | None = None
    replans: int = 0
    corrections: int = 0
    planner_calls: int = 0
    planning_time_s: float = 0.0
    pending: str = ""  # why the car is braking: "replan" | "margin" | "correct"
    gave_up_reason: str | None = None
    plans: list[PlanRecord] = field(default_factory=list)
    observed_m: float = 0.0  # largest body deviation from the plan seen this episode (m)
    steering: SteeringNoise | None = None  # the applied steering against the commands
    commanded: tuple[float, float] | None = None  # (steer before, steer commanded) (rad)
    margin_m: float | None = None  # planner margin asked for by the margin rule (m)
    noise_margin: float = 0.0  # curvature share withheld for steering noise by the plan
    margin_ceiling_m: float = math.inf  # planner margins this large have failed (m)
    checked_at_rest_m: float = 0.0  # the error bound at rest the envelope was made for
    clearance: tuple[np.ndarray, ...] = ()  # body clearance per segment sample (m)
    envelope: tuple[np.ndarray, ...] = ()  # allowed speed per segment sample (m/s)
    first_direction: int | None = None  # the gear the next plan begins in (None: free)


class ExpertPolicy:
    """Planner + tracking controller as a policy for park_env and highway-env parking envs.

    Args:
        env: the env the policy acts in (it reads the env's internals each episode).
        planner_settings: base settings of the planner (default ``PlannerSettings()``).
        replan_error_m: shortcut for ``settings.replan_error_m`` (m).
        tracker_settings: settings of the tracking controller.
        settings: the policy's own settings (:class:`ExpertSettings`).
        adapter: a ready adapter (default: :func:`agents.expert.adapters.make_adapter`).
        planner: the planner to call (default: a ``Planner(planner_settings)``), e.g.
            :class:`agents.benchmark.methods.ObstacleBlindPlanner`.

    Raises:
        EnvReadError: the env's internals cannot be read (raised here, at construction,
            for envs of an unknown kind; highway-env envs are checked at each episode).
    """

    def __init__(
        self,
        env: gym.Env,
        planner_settings: PlannerSettings | None = None,
        replan_error_m: float | None = None,
        tracker_settings: TrackerSettings | None = None,
        settings: ExpertSettings | None = None,
        adapter: EnvAdapter | None = None,
        planner: Planner | None = None,
    ) -> None:
        self.env = env
        self.settings = settings or ExpertSettings()
        if replan_error_m is not None:
            self.settings = replace(self.settings, replan_error_m=float(replan_error_m))
        self.planner_settings = planner_settings or PlannerSettings()
        self.tracker_settings = tracker_settings or TrackerSettings()
        self.planner = planner or Planner(self.planner_settings)
        self._adapter = adapter
        if adapter is None and _ready(env):
            self._adapter = make_adapter(env, self.settings.compensate_discretisation)
        self._episode = _Episode()

    # ------------------------------------------------------------------ policy API
    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """SB3's signature: ``(action, state)``; ``observation`` is only used for its
        batch shape (the policy reads the true state from the env)."""
        if episode_start is not None and bool(np.any(episode_start)):
            self.reset()
        action = self._act()
        if _batched(observation):
            action = action[None, :]
        return action, state

    def __call__(self, observation: Any) -> np.ndarray:
        """The action for ``observation`` (see :meth:`predict`)."""
        return self.predict(observation)[0]

    def reset(self, first_direction: int | None = None) -> None:
        """Forget the current episode: the next call reads the env and plans afresh, with
        ``first_direction`` (+1 / -1) a plan that begins in that gear (a car that is
        moving drives on in its gear rather than braking to turn back)."""
        self._episode = _Episode(first_direction=first_direction)

    @property
    def adapter(self) -> EnvAdapter:
        if self._adapter is None:
            self._adapter = make_adapter(self.env, self.settings.compensate_discretisation)
        return self._adapter

    @property
    def plan(self) -> Plan | None:
        """The plan being tracked (``None`` before the first one or after giving up)."""
        return self._episode.plan

    @property
    def done(self) -> bool:
        """The policy has finished the episode (parked or given up) and holds still."""
        return self._episode.phase in ("done", "gave_up")

    @property
    def planned_poses(self) -> np.ndarray | None:
        """Rear-axle poses (N, 3) of the plan being tracked, or ``None``."""
        plan = self._episode.plan
        return plan.trajectory.poses if plan is not None and plan.trajectory is not None \
            else None

    @property
    def plan_direction(self) -> int | None:
        """The gear (+1 forward, -1 reverse) of the plan's segment being tracked (``None``
        without a tracker)."""
        tracker = self._episode.tracker
        if tracker is None:
            return None
        return int(tracker.reference.segments[tracker.segment_index].direction)

    @property
    def tracking_error(self) -> TrackingError | None:
        """The tracking errors at the last command (``None`` before the first plan)."""
        tracker = self._episode.tracker
        return tracker.error if tracker is not None else None

    @property
    def info(self) -> PolicyInfo:
        """What the policy did this episode: planning calls and time, replans, giving up."""
        ep = self._episode
        return PolicyInfo(
            planning_time_s=ep.planning_time_s, planner_calls=ep.planner_calls,
            replans=ep.replans, corrections=ep.corrections, gave_up=ep.phase == "gave_up",
            gave_up_reason=ep.gave_up_reason or "", plans=tuple(ep.plans))

    # ------------------------------------------------------------------ internals
    def _act(self) -> np.ndarray:
        adapter = self.adapter
        token, steps = adapter.episode_token()
        ep = self._episode
        if ep.phase == "new" or token is not ep.token or steps < ep.steps:
            if ep.phase != "new":
                ep = self._episode = _Episode()
            ep.token = token
            self._start(adapter)
        ep.steps = steps
        state = adapter.state()
        applied = math.atan(state.curvature * adapter.vehicle.wheelbase)
        if self.settings.keep_margin:
            if ep.steering is None:
                ep.steering = SteeringNoise(adapter.vehicle, adapter.dt)
            if ep.commanded is not None:
                ep.steering.record(ep.commanded[0], ep.commanded[1], applied)
        accel, steer = self._control(adapter, state)
        self._episode.commanded = (applied, steer)
        return adapter.action(accel, steer)

    def _start(self, adapter: EnvAdapter) -> None:
        """Read the scenario and plan the episode's first manoeuvre."""
        if self._plan_from_here(adapter, "episode start"):
            self._episode.phase = "tracking"

    def _control(self, adapter: EnvAdapter, state: VehicleState) -> tuple[float, float]:
        """(acceleration m/s^2, steer rad) for this step, advancing the phase machine."""
        ep = self._episode
        cfg = self.settings
        if ep.phase == "tracking":
            assert ep.tracker is not None
            cmd = ep.tracker.command(state)
            err = ep.tracker.error
            off_track = (abs(err.lateral_m) > cfg.replan_error_m
                         or abs(err.heading_rad) > cfg.replan_heading_rad)
            if off_track and not ep.tracker.finished and ep.replans < cfg.max_replans:
                log.info("tracking error %.2f m / %.1f deg: braking to replan",
                         err.lateral_m, math.degrees(err.heading_rad))
                ep.replans += 1
                ep.phase, ep.pending = "braking", "replan"
                return self._brake(adapter, state)
            if ep.tracker.finished:
                if adapter.is_parked() or ep.corrections >= cfg.goal_corrections:
                    ep.phase = "done"
                else:
                    ep.corrections += 1
                    ep.phase, ep.pending = "braking", "correct"
                    return self._brake(adapter, state)
                return cmd.acceleration, cmd.steer
            if cfg.keep_margin:
                if self._margin_needs_replan(adapter, err):
                    ep.replans += 1
                    ep.phase, ep.pending = "braking", "margin"
                    return self._brake(adapter, state)
                return self._capped(adapter, state, err, cmd.acceleration), cmd.steer
            return cmd.acceleration, cmd.steer
        if ep.phase == "braking":
            if abs(state.speed) > cfg.stop_speed:
                return self._brake(adapter, state)
            margin = ep.pending == "margin"
            if self._plan_from_here(adapter, "replan" if margin else ep.pending,
                                    give_up=not margin):
                ep.phase = "tracking"
                return self._control(adapter, state)
            if margin:  # no plan with more margin from here: creep on along the old one
                log.info("no plan from here: creeping on along the current plan")
                self._install_envelope(adapter)
                ep.phase = "tracking"
                return self._control(adapter, state)
            if ep.pending == "correct":  # a failed correction keeps the car where it is
                ep.phase = "done"
            return self._brake(adapter, state)
        return self._brake(adapter, state)  # done, gave_up

    def _brake(self, adapter: EnvAdapter, state: VehicleState) -> tuple[float, float]:
        """Brake to a stop; before a replan the wheels keep following the plan's path,
        otherwise they stay where they are."""
        a_max = adapter.vehicle.max_acceleration
        accel = min(a_max, max(-a_max, -state.speed / adapter.dt))
        steer = 0.0
        ep = self._episode
        tracker = ep.tracker
        if tracker is not None:
            steer = tracker.last_steer  # keep the wheels where they are
            if ep.phase == "braking" and ep.pending in ("replan", "margin") \
                    and not tracker.finished \
                    and abs(state.speed) > self.settings.stop_speed:
                steer = tracker.command(state).steer  # stay on the path while braking
        return accel, steer

    # ------------------------------------------------------------------ margin
    def _deceleration(self, adapter: EnvAdapter) -> float:
        """The tracker's braking deceleration (m/s^2), which the speed envelope uses."""
        return self.tracker_settings.accel_fraction * adapter.vehicle.max_acceleration

    def _cruise(self, adapter: EnvAdapter, reference: Reference) -> list[float]:
        """Each segment's cruise speed (m/s), as the tracker chooses it."""
        s = self.tracker_settings
        cap = s.speed_fraction * adapter.vehicle.max_speed
        if not s.use_plan_speed:
            return [cap] * len(reference.segments)
        return [min(cap, max(float(np.max(seg.speed)), s.min_speed_fraction * cap))
                for seg in reference.segments]

    def _profile_speeds(self, adapter: EnvAdapter, reference: Reference) -> list[np.ndarray]:
        """The speed (m/s) the tracker would pass each segment sample at, unperturbed:
        accelerating from rest at the largest acceleration, cruising, braking to the
        segment's end at the tracker's deceleration."""
        a_up = adapter.vehicle.max_acceleration
        a_down = self._deceleration(adapter)
        return [np.minimum.reduce([np.full(len(seg.s), cruise), np.sqrt(2.0 * a_up * seg.s),
                                   np.sqrt(2.0 * a_down * (seg.length - seg.s))])
                for seg, cruise in zip(reference.segments, self._cruise(adapter, reference),
                                       strict=True)]

    def _measure_clearance(self, scenario: Scenario, reference: Reference
                           ) -> tuple[np.ndarray, ...]:
        """Body clearance (m) of every sample of every segment of ``reference``."""
        checker = CollisionChecker(scenario)
        return tuple(np.asarray(checker.clearance(np.column_stack([seg.x, seg.y, seg.heading])),
                                dtype=float)
                     for seg in reference.segments)

    def _bound(self) -> ErrorBound:
        """The tracking error bound after what this episode has shown: the body
        deviations and the steering's curvature error (see :mod:`agents.expert.margin`)."""
        ep = self._episode
        rule = self.settings.margin
        noise = ep.steering.rms if ep.steering is not None \
            and ep.steering.samples >= rule.min_noise_samples else 0.0
        return rule.bound(ep.observed_m, noise)

    def _noise_curvature_margin(self, vehicle: Vehicle) -> float:
        """The share of the largest curvature to withhold for the steering noise seen
        (see ``ExpertSettings.noise_curvature_share``); 0 before enough steps, and 0 while
        it is below ``noise_replan_step`` (e.g. an env's rounding errors)."""
        ep = self._episode
        if ep.steering is None or ep.steering.samples < self.settings.margin.min_noise_samples:
            return 0.0
        share = self.settings.noise_curvature_share * ep.steering.rms / vehicle.max_curvature
        return share if share >= self.settings.noise_replan_step else 0.0

    def _margin_wanted(self, adapter: EnvAdapter, reference: Reference,
                       clearance: tuple[np.ndarray, ...], bound: ErrorBound,
                       start: tuple[int, float] = (0, 0.0)) -> tuple[float, float] | None:
        """``(margin wanted m, clearance m of the tightest point that wants it)`` for the
        samples from ``start`` (segment, arc length) on, or ``None`` when creeping at worst
        keeps the margin everywhere there."""
        rule = self.settings.margin
        wanted, tightest = 0.0, math.inf
        for k, (speeds, clr) in enumerate(zip(self._profile_speeds(adapter, reference),
                                              clearance, strict=True)):
            if k < start[0]:
                continue
            seg = reference.segments[k]
            ahead = seg.s >= start[1] if k == start[0] else np.ones(len(seg.s), dtype=bool)
            for c, v in zip(clr[ahead], speeds[ahead], strict=True):
                choice = choose(float(c), float(v), bound, rule.min_speed)
                if choice.replan_margin_m is not None:
                    wanted = max(wanted, choice.replan_margin_m)
                    tightest = min(tightest, float(c))
        return (wanted, tightest) if math.isfinite(tightest) else None

    def _install_envelope(self, adapter: EnvAdapter) -> None:
        """The speed envelope of the current plan for the bound of the deviations seen."""
        ep = self._episode
        assert ep.tracker is not None
        rule = self.settings.margin
        bound = self._bound()
        reference = ep.tracker.reference
        ep.envelope = tuple(
            speed_envelope(seg.s, clr, cruise, bound, rule.min_speed, self._deceleration(adapter))
            for seg, clr, cruise in zip(reference.segments, ep.clearance,
                                        self._cruise(adapter, reference), strict=True))
        ep.checked_at_rest_m = bound.at_rest_m

    def _endpoint_clearance(self, scenario: Scenario) -> float:
        """The smaller body clearance (m) of the scenario's start and goal."""
        clearance = CollisionChecker(scenario).clearance(np.array([scenario.start,
                                                                   scenario.goal]))
        return float(np.min(clearance))

    def _worth_replanning(self, wanted: tuple[float, float] | None,
                          endpoint_clearance_m: float) -> float | None:
        """The planner margin (m) to replan with for ``wanted``, or ``None`` when it
        cannot raise the tight points' clearance by ``margin_step_m``."""
        if wanted is None:
            return None
        rule = self.settings.margin
        margin = min(planner_margin(wanted[0], endpoint_clearance_m, rule),
                     self._episode.margin_ceiling_m)
        if margin < wanted[1] + rule.margin_step_m or margin <= self.planner_settings.margin:
            return None
        return margin

    def _margin_needs_replan(self, adapter: EnvAdapter, err: TrackingError) -> bool:
        """Record the body deviation; say whether the steering noise asks for more
        curvature margin than the plan withholds, or, when the error bound has grown,
        re-make the speed envelope and say whether the plan ahead now needs more margin
        (either: a replan)."""
        ep = self._episode
        rule = self.settings.margin
        ep.observed_m = max(ep.observed_m, body_deviation(err.lateral_m, err.heading_rad,
                                                          body_reach(adapter.vehicle)))
        noise_margin = self._noise_curvature_margin(adapter.vehicle)
        if (noise_margin > ep.noise_margin + self.settings.noise_replan_step
                and ep.replans < self.settings.max_replans and ep.plan is not None):
            log.info("steering noise asks to withhold %.3f of the largest curvature (the "
                     "plan withholds %.3f more than the base): braking to replan",
                     noise_margin, ep.noise_margin)
            return True
        at_rest = self._bound().at_rest_m
        if at_rest <= ep.checked_at_rest_m * rule.recheck_growth + 1e-12:
            return False
        self._install_envelope(adapter)
        if ep.replans >= self.settings.max_replans or ep.plan is None:
            return False
        assert ep.tracker is not None
        wanted = self._margin_wanted(adapter, ep.tracker.reference, ep.clearance,
                                     self._bound(), (err.segment, err.progress_m))
        if wanted is None:
            return False
        goal = ep.plan.trajectory.poses[-1] if ep.plan.trajectory is not None else None
        if goal is None:
            return False
        try:
            scenario = adapter.scenario()
        except Exception:  # noqa: BLE001 - reading fails only in a broken env: drive on
            return False
        margin = self._worth_replanning(wanted, self._endpoint_clearance(scenario))
        if margin is None or (ep.margin_m is not None
                                  and margin < ep.margin_m + self.settings.margin.margin_step_m):
            return False
        log.info("deviations of %.3f m seen (error bound %.3f m at rest): braking to "
                 "replan with margin %.3f m", ep.observed_m, at_rest, margin)
        ep.margin_m = margin
        return True

    def _capped(self, adapter: EnvAdapter, state: VehicleState, err: TrackingError,
                accel: float) -> float:
        """``accel`` (m/s^2) limited so that the speed at the end of the step stays inside
        the speed envelope at the point the car reaches."""
        ep = self._episode
        if not ep.envelope or err.segment >= len(ep.envelope) or ep.tracker is None:
            return accel
        seg = ep.tracker.reference.segments[err.segment]
        dt = adapter.dt
        cap = float(np.interp(err.progress_m + abs(state.speed) * dt, seg.s,
                              ep.envelope[err.segment]))
        target = state.speed + accel * dt
        if abs(target) <= cap:
            return accel
        a_max = adapter.vehicle.max_acceleration
        limited = (math.copysign(cap, target) - state.speed) / dt
        return min(a_max, max(-a_max, limited))

    # ------------------------------------------------------------------ planning
    def _plan_from_here(self, adapter: EnvAdapter, why: str, give_up: bool = True) -> bool:
        """Plan from the car's pose; on success install a tracker and return True. When
        no plan converges the expert gives up (unless ``why`` is ``"correct"`` or not
        ``give_up``: then the current plan and tracker stay as they were). The gear asked
        for by :meth:`reset` holds for this planning only: later plans start from rest."""
        try:
            return self._plan_and_install(adapter, why, give_up)
        finally:
            self._episode.first_direction = None

    def _plan_and_install(self, adapter: EnvAdapter, why: str, give_up: bool) -> bool:
        ep = self._episode
        try:
            scenario = adapter.scenario()
        except EnvReadError:
            raise  # the env is not one the expert can read: a usage error, said clearly
        except Exception as error:  # e.g. a start pose in collision: report, do not crash
            log.exception("cannot build the scenario (%s)", why)
            self._give_up(f"cannot read the scenario: {error}")
            return False
        plan = None
        tried: list[float] = []  # planner margins tried in this planning event (m)
        if ep.margin_m is not None:
            plan = self._plan_with_margin(scenario, why, ep.margin_m, tried)
        if plan is None:  # no margin asked for, or none to be had: the settings' margin
            plan = self._plan_with_fallbacks(scenario, why, None)
        if plan is None:
            if why != "correct" and give_up:
                self._give_up(ep.plans[-1].reason if ep.plans else "no plan")
            return False
        try:
            tracker = TrackingController.from_plan(plan, adapter.vehicle, adapter.dt,
                                                   self.tracker_settings, adapter.lead_time_s,
                                                   adapter.steer_rate)
        except ValueError as error:
            self._give_up(f"plan cannot be tracked: {error}")
            return False
        clearance: tuple[np.ndarray, ...] = ()
        if self.settings.keep_margin:
            tracker, plan, clearance = self._keep_margin(adapter, scenario, why, tracker, plan,
                                                         tried)
        ep.tracker, ep.plan, ep.clearance = tracker, plan, clearance
        ep.noise_margin = self._noise_curvature_margin(scenario.vehicle)
        if self.settings.keep_margin:
            self._install_envelope(adapter)
        adapter.show_path(plan.trajectory.poses if plan.trajectory is not None else None)
        return True

    def _keep_margin(self, adapter: EnvAdapter, scenario: Scenario, why: str,
                     tracker: TrackingController, plan: Plan, tried: list[float]
                     ) -> tuple[TrackingController, Plan, tuple[np.ndarray, ...]]:
        """The plan to drive: ``plan``, or one made with more margin when not even
        creeping keeps ``plan``'s (and a converged plan with more clearance results)."""
        ep = self._episode
        clearance = self._measure_clearance(scenario, tracker.reference)
        wanted = self._margin_wanted(adapter, tracker.reference, clearance, self._bound())
        margin = self._worth_replanning(wanted, self._endpoint_clearance(scenario))
        if margin is None or (ep.margin_m is not None
                                  and margin < ep.margin_m + self.settings.margin.margin_step_m):
            return tracker, plan, clearance
        log.info("plan clearance %.3f m is below the tracking error bound: planning again "
                 "with margin %.3f m", wanted[1] if wanted else math.nan, margin)
        wider = self._plan_with_margin(scenario, why, margin, tried)
        if wider is None:
            return tracker, plan, clearance
        try:
            wider_tracker = TrackingController.from_plan(
                wider, adapter.vehicle, adapter.dt, self.tracker_settings, adapter.lead_time_s,
                adapter.steer_rate)
        except ValueError:
            return tracker, plan, clearance
        wider_clearance = self._measure_clearance(scenario, wider_tracker.reference)
        if min(float(np.min(c)) for c in wider_clearance) <= \
                min(float(np.min(c)) for c in clearance):
            return tracker, plan, clearance
        return wider_tracker, wider, wider_clearance

    def _plan_with_margin(self, scenario: Scenario, why: str, margin: float,
                          tried: list[float]) -> Plan | None:
        """A converged plan with the planner's margin ``margin`` (m), else a half or a
        quarter of it (one planning attempt each, each above the settings' own margin;
        margins within ``margin_step_m`` of one in ``tried`` are not tried again, and
        each one tried is added), or ``None``. Remembers the margin that worked
        (``margin_m``) and lowers the episode's ceiling to those that failed.

        Whether a margin is worth a plan was decided against the tight points' clearance
        (:meth:`_worth_replanning`), which between nodes can be far below the planner's
        margin: a plan with 1 mm clearance is worth replanning with a margin of 3 cm."""
        ep = self._episode
        step = self.settings.margin.margin_step_m
        for attempt in (margin, 0.5 * margin, 0.25 * margin):
            if attempt <= self.planner_settings.margin or attempt >= ep.margin_ceiling_m \
                    or any(abs(attempt - t) < step for t in tried):
                continue
            tried.append(attempt)
            plan = self._plan_with_fallbacks(scenario, f"{why} (margin)", attempt, 1)
            if plan is not None:
                ep.margin_m = attempt
                return plan
            ep.margin_ceiling_m = attempt
        return None

    def _plan_with_fallbacks(self, scenario: Scenario, why: str,
                             margin: float | None = None,
                             attempts: int | None = None) -> Plan | None:
        """The first converged plan of the fallback chain (its first ``attempts``
        entries; all by default), with the planner's ``margin`` raised to ``margin`` (m)
        when that is larger than the settings'."""
        ep = self._episode
        cfg = self.settings
        best: Plan | None = None
        started = time.perf_counter()
        base = self.planner_settings
        if margin is not None and margin > base.margin:
            base = base.with_(margin=float(margin))
        if ep.first_direction is not None:
            base = base.with_(first_direction=ep.first_direction)
        noise_margin = self._noise_curvature_margin(scenario.vehicle)
        for index, changes in enumerate(cfg.fallbacks[:attempts]):
            if index > 0 and time.perf_counter() - started > cfg.max_planning_time_s:
                log.warning("planning budget of %.0f s spent after %d attempts",
                            cfg.max_planning_time_s, index)
                break
            planner_changes = {k: v for k, v in changes.items() if k != "curvature_margin"}
            curvature_margin = float(changes.get("curvature_margin", cfg.curvature_margin))
            if noise_margin > 0.0:
                curvature_margin = min(curvature_margin + noise_margin, MAX_CURVATURE_MARGIN)
            try:
                settings = base.with_(**planner_changes)
            except (TypeError, ValueError) as error:
                log.warning("fallback %d %s is not valid planner settings: %s",
                            index, changes, error)
                continue
            recorded = dict(changes)
            if noise_margin > 0.0:
                recorded["curvature_margin"] = curvature_margin
            if settings.margin != self.planner_settings.margin:
                recorded["margin"] = settings.margin
            t0 = time.perf_counter()
            try:
                plan = self.planner.plan(_with_curvature_margin(scenario, curvature_margin),
                                         settings)
            except Exception as error:  # the planner must never crash the rollout
                log.exception("planner raised on fallback %d", index)
                plan = Plan("solver_error", f"planner raised {type(error).__name__}: {error}",
                            scenario.name)
            elapsed = time.perf_counter() - t0
            ep.planner_calls += 1
            ep.planning_time_s += elapsed
            ep.plans.append(PlanRecord(why, index, recorded, plan.status, plan.reason,
                                       elapsed, plan.path_length_m, plan.cusps))
            log.info("plan (%s, fallback %d %s): %s — %s in %.2f s", why, index, recorded,
                     plan.status, plan.reason, elapsed)
            if plan.converged and plan.trajectory is not None:
                return plan
            if plan.status == "bad_input":
                break  # the scenario itself is refused: no settings will help
            if (plan.trajectory is not None and plan.collision_free
                    and math.isfinite(plan.goal_error_m)
                    and (best is None or plan.goal_error_m < best.goal_error_m)):
                best = plan
        if (cfg.accept_unconverged and best is not None
                and best.goal_error_m <= cfg.unconverged_goal_error_m):
            log.info("using an unconverged, collision-free plan (%s)", best.status)
            return best
        return None

    def _give_up(self, reason: str) -> None:
        ep = self._episode
        log.warning("expert gives up: %s", reason)
        ep.phase = "gave_up"
        ep.plan = None
        ep.gave_up_reason = reason


def _with_curvature_margin(scenario: Scenario, margin: float) -> Scenario:
    """The scenario with a vehicle whose largest curvature is ``(1 - margin)`` times as big."""
    if margin <= 0.0:
        return scenario
    vehicle = scenario.vehicle
    steer = math.atan((1.0 - margin) * math.tan(vehicle.max_steer))
    return scenario.with_(vehicle=replace(vehicle, max_steer=steer))


def _ready(env: gym.Env) -> bool:
    """Whether the env can be read now (highway-env has no road before its first reset)."""
    u = getattr(env, "unwrapped", env)
    return not (hasattr(u, "road") and getattr(u, "road", None) is None)


def _batched(observation: Any) -> bool:
    """True for a vectorised observation (SB3 VecEnv: a leading batch axis)."""
    if isinstance(observation, Mapping):
        first = observation.get("observation")
        if first is None and observation:
            first = next(iter(observation.values()))
        return first is not None and np.ndim(first) == 2
    return observation is not None and np.ndim(observation) == 2
