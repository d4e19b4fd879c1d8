"""Tracking controller: turns a planned trajectory into acceleration and steering commands.

The reference (a planner :class:`~planner.result.Trajectory`, or any sampled path of the
rear-axle centre) is split at its cusps into segments of one driving direction. Each
segment is tracked by path (nearest point), not by time:

* **Speed.** A profile that accelerates from rest, cruises at the plan's segment speed
  (clipped to ``speed_fraction * max_speed``) and brakes to zero at the segment's end,
  with at most ``accel_fraction * max_acceleration``. The braking law is solved for the
  discrete policy step (the speed is held by a constant acceleration over ``dt``), so the
  car stops on the end point instead of short of it or past it. At a cusp the car stops,
  then the next segment starts in the other gear.
* **Steering.** A feedforward curvature (the reference's heading change over the distance
  the car will travel during the next step, divided by that distance) plus a feedback on
  the lateral and heading errors of the rear-axle centre. In arc length the error
  dynamics are a double integrator in both gears (``e' = d * theta_e``,
  ``(d * theta_e)' = kappa - kappa_ref`` with ``d = +-1`` the gear), so one law serves
  forward and reverse. Three laws are available (:data:`LATERAL_LAWS`):

  - ``"lqr"`` (default): discrete-time LQR on that double integrator, re-solved for the
    step length ``|v| dt`` (m) of the current step (weights matching a closed loop of
    natural frequency ``bandwidth / R_min`` per metre and damping ``damping``), applied
    to the error *predicted* at the end of the step with the feedforward alone, so
    curvature changes inside a 0.2 s step are seen before they bend the car off;
  - ``"rear_feedback"``: the nonlinear rear-wheel-feedback law (Samson), continuous
    gains ``k_e = w^2``, ``k_theta = 2 zeta w``, same feedforward;
  - ``"pure_pursuit"``: the arc through a look-ahead point on the path (behind the car
    when reversing), look-ahead ``lookahead_min_m + lookahead_gain * |v|``; no
    feedforward.

  The two feedback laws share the linearisation; ``lqr`` is the default for its
  step-length-aware gain and its prediction (the README's Agents section compares the
  three laws, measured).
* **Timing** (plans of the rate-limited car, ``TrackerSettings.plan_timing``). Such a
  plan stands or creeps where it turns the wheels, and slows where the steering must
  change fast; its path alone does not say so. A plan clock runs with the car: it
  advances ``dt`` a step, never behind the plan's time at the car's position nor more
  than ``timing_lead_m`` of the plan's travel ahead of where the car will be at the
  step's end (its position plus ``|v| dt``), and the car's speed is capped by the
  plan's at the clock. While the car stands its wheels go where the plan's are at
  the clock; in an env that turns the wheels at a bounded rate (``steer_rate``), while
  they are more than one step's turn from the plan's, the clock waits and the car stops
  for them (where the wheels reach any command within a step there is nothing to wait
  for: steering noise would only make the car stop and go). The stopping law may then
  brake as hard as the vehicle allows (the plan's speed keeps that limit). Once the
  clock is at a segment's end the cap is lifted, so the stopping law creeps the car the
  last centimetres to the end, or back to it.
* **Rate-limited wheels** (``steer_rate``: an env that turns the wheels towards the
  command at a bounded rate and then holds them, as park_env's ``steer_rate_limited``).
  The wheels then lead a plan's smooth ramp when the command is its end value; the
  command is chosen so that the wheels' ramp averages the wanted curvature over the step.

The controller works in physical units (m/s^2 and rad); an adapter of
:mod:`agents.expert.adapters` maps them to an env's normalised actions.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.linalg import solve_discrete_are

from park_env.checks import check_non_negative, check_positive
from park_env.kinematics import arc_step, count_cusps, wrap_angle
from park_env.vehicle import Vehicle

LateralLaw = Literal["lqr", "rear_feedback", "pure_pursuit"]
LATERAL_LAWS: tuple[str, ...] = ("lqr", "rear_feedback", "pure_pursuit")
PlanTiming = Literal["auto", "on", "off"]
PLAN_TIMINGS: tuple[str, ...] = ("auto", "on", "off")


@dataclass(frozen=True)
class VehicleState:
    """The state a tracker needs: rear-axle pose and signed speed.

    Attributes:
        x, y: rear-axle centre (m).
        heading: heading of the car body (rad).
        speed: signed speed of the rear-axle centre (m/s, negative when reversing).
        curvature: path curvature of the current steering (1/m); only needed with a
            ``lead_time_s``, plan timing or a ``steer_rate`` (see
            :class:`TrackingController`).
    """

    x: float
    y: float
    heading: float
    speed: float
    curvature: float = 0.0


@dataclass(frozen=True)
class TrackerSettings:
    """Knobs of :class:`TrackingController` (lengths in m, speeds in m/s, angles in rad)."""

    lateral_law: LateralLaw = "lqr"
    """One of :data:`LATERAL_LAWS`."""
    bandwidth: float = 1.0
    """Closed-loop natural frequency of the lateral error times the vehicle's minimum
    turning radius (dimensionless); the error decays over about ``R_min / bandwidth``
    metres of travel."""
    damping: float = 1.0
    """Damping ratio of the lateral loop (>= 0.71 for the LQR weights)."""
    lookahead_min_m: float = 0.5
    """Pure pursuit's smallest look-ahead distance (m), as a multiple of the minimum
    turning radius when ``lookahead_relative`` is True."""
    lookahead_gain: float = 0.3
    """Pure pursuit's look-ahead per unit speed (s)."""
    lookahead_relative: bool = True
    """Scale ``lookahead_min_m`` by the minimum turning radius."""
    speed_fraction: float = 0.8
    """Cruise speed cap as a fraction of ``vehicle.max_speed``."""
    min_speed_fraction: float = 0.4
    """The cruise speed never drops below this fraction of the cap, whatever the plan's
    speed on the segment."""
    use_plan_speed: bool = True
    """Cruise at the plan's largest ``|v|`` on each segment (clipped to the cap and
    floor); otherwise always at the cap."""
    accel_fraction: float = 0.5
    """Acceleration used by the speed profile, as a fraction of
    ``vehicle.max_acceleration`` (commands may use the full value to correct)."""
    cusp_tolerance_m: float = 0.05
    """At a cusp the next segment starts once the car is stopped within this distance
    (m) of (or past) the segment's end."""
    goal_tolerance_m: float = 0.01
    """At the goal the car creeps forward or back until it is within this distance (m)
    along the path, then holds."""
    stop_speed: float = 0.01
    """Speeds below this count as stopped (m/s)."""
    search_back_m: float = 0.5
    """How far back of the last match the nearest-point search along the segment looks
    (m); the window also grows with speed."""
    search_ahead_m: float = 1.0
    """How far ahead of the last match the nearest-point search looks (m)."""
    plan_timing: PlanTiming = "auto"
    """Follow the plan's own timing as well as its path (see "Timing" in the module
    doc): ``"auto"`` for plans of the rate-limited car (whose speed and steering keep the
    vehicle's acceleration and steering-rate limits), ``"on"``, or ``"off"``."""
    timing_lead_m: float = 0.05
    """With plan timing, the plan's clock may run ahead of the car's position at the end
    of the step by as much as the plan takes to cover this distance (m): the time it
    stands or creeps there to turn the wheels."""
    wheel_wait_slack_steps: int = 5
    """A car standing for its wheels waits at most as many steps as the wheels need to
    turn to the plan's angle at the env's rate (``steer_rate``), plus this many; then it
    drives on.
    Clean wheels always arrive in time; noisy steering (steering noise, bias) keeps them
    a little off for good, and the car would stand still to the time limit."""

    def __post_init__(self) -> None:
        if self.plan_timing not in PLAN_TIMINGS:
            raise ValueError(
                f"plan_timing must be one of {PLAN_TIMINGS}, got {self.plan_timing!r}"
            )
        if self.lateral_law not in LATERAL_LAWS:
            raise ValueError(
                f"lateral_law must be one of {LATERAL_LAWS}, got {self.lateral_law!r}"
            )
        check_positive(self, ("bandwidth", "speed_fraction", "accel_fraction",
                              "lookahead_min_m", "cusp_tolerance_m", "goal_tolerance_m",
                              "stop_speed", "search_back_m", "search_ahead_m",
                              "timing_lead_m"))
        check_non_negative(self, ("damping", "lookahead_gain", "min_speed_fraction",
                                  "wheel_wait_slack_steps"))
        if self.lateral_law == "lqr" and self.damping < 1 / math.sqrt(2):
            raise ValueError(f"the LQR weights need damping >= 0.71, got {self.damping!r}")
        if self.speed_fraction > 1 or self.accel_fraction > 1 or self.min_speed_fraction > 1:
            raise ValueError("speed_fraction, accel_fraction, min_speed_fraction must be <= 1")


# ---------------------------------------------------------------------------- reference
@dataclass(frozen=True)
class Segment:
    """One stretch of the reference driven in one gear.

    Attributes (equal-length arrays, at least two samples):
        s: arc length from the segment's start (m), strictly increasing.
        x, y: rear-axle centre (m).
        heading: car heading (rad), unwrapped (continuous).
        curvature: path curvature (1/m), ``heading' = direction * curvature`` per metre.
        speed: the plan's ``|v|`` (m/s), a guide for the cruise speed.
        direction: +1 forward, -1 reverse.
        time: the plan's time at each sample (s), or ``None`` (a path without timing);
            where the plan stands (turning the wheels) only its last sample is kept, so
            the time jumps there.
        steer: the plan's steering angle at each sample (rad), with ``time``.
    """

    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    curvature: np.ndarray
    speed: np.ndarray
    direction: int
    time: np.ndarray | None = None
    steer: np.ndarray | None = None

    @property
    def length(self) -> float:
        """Arc length of the segment (m)."""
        return float(self.s[-1])

    @property
    def end_pose(self) -> np.ndarray:
        """``[x, y, heading]`` at the segment's end (m, m, rad)."""
        return np.array([self.x[-1], self.y[-1], self.heading[-1]])

    def heading_at(self, s: float | np.ndarray) -> float | np.ndarray:
        """Reference heading (rad) at arc length ``s``; constant beyond the ends."""
        return np.interp(s, self.s, self.heading)


@dataclass(frozen=True)
class Reference:
    """A reference path split at its cusps: a sequence of :class:`Segment` (see module doc)."""

    segments: tuple[Segment, ...]

    @property
    def goal(self) -> np.ndarray:
        """``[x, y, heading]`` at the end of the last segment (m, m, rad)."""
        return self.segments[-1].end_pose

    @property
    def cusps(self) -> int:
        """Gear changes, counted as everywhere (:func:`park_env.kinematics.count_cusps`)."""
        return count_cusps([seg.direction for seg in self.segments],
                           [seg.length for seg in self.segments])

    @property
    def length(self) -> float:
        """Total arc length (m)."""
        return float(sum(seg.length for seg in self.segments))

    def poses(self) -> np.ndarray:
        """All samples ``[x, y, heading]`` (N, 3), for drawing."""
        return np.vstack([
            np.stack([seg.x, seg.y, seg.heading], axis=1) for seg in self.segments
        ])

    @classmethod
    def from_samples(
        cls,
        x: Sequence[float] | np.ndarray,
        y: Sequence[float] | np.ndarray,
        heading: Sequence[float] | np.ndarray,
        v: Sequence[float] | np.ndarray,
        curvature: Sequence[float] | np.ndarray | None = None,
        min_travel_m: float = 1e-3,
        t: Sequence[float] | np.ndarray | None = None,
        steer: Sequence[float] | np.ndarray | None = None,
    ) -> Reference:
        """Split dense samples of the rear-axle centre at the sign changes of ``v``.

        Args:
            x, y, heading: samples (m, m, rad), at most a few cm apart.
            v: signed speed at each sample (m/s); only its sign (the gear) and magnitude
                (the cruise-speed guide) are used. Where ``v`` is 0 at an interval the
                gear comes from the displacement along the heading.
            curvature: path curvature at each sample (1/m); derived from the headings
                when ``None``.
            min_travel_m: stretches shorter than this merge into their neighbours (the
                segments to track; :attr:`cusps` counts gear changes as everywhere).
            t, steer: the plan's time (s) and steering angle (rad) at each sample, both
                or neither (see :attr:`Segment.time`).

        Raises:
            ValueError: fewer than two samples, non-finite values, or no motion.
        """
        X = np.asarray(x, dtype=float)
        Y = np.asarray(y, dtype=float)
        H = np.unwrap(np.asarray(heading, dtype=float))
        V = np.asarray(v, dtype=float)
        n = len(X)
        if n < 2 or not (len(Y) == len(H) == len(V) == n):
            raise ValueError(f"reference needs >= 2 samples of equal length, got {n}")
        arrays = [X, Y, H, V]
        if curvature is not None:
            K = np.asarray(curvature, dtype=float)
            if len(K) != n:
                raise ValueError("curvature must have one value per sample")
            arrays.append(K)
        if (t is None) != (steer is None):
            raise ValueError("t and steer go together: give both or neither")
        timing = None
        if t is not None:
            timing = (np.asarray(t, dtype=float), np.asarray(steer, dtype=float))
            if any(len(a) != n for a in timing):
                raise ValueError("t and steer must have one value per sample")
            if np.any(np.diff(timing[0]) < 0):
                raise ValueError("t must not decrease")
            arrays.extend(timing)
        if not all(np.all(np.isfinite(a)) for a in arrays):
            raise ValueError("reference samples contain NaN or inf")

        dx, dy = np.diff(X), np.diff(Y)
        ds = np.hypot(dx, dy)
        along = dx * np.cos(H[:-1]) + dy * np.sin(H[:-1])
        v_mid = 0.5 * (V[1:] + V[:-1])
        gear = np.where(np.abs(v_mid) > 1e-9, np.sign(v_mid), np.sign(along)).astype(int)
        moving = ds > 1e-12
        if not moving.any():
            raise ValueError("reference does not move: every sample is at the same place")
        # Intervals without a gear (no motion) take the previous gear (or the next one).
        gear = np.where(moving & (gear != 0), gear, 0)
        last = 0
        for i in range(len(gear)):
            if gear[i] == 0:
                gear[i] = last
            else:
                last = gear[i]
        first = next(g for g in gear if g != 0)
        gear[gear == 0] = first

        # Runs of one gear; runs shorter than min_travel_m merge into the previous run.
        runs: list[list[int]] = []  # [gear, first interval, last interval (inclusive)]
        for i, g in enumerate(gear):
            if runs and runs[-1][0] == g:
                runs[-1][2] = i
            else:
                runs.append([int(g), i, i])
        merged: list[list[int]] = []
        for run in runs:
            travel = float(ds[run[1]:run[2] + 1].sum())
            if merged and (travel < min_travel_m or merged[-1][0] == run[0]):
                merged[-1][2] = run[2]
            else:
                merged.append(run)
        if len(merged) > 1:
            head_travel = float(ds[merged[0][1]:merged[0][2] + 1].sum())
            if head_travel < min_travel_m:  # a tiny first run joins the second
                merged[1][1] = merged[0][1]
                merged.pop(0)

        segments = []
        for g, i0, i1 in merged:
            idx = np.arange(i0, i1 + 2)  # samples i0 .. i1 + 1
            if timing is None:  # of samples at one place, the first
                keep = np.concatenate([[True], ds[i0:i1 + 1] > 1e-9])
            else:  # the last: when the plan, its wheels turned, moves on
                keep = np.concatenate([ds[i0:i1 + 1] > 1e-9, [True]])
            idx = idx[keep]
            if len(idx) < 2:
                continue
            s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(X[idx]), np.diff(Y[idx])))])
            if curvature is not None:
                kappa = K[idx]
            else:
                kappa = g * np.gradient(H[idx], s) if len(idx) > 2 else np.full(
                    len(idx), g * (H[idx][1] - H[idx][0]) / max(s[-1], 1e-12)
                )
            segments.append(Segment(
                s=s, x=X[idx], y=Y[idx], heading=H[idx], curvature=kappa,
                speed=np.abs(V[idx]), direction=g,
                time=None if timing is None else timing[0][idx],
                steer=None if timing is None else timing[1][idx],
            ))
        if not segments:
            raise ValueError("reference does not move far enough to track")
        return cls(tuple(segments))

    @classmethod
    def from_trajectory(cls, trajectory, timed: bool = False) -> Reference:
        """Build from a planner :class:`~planner.result.Trajectory` (dense, rear-axle);
        ``timed`` keeps the plan's times and steering angles too."""
        return cls.from_samples(trajectory.x, trajectory.y, trajectory.heading, trajectory.v,
                                trajectory.curvature,
                                t=trajectory.t if timed else None,
                                steer=trajectory.steer if timed else None)

    @classmethod
    def from_arcs(
        cls,
        start: Sequence[float],
        arcs: Sequence[tuple[float, float]],
        speed: float = 1.0,
        step_m: float = 0.02,
    ) -> Reference:
        """A hand-built reference of constant-curvature pieces.

        Args:
            start: ``(x, y, heading)`` of the rear-axle centre (m, m, rad).
            arcs: ``(signed length m, curvature 1/m)`` per piece; a negative length
                is driven in reverse.
            speed: cruise-speed guide (m/s).
            step_m: sample spacing (m).
        """
        pose = np.asarray(start, dtype=float)
        xs, ys, hs, vs, ks = [pose[0]], [pose[1]], [pose[2]], [0.0], [0.0]
        for length, kappa in arcs:
            if abs(length) < 1e-12:
                continue
            d = math.copysign(1.0, length)
            n = max(2, math.ceil(abs(length) / step_m))
            ds = np.linspace(0.0, abs(length), n + 1)[1:]
            poses = arc_step(np.broadcast_to(pose, (n, 3)), d * ds, kappa, 1.0)
            xs.extend(poses[:, 0])
            ys.extend(poses[:, 1])
            hs.extend(poses[:, 2])
            if len(vs) == 1:  # the start sample takes the first piece's gear and curvature
                vs[0], ks[0] = d * speed, kappa
            vs.extend([d * speed] * n)
            ks.extend([kappa] * n)
            pose = poses[-1]
        return cls.from_samples(xs, ys, hs, vs, ks)


# ---------------------------------------------------------------------------- controller
@dataclass(frozen=True)
class TrackingError:
    """Errors of the car against the reference at the last command.

    Attributes:
        lateral_m: signed offset of the rear-axle centre from the path, left positive (m).
        heading_rad: car heading minus path heading, wrapped (rad).
        remaining_m: distance left along the current segment (m; negative past its end).
        segment: index of the current segment.
        progress_m: arc length of the nearest point on the current segment (m).
    """

    lateral_m: float = 0.0
    heading_rad: float = 0.0
    remaining_m: float = math.inf
    segment: int = 0
    progress_m: float = 0.0


@dataclass(frozen=True)
class TrackingCommand:
    """One command in physical units.

    Attributes:
        acceleration: signed longitudinal acceleration (m/s^2).
        steer: front-wheel angle (rad), positive left.
        curvature: the curvature that steer gives (1/m).
        target_speed: the speed aimed at for the end of the step (m/s, signed).
        finished: the car is stopped at the end of the last segment.
    """

    acceleration: float
    steer: float
    curvature: float
    target_speed: float
    finished: bool = False


@functools.lru_cache(maxsize=4096)
def _lqr_gain(h: float, q_e: float, q_theta: float, r: float) -> tuple[float, float]:
    """``(R + B'PB)^-1 B'P`` of the arc-length double integrator with step ``h`` (m).

    ``P`` solves the discrete algebraic Riccati equation of ``A = [[1, h], [0, 1]]``,
    ``B = [h^2 / 2, h]'``, ``Q = diag(q_e, q_theta) h``, ``R = r h``; the LQR gain is this
    row times ``A``. Applied to the predicted next error it gives the same law.
    """
    A = np.array([[1.0, h], [0.0, 1.0]])
    B = np.array([[0.5 * h * h], [h]])
    Q = np.diag([q_e, q_theta]) * h
    R = np.array([[r * h]])
    P = solve_discrete_are(A, B, Q, R)
    G = np.linalg.solve(R + B.T @ P @ B, B.T @ P)
    return float(G[0, 0]), float(G[0, 1])


def _ramp_command(mean: float, current: float, reach: float) -> float:
    """The steering command (rad) whose ramp gives the wheel angle ``mean`` on average
    over a step, from ``current``, in an env that turns the wheels towards the command
    by at most ``reach`` (rad) a step and then holds: ``D = c - current`` with
    ``|D| <= reach`` averages ``current + D - D |D| / (2 reach)``. A mean beyond
    ``reach / 2`` away is out of reach; the whole step's ramp is commanded."""
    wanted = mean - current
    if abs(wanted) >= reach / 2:
        return current + math.copysign(reach, wanted)
    return current + math.copysign(reach - math.sqrt(reach * reach - 2 * reach * abs(wanted)),
                                   wanted)


@dataclass
class _SegmentCursor:
    index: int = 0
    progress: float = 0.0


class TrackingController:
    """Follows a :class:`Reference` with a car of ``vehicle`` at a policy step ``dt`` (s).

    Call :meth:`command` once per policy step with the current state; it returns a
    :class:`TrackingCommand` and updates :attr:`error`, :attr:`segment_index` and
    :attr:`finished`. The controller assumes the command is held for ``dt`` seconds and
    that steering takes effect at once (as in park_env and highway-env), or, with
    ``steer_rate`` (rad/s), that the env turns the wheels towards it at that rate.
    """

    def __init__(
        self,
        reference: Reference,
        vehicle: Vehicle,
        dt: float,
        settings: TrackerSettings | None = None,
        lead_time_s: float = 0.0,
        steer_rate: float | None = None,
    ) -> None:
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a finite positive number of seconds, got {dt!r}")
        self.reference = reference
        self.vehicle = vehicle
        self.dt = float(dt)
        self.settings = settings or TrackerSettings()
        if not (math.isfinite(lead_time_s) and lead_time_s >= 0):
            raise ValueError(f"lead_time_s must be a finite number >= 0, got {lead_time_s!r}")
        self.lead_time_s = float(lead_time_s)
        if steer_rate is not None and not (math.isfinite(steer_rate) and steer_rate > 0):
            raise ValueError(f"steer_rate must be None or a finite positive number of rad/s, "
                             f"got {steer_rate!r}")
        self.steer_rate = None if steer_rate is None else float(steer_rate)
        s = self.settings
        r_min = vehicle.min_turning_radius
        self._omega = s.bandwidth / r_min  # natural frequency per metre of travel (1/m)
        self._lookahead = s.lookahead_min_m * (r_min if s.lookahead_relative else 1.0)
        self._cap = s.speed_fraction * vehicle.max_speed
        self._timed = s.plan_timing != "off" and all(
            seg.time is not None for seg in reference.segments)
        self._clock: tuple[int, float] | None = None  # (segment, plan time) with timing
        # a wait for the wheels at a stand: (segment, steps waited, steps allowed)
        self._wheel_wait: tuple[int, int, int] | None = None
        # a timed plan's speed keeps the vehicle's acceleration limit: the stopping law
        # may brake as hard as the plan does, so that the car keeps to its schedule
        self._accel = (1.0 if self._timed else s.accel_fraction) * vehicle.max_acceleration
        self._cruise = tuple(self._cruise_speed(seg) for seg in reference.segments)
        self._cursor = _SegmentCursor()
        self.error = TrackingError()
        self.finished = False
        self._last_steer = 0.0

    # ------------------------------------------------------------------ public
    @classmethod
    def from_plan(cls, plan, vehicle: Vehicle, dt: float,
                  settings: TrackerSettings | None = None,
                  lead_time_s: float = 0.0,
                  steer_rate: float | None = None) -> TrackingController:
        """A controller for a :class:`~planner.result.Plan` (its dense trajectory), with
        the plan's timing where ``settings.plan_timing`` asks for it."""
        if plan.trajectory is None:
            raise ValueError(f"plan has no trajectory (status {plan.status!r}: {plan.reason})")
        timing = (settings or TrackerSettings()).plan_timing
        timed = timing == "on" or (timing == "auto"
                                    and getattr(plan, "model", "") == "rate_limited")
        return cls(Reference.from_trajectory(plan.trajectory, timed=timed), vehicle, dt,
                   settings, lead_time_s, steer_rate)

    @property
    def last_steer(self) -> float:
        """The front-wheel angle (rad) of the last command (0 before the first)."""
        return self._last_steer

    @property
    def segment_index(self) -> int:
        """Index of the segment being tracked."""
        return self._cursor.index

    def reset(self) -> None:
        """Start again from the first segment."""
        self._cursor = _SegmentCursor()
        self.error = TrackingError()
        self.finished = False
        self._clock = None
        self._wheel_wait = None

    def command(self, state: VehicleState) -> TrackingCommand:
        """The acceleration (m/s^2) and steering (rad) for the next ``dt`` seconds."""
        if self.lead_time_s > 0.0:  # track the motion heading (see the class doc)
            state = VehicleState(
                state.x, state.y,
                state.heading - state.speed * state.curvature * self.lead_time_s,
                state.speed, state.curvature,
            )
        segments = self.reference.segments
        stop = self.settings.stop_speed
        while True:
            seg = segments[self._cursor.index]
            last = self._cursor.index == len(segments) - 1
            error = self._errors(seg, state)
            stopped = abs(state.speed) <= stop
            if not last and stopped and error.remaining_m <= self.settings.cusp_tolerance_m:
                self._cursor = _SegmentCursor(index=self._cursor.index + 1)
                continue
            break
        self.error = error
        done = last and stopped and abs(error.remaining_m) <= self.settings.goal_tolerance_m
        if done:
            self.finished = True
        if self.finished:
            return self._hold(state)
        target = self._target_speed(seg, error, state, last)
        if self._timed:
            target = math.copysign(min(abs(target), self._timed_speed(seg, error, state)),
                                   target)
        accel = (target - state.speed) / self.dt
        a_max = self.vehicle.max_acceleration
        accel = min(a_max, max(-a_max, accel))
        v_end = state.speed + accel * self.dt
        travel = abs(self._step_distance(state.speed, v_end))  # distance of this step (m)
        L = self.vehicle.wheelbase
        standing = abs(state.speed) <= self.settings.stop_speed and travel <= 1e-3
        if self._timed and standing:
            # the car stands: the wheels go where the plan's are (no motion to correct)
            kappa = self._planned_curvature(seg, error, state, travel)
        else:
            kappa = self._curvature(seg, error, state, travel, v_end)
        k_max = self.vehicle.max_curvature
        kappa = min(k_max, max(-k_max, kappa))
        steer = math.atan(kappa * L)
        if self.steer_rate is not None and not standing:
            # ``kappa`` is the curvature wanted over the step: the command that gives it
            # as the mean of the wheels' ramp, which runs at the rate and then holds
            steer = min(self.vehicle.max_steer, max(-self.vehicle.max_steer, _ramp_command(
                steer, math.atan(state.curvature * L), self.steer_rate * self.dt)))
            kappa = math.tan(steer) / L
        self._last_steer = steer
        return TrackingCommand(accel, steer, kappa, target)

    # ------------------------------------------------------------------ speed
    def _cruise_speed(self, seg: Segment) -> float:
        s = self.settings
        cap = self._cap
        if not s.use_plan_speed:
            return cap
        guide = float(np.max(seg.speed)) if len(seg.speed) else cap
        return min(cap, max(guide, s.min_speed_fraction * cap))

    def _step_distance(self, v0: float, v1: float) -> float:
        """Signed distance (m) of a step whose speed ramps from ``v0`` to ``v1`` (m/s):
        ``(v0 + v1) / 2 * dt``, less ``(v1 - v0) * tau`` for an env that lags by ``tau``
        (Euler substeps use each substep's starting speed)."""
        return 0.5 * (v0 + v1) * self.dt - (v1 - v0) * self.lead_time_s

    def _brake_speed(self, remaining: float, v0: float) -> float:
        """Largest speed (m/s) at the end of this step from which the car can still stop
        in ``remaining`` metres braking at the profile's deceleration ``a``, given that the
        step itself travels :meth:`_step_distance`: the root of
        ``v1^2 / (2 a) + c v1 = remaining - b v0`` with ``c = dt/2 - tau``, ``b = dt/2 + tau``.
        """
        a = self._accel
        c = 0.5 * self.dt - self.lead_time_s
        rest = remaining - v0 * (0.5 * self.dt + self.lead_time_s)
        if rest <= 0.0:
            return max(0.0, rest / c) if c > 0 else 0.0  # stop as close as possible
        continuous = a * (-c + math.sqrt(c * c + 2.0 * rest / a))
        # At low speed the car stops within one step, which travels v1 (dt/2 + tau):
        # this step plus that stop cover exactly ``remaining`` when v1 = rest / dt. Without
        # this bound a car creeping the last centimetres overshoots, creeps back and
        # cycles (seen in highway-env at 5 Hz).
        return min(continuous, rest / self.dt)

    def _target_speed(self, seg: Segment, error: TrackingError, state: VehicleState,
                      last: bool) -> float:
        """Signed speed to reach at the end of the step (m/s)."""
        remaining = error.remaining_m
        d = seg.direction
        v_along = d * state.speed  # speed in the segment's gear (m/s)
        sign = 1.0
        if remaining < 0.0 and last:
            sign, remaining, v_along = -1.0, -remaining, -v_along  # creep back to the goal
        remaining = max(remaining, 0.0)
        v1 = min(self._cruise[self._cursor.index], self._brake_speed(remaining, max(v_along, 0.0)))
        return d * sign * v1

    def _timed_speed(self, seg: Segment, error: TrackingError, state: VehicleState) -> float:
        """The plan's speed (m/s) where its clock will be at the end of this step.

        The clock advances by ``dt`` a step, but no farther than the plan's time
        ``timing_lead_m`` ahead of where the car will be at the step's end (its position
        plus ``|v| dt``) and no less than its time at the position. With rate-limited
        wheels (``steer_rate``), while they are more than one step's turn away from the
        plan's, the clock waits and the car stops for them. Where the plan stands to turn
        the wheels the car so waits for them, and where it creeps the car creeps."""
        assert seg.time is not None and seg.steer is not None
        index = self._cursor.index
        if self._clock is None or self._clock[0] != index:
            self._clock = (index, float(seg.time[0]))
        clock = self._clock[1]
        here = float(np.interp(error.progress_m, seg.s, seg.time))
        # the clock is for the end of the step: bounded by where the car will be then
        reach = abs(state.speed) * self.dt + self.settings.timing_lead_m
        ahead = float(np.interp(error.progress_m + reach, seg.s, seg.time))
        rate = self.steer_rate  # wheels that jump to the command need no wait
        wheels = math.atan(state.curvature * self.vehicle.wheelbase)
        # where the plan's wheels are now: at the car's place when it moves; when it
        # stands, at the clock (the plan may stand there turning them), or at its place
        # if that is later: a car stopped a few cm into a segment that starts with such
        # a stand (short of a cusp) is past the stand by its place but not by its wheels
        standing = abs(state.speed) <= self.settings.stop_speed
        now = max(clock, here) if standing else min(clock, here)
        planned = float(np.interp(now, seg.time, seg.steer))
        ready = rate is None or abs(wheels - planned) <= rate * self.dt + 1e-3
        if ready:
            self._wheel_wait = None
        else:  # the wait ends when the wheels are there, or had time enough to be
            if self._wheel_wait is None or self._wheel_wait[0] != index:
                allowed = (math.ceil(abs(wheels - planned) / (rate * self.dt))
                           + self.settings.wheel_wait_slack_steps)
                self._wheel_wait = (index, 0, allowed)
            _, waited, allowed = self._wheel_wait
            ready = waited >= allowed  # noise keeps the wheels off: drive on
            self._wheel_wait = (index, waited + 1, allowed)
        if not ready:  # wait for the wheels
            self._clock = (index, max(clock, here))
            return 0.0
        clock = max(min(clock + self.dt, ahead), here)
        self._clock = (index, clock)
        if clock >= float(seg.time[-1]):
            # The plan's clock is at the segment's end, where the plan stands: what is
            # left (a car stopped short of the end, or past it) is the stopping law's
            # creep. Capped by the plan's speed there (0), the car would stand for good.
            return math.inf
        return float(np.interp(clock, seg.time, seg.speed))

    def _planned_curvature(self, seg: Segment, error: TrackingError, state: VehicleState,
                           travel: float) -> float:
        """The curvature (1/m) of the plan's steering at its clock (where it may stand
        turning the wheels)."""
        assert self._clock is not None and seg.time is not None and seg.steer is not None
        return (math.tan(float(np.interp(self._clock[1], seg.time, seg.steer)))
                / self.vehicle.wheelbase)

    def _hold(self, state: VehicleState) -> TrackingCommand:
        a_max = self.vehicle.max_acceleration
        accel = min(a_max, max(-a_max, -state.speed / self.dt))
        steer = self._last_steer
        kappa = math.tan(steer) / self.vehicle.wheelbase
        return TrackingCommand(accel, steer, kappa, 0.0, finished=True)

    # ------------------------------------------------------------------ geometry
    def _project(self, seg: Segment, x: float, y: float, heading: float, around: float,
                 reach: float) -> tuple[float, float, float, float]:
        """Nearest point of ``seg`` to (x, y) with arc length in
        ``[around - search_back_m, around + reach]``.

        Returns ``(s*, lateral m (left +), heading error rad, along m)``; ``along`` is the
        offset along the path tangent, non-zero only beyond the segment's ends.
        """
        back = self.settings.search_back_m
        lo = np.searchsorted(seg.s, around - back, side="right") - 1
        hi = np.searchsorted(seg.s, around + reach, side="left") + 1
        lo, hi = max(int(lo), 0), min(int(hi), len(seg.s))
        if hi - lo < 2:
            lo, hi = max(0, min(lo, len(seg.s) - 2)), min(len(seg.s), max(hi, lo + 2))
        px, py = seg.x[lo:hi], seg.y[lo:hi]
        ax, ay = px[:-1], py[:-1]
        bx, by = px[1:] - ax, py[1:] - ay
        length2 = bx * bx + by * by
        with np.errstate(invalid="ignore", divide="ignore"):
            t = ((x - ax) * bx + (y - ay) * by) / length2
        t = np.clip(np.nan_to_num(t), 0.0, 1.0)
        cx, cy = ax + t * bx, ay + t * by
        j = int(np.argmin((x - cx) ** 2 + (y - cy) ** 2))
        s_star = float(seg.s[lo + j] + t[j] * (seg.s[lo + j + 1] - seg.s[lo + j]))
        h_ref = float(seg.heading_at(s_star))
        ch, sh = math.cos(h_ref), math.sin(h_ref)
        ox, oy = x - float(cx[j]), y - float(cy[j])
        return (s_star, -sh * ox + ch * oy, float(wrap_angle(heading - h_ref)),
                ch * ox + sh * oy)

    def _errors(self, seg: Segment, state: VehicleState) -> TrackingError:
        """Nearest point on ``seg`` around the last match, and the errors there."""
        cursor = self._cursor
        reach = self.settings.search_ahead_m + 3.0 * abs(state.speed) * self.dt
        s_star, lateral, heading_error, along = self._project(
            seg, state.x, state.y, state.heading, cursor.progress, reach
        )
        cursor.progress = s_star
        return TrackingError(
            lateral_m=float(lateral),
            heading_rad=heading_error,
            remaining_m=float(seg.length - s_star - seg.direction * along),
            segment=cursor.index,
            progress_m=s_star,
        )

    def _feedforward(self, seg: Segment, s_star: float, travel: float) -> float:
        """Mean curvature (1/m) of the reference over the next ``travel`` metres."""
        h = max(travel, 1e-3)
        dtheta = float(seg.heading_at(s_star + h) - seg.heading_at(s_star))  # 0 past the end
        return seg.direction * dtheta / h

    def _curvature(self, seg: Segment, error: TrackingError, state: VehicleState,
                   travel: float, v_end: float) -> float:
        law = self.settings.lateral_law
        d = seg.direction
        e, th = error.lateral_m, error.heading_rad
        if law == "pure_pursuit":
            return self._pure_pursuit(seg, error, state)
        tau = self.lead_time_s
        kappa_ff = self._feedforward(seg, error.progress_m + tau * abs(state.speed), travel)
        lag_change = (v_end - state.speed) * tau  # change of the heading lag per unit kappa
        if tau > 0.0 and travel > 1e-6:
            factor = 1.0 - d * lag_change / travel
            kappa_ff /= min(1.25, max(0.8, factor))  # creeping from rest: keep it modest
        w, zeta = self._omega, self.settings.damping
        if law == "lqr":
            q_e = w ** 4
            q_th = (4.0 * zeta * zeta - 2.0) * w * w
            h = round(max(travel, 1e-3 * self.vehicle.min_turning_radius), 4)
            g1, g2 = _lqr_gain(h, q_e, q_th, 1.0)
            # Predict the errors at the end of the step (feedforward only, exact arc) and
            # apply the one-step LQR law to that prediction: u = -(R + B'PB)^-1 B'P z1.
            # In the linear case z1 = A z and this is the usual u = -K z; the prediction
            # adds what the reference does within the step (curvature changes).
            end = arc_step(np.array([state.x, state.y, state.heading]), d * h, kappa_ff, 1.0)
            heading_end = float(end[2]) - kappa_ff * lag_change  # motion heading (tau > 0)
            s1, e1, th1, _ = self._project(seg, float(end[0]), float(end[1]), heading_end,
                                           error.progress_m, h + self.settings.search_ahead_m)
            return kappa_ff - g1 * e1 - g2 * d * th1
        # rear_feedback (Samson): kappa = k_r cos(th)/(1 - k_r e) - k_th d th - k_e e sinc(th)
        k_e, k_th = w * w, 2.0 * zeta * w
        denom = max(1.0 - kappa_ff * e, 0.2)
        sinc = math.sin(th) / th if abs(th) > 1e-6 else 1.0
        return kappa_ff * math.cos(th) / denom - k_th * d * th - k_e * e * sinc

    def _pure_pursuit(self, seg: Segment, error: TrackingError, state: VehicleState) -> float:
        look = self._lookahead + self.settings.lookahead_gain * abs(state.speed)
        s_target = error.progress_m + look
        if s_target <= seg.length:
            tx = float(np.interp(s_target, seg.s, seg.x))
            ty = float(np.interp(s_target, seg.s, seg.y))
        else:  # extend the path straight beyond its end, in the direction of motion
            extra = s_target - seg.length
            h_end = float(seg.heading[-1])
            tx = float(seg.x[-1]) + seg.direction * extra * math.cos(h_end)
            ty = float(seg.y[-1]) + seg.direction * extra * math.sin(h_end)
        dx, dy = tx - state.x, ty - state.y
        ch, sh = math.cos(state.heading), math.sin(state.heading)
        xt, yt = ch * dx + sh * dy, -sh * dx + ch * dy  # target in the car frame
        dist2 = xt * xt + yt * yt
        if dist2 < 1e-9:
            return 0.0
        return 2.0 * yt / dist2
