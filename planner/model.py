"""The car model seen by the optimiser: sizes, dynamics, Jacobians, bounds, scaling.

Every part of the planner that depends on what the state and the control are asks the
model: the discretisation (dynamics and Jacobians), the subproblem (sizes, bounds,
boundary conditions, scaling), the SCvx loop and the plan record (the dense rollout).
A new car is one new class that satisfies :class:`CarModel`, plus its tests.

Conventions shared by every model:

- the first three states are the pose ``[x, y, heading]`` (m, m, rad) of the rear-axle
  centre: obstacle and bound rows constrain these;
- each section runs on normalised time ``tau in [0, 1]`` with its own duration
  ``sigma`` (s), so the dynamics in ``tau`` are ``x' = sigma * f(x, u)`` (time dilation);
- controls are first-order hold between nodes;
- functions are vectorised over a leading axis of nodes or intervals.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from planner.scaling import Scaling

if TYPE_CHECKING:
    from park_env.vehicle import Vehicle
    from planner.discretisation import Layout

#: The pose states every model starts with: x, y (m) and heading (rad).
POSE = slice(0, 3)
#: Largest heading change between two samples of a dense rollout (rad). With a curvature
#: of at most 1/m, as every preset car has, ``step_m`` of travel decides alone.
MAX_TURN_PER_SAMPLE = 0.05


@dataclass(frozen=True)
class Samples:
    """A dense re-simulation: times t (n,) in s, states (n, n_x), controls (n, n_u) and
    the section index of each sample, the first sample at the start."""

    t: np.ndarray
    states: np.ndarray
    controls: np.ndarray
    section: np.ndarray


@dataclass(frozen=True)
class NodeBounds:
    """Per-node box bounds in physical units; ``inf`` entries are not constrained.

    Attributes: x_lo, x_hi (N, n_x); u_lo, u_hi (N, n_u).
    """

    x_lo: np.ndarray
    x_hi: np.ndarray
    u_lo: np.ndarray
    u_hi: np.ndarray

    def clip(self, X: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A guess moved inside the box (a reference outside it cannot be converged to)."""
        return np.clip(X, self.x_lo, self.x_hi), np.clip(U, self.u_lo, self.u_hi)


class CarModel(Protocol):
    """What the planner needs to know about a car (see the module docstring).

    Attributes:
        name: what the planner's settings call it (``PlannerSettings.model``).
        state_names / control_names: the components, in order, with the pose first.
        rest: ``("x" | "u", index)`` entries that are zero at the start and at the end of
            the manoeuvre (the car stands still).
        rest_at_start: entries that are zero at the start only (the rate-limited car
            starts with straight wheels; where it ends them is free).
        join_controls: control indices that are continuous where sections meet (states
            always are); ``steer_join_controls`` adds to them when the steering must be
            continuous at joins too.
        limits_kept: the vehicle limits (names of :class:`planner.limits.LimitReport`
            fields) that the model's bounds keep, so that a plan breaking one on the
            dense check is not converged.
        held_between_nodes: ``(state, control)`` index pairs where the control is the
            state's rate: the state's bounds must hold between nodes too, where the
            state is a quadratic of time and can overshoot them (the subproblem adds
            rows for it, :class:`planner.subproblem.BoundRows`).
    """

    name: str
    state_names: tuple[str, ...]
    control_names: tuple[str, ...]
    rest: tuple[tuple[str, int], ...]
    rest_at_start: tuple[tuple[str, int], ...]
    join_controls: tuple[int, ...]
    steer_join_controls: tuple[int, ...]
    limits_kept: tuple[str, ...]
    held_between_nodes: tuple[tuple[int, int], ...]

    @property
    def n_x(self) -> int: ...

    @property
    def n_u(self) -> int: ...

    def dynamics(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """f(x, u) (n, n_x): the rate of the state in real time."""

    def jacobians(self, x: np.ndarray, u: np.ndarray,
                  sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """dF/dx (n, n_x, n_x), dF/du (n, n_x, n_u), dF/dsigma (n, n_x) of F = sigma f;
        the last is f itself, which the discretisation takes as the rate."""

    def bounds(self, vehicle: Vehicle, directions: np.ndarray) -> NodeBounds:
        """Box bounds of every node; ``directions`` (N,) is +1 / -1, the gear of each
        node's section (a sign bound on the speed)."""

    def scaling(self, box: tuple[float, float, float, float], vehicle: Vehicle,
                nominal_duration: float) -> Scaling:
        """Scales that make the solver's variables of order one in this workspace."""

    def rollout(self, layout: Layout, start: np.ndarray, U: np.ndarray, sigma: np.ndarray,
                step_m: float) -> Samples:
        """The nonlinear motion of the FOH controls from ``start``, sampled at most
        ``step_m`` of travel apart."""

    def speed(self, states: np.ndarray, controls: np.ndarray) -> np.ndarray:
        """Signed speed (m/s) of each sample."""

    def curvature(self, states: np.ndarray, controls: np.ndarray) -> np.ndarray:
        """Path curvature (1/m) of each sample."""


def pose_scaling(box: tuple[float, float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Scales and centres ``(D, C)`` of the pose ``[x, y, heading]`` in a workspace box:
    x and y by the larger half-range (one scale, so the trust region is round in the
    plane) about the box's centre, the heading by pi about 0."""
    xmin, ymin, xmax, ymax = box
    half = max(xmax - xmin, ymax - ymin) / 2.0
    return (np.array([half, half, np.pi]),
            np.array([(xmin + xmax) / 2.0, (ymin + ymax) / 2.0, 0.0]))


def speed_bounds(vehicle: Vehicle, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest signed speed (m/s) of every node: ``[0, v_max]`` in a forward
    section, ``[-v_max, 0]`` in a reverse one (the gear as a convex bound)."""
    forward = np.asarray(directions) > 0
    return (np.where(forward, 0.0, -vehicle.max_speed),
            np.where(forward, vehicle.max_speed, 0.0))


class KinematicCar:
    """The paper's car: state ``[x, y, heading]``, control ``u = [v, kappa]``.

    Speed v (m/s) and path curvature kappa (1/m) are the controls, so the heading rate
    is ``v * kappa`` (a car cannot turn on the spot). Speed and curvature may jump from
    node to node: the paper's model, without acceleration or steering-rate limits.
    """

    name = "kinematic"
    state_names = ("x", "y", "heading")
    control_names = ("v", "kappa")
    rest = (("u", 0), )
    rest_at_start = ()
    join_controls = (0,)  # speed is continuous at joins, so a cusp passes through v = 0
    steer_join_controls = (1,)
    limits_kept = ("max_speed", "max_steer")  # speed and curvature are bounded controls
    held_between_nodes = ()  # FOH controls are linear between nodes: node bounds hold
    n_x = 3
    n_u = 2

    def dynamics(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self._rate(u[:, 0], u[:, 1], np.cos(x[:, 2]), np.sin(x[:, 2]))

    @staticmethod
    def _rate(v: np.ndarray, kappa: np.ndarray, c: np.ndarray, s: np.ndarray) -> np.ndarray:
        """f from the speed, curvature and the heading's cosine and sine (shared with the
        Jacobians, which need the same sines)."""
        f = np.empty((len(v), 3))
        f[:, 0], f[:, 1], f[:, 2] = v * c, v * s, v * kappa
        return f

    def jacobians(self, x: np.ndarray, u: np.ndarray,
                  sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = x.shape[0]
        v, kappa = u[:, 0], u[:, 1]
        c, s = np.cos(x[:, 2]), np.sin(x[:, 2])
        A = np.zeros((n, 3, 3))
        A[:, 0, 2] = -sigma * v * s
        A[:, 1, 2] = sigma * v * c
        B = np.zeros((n, 3, 2))
        B[:, 0, 0] = sigma * c
        B[:, 1, 0] = sigma * s
        B[:, 2, 0] = sigma * kappa
        B[:, 2, 1] = sigma * v
        return A, B, self._rate(v, kappa, c, s)

    def bounds(self, vehicle: Vehicle, directions: np.ndarray) -> NodeBounds:
        N = len(directions)
        v_lo, v_hi = speed_bounds(vehicle, directions)
        k = vehicle.max_curvature
        u_lo = np.stack([v_lo, np.full(N, -k)], axis=1)
        u_hi = np.stack([v_hi, np.full(N, k)], axis=1)
        unbounded = np.full((N, 3), np.inf)
        return NodeBounds(-unbounded, unbounded, u_lo, u_hi)

    def scaling(self, box: tuple[float, float, float, float], vehicle: Vehicle,
                nominal_duration: float) -> Scaling:
        """The pose as :func:`pose_scaling`, speed and curvature by their limits,
        durations by a nominal duration (s)."""
        Dx, Cx = pose_scaling(box)
        return Scaling(
            Dx=Dx, Cx=Cx,
            Du=np.array([vehicle.max_speed, vehicle.max_curvature]),
            Cu=np.zeros(2),
            Ds=float(nominal_duration),
        )

    def rollout(self, layout: Layout, start: np.ndarray, U: np.ndarray, sigma: np.ndarray,
                step_m: float) -> Samples:
        """Integrate the FOH controls from ``start``, all substeps at once.

        Each interval is cut into substeps of at most ``step_m`` of travel and at most
        ``MAX_TURN_PER_SAMPLE`` of heading (a car steering nearly 90 degrees turns fast on
        a short path). With speed and curvature linear in time the heading rate
        ``v * kappa`` is a quadratic, so the heading is an exact cubic of time; x and y
        integrate ``v cos(heading)``, ``v sin(heading)`` by Simpson's rule on each substep
        (error O(h^5) per substep, like RK4), and a cumulative sum joins the substeps. No
        Python loop.
        """
        k0 = layout.interval_start
        dt = sigma[layout.interval_section] / layout.intervals_in_section  # (M,) s
        v0, kappa0 = U[k0, 0], U[k0, 1]
        dv, dkappa = U[k0 + 1, 0] - v0, U[k0 + 1, 1] - kappa0

        def turned(lam, dt, v0, kappa0, dv, dkappa) -> np.ndarray:
            """Heading change over the first fraction ``lam`` of an interval (rad): the
            integral of the quadratic heading rate ``v * kappa``."""
            return dt * lam * (v0 * kappa0 + lam * (v0 * dkappa + dv * kappa0) / 2
                               + lam ** 2 * dv * dkappa / 3)

        heading0 = start[2] + np.concatenate(
            [[0.0], np.cumsum(turned(np.ones(len(k0)), dt, v0, kappa0, dv, dkappa))])
        fastest = np.maximum(np.abs(v0), np.abs(v0 + dv))
        sharpest = np.maximum(np.abs(kappa0), np.abs(kappa0 + dkappa))
        n = np.maximum(1, np.ceil(np.maximum(fastest * dt / step_m, fastest * sharpest * dt
                                             / MAX_TURN_PER_SAMPLE))).astype(int)
        j = np.repeat(np.arange(len(k0)), n)  # the interval of each substep
        dt_j, v0_j, kappa0_j, dv_j, dkappa_j = dt[j], v0[j], kappa0[j], dv[j], dkappa[j]
        n_j, heading0_j = n[j], heading0[j]
        i = np.arange(len(j)) - np.repeat(np.cumsum(n) - n, n)  # substep within its interval

        def rates_at(lam: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            heading = heading0_j + turned(lam, dt_j, v0_j, kappa0_j, dv_j, dkappa_j)
            v = v0_j + lam * dv_j
            return v * np.cos(heading), v * np.sin(heading), heading

        h = dt_j / n_j
        (xa, ya, _), (xm, ym, _), (xb, yb, heading) = (
            rates_at((i + f) / n_j) for f in (0.0, 0.5, 1.0))
        x = start[0] + np.cumsum(h / 6 * (xa + 4 * xm + xb))
        y = start[1] + np.cumsum(h / 6 * (ya + 4 * ym + yb))
        end = (i + 1) / n_j
        start = np.asarray(start, dtype=float)
        return Samples(
            t=np.concatenate([[0.0], np.cumsum(h)]),
            states=np.vstack([start[None], np.column_stack([x, y, heading])]),
            controls=np.vstack([U[:1], np.column_stack([v0_j + end * dv_j,
                                                        kappa0_j + end * dkappa_j])]),
            section=np.concatenate([[0], layout.interval_section[j]]).astype(int),
        )

    def speed(self, states: np.ndarray, controls: np.ndarray) -> np.ndarray:
        return controls[:, 0]

    def curvature(self, states: np.ndarray, controls: np.ndarray) -> np.ndarray:
        return controls[:, 1]


def integrate_foh(model: CarModel, layout: Layout, start: np.ndarray, U: np.ndarray,
                  sigma: np.ndarray, step_m: float, max_speed: float) -> Samples:
    """Any model's FOH motion by RK4, every interval cut into substeps of at most
    ``step_m`` of travel at ``max_speed`` (the general rollout; a model with a closed
    form may do better)."""
    k0 = layout.interval_start
    dt = sigma[layout.interval_section] / layout.intervals_in_section  # (M,) s
    n = max(1, int(np.ceil(max_speed * float(dt.max()) / step_m)))  # substeps an interval
    states = [np.asarray(start, dtype=float)]
    x = states[0][None]
    times, controls, sections = [0.0], [U[0]], [0]
    t = 0.0
    for m, k in enumerate(k0):
        u0, u1 = U[k][None], U[k + 1][None]
        h = dt[m] / n
        for i in range(n):
            def f(lam, x, u0=u0, u1=u1):
                return model.dynamics(x, (1 - lam) * u0 + lam * u1)
            a, b = i / n, (i + 1) / n
            k1 = f(a, x)
            k2 = f((a + b) / 2, x + h / 2 * k1)
            k3 = f((a + b) / 2, x + h / 2 * k2)
            k4 = f(b, x + h * k3)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            t += h
            states.append(x[0])
            times.append(t)
            controls.append(((1 - b) * u0 + b * u1)[0])
            sections.append(int(layout.interval_section[m]))
    return Samples(np.array(times), np.array(states), np.array(controls),
                   np.array(sections, dtype=int))


class RateLimitedCar:
    """A car whose speed and steering change at bounded rates.

    State ``[x, y, heading, v, steer]`` (m, m, rad, m/s, rad), control ``u = [a, omega]``:
    acceleration (m/s^2) and steering rate (rad/s). ``heading' = v tan(steer) / L``. The
    bounds are the vehicle's: speed (signed by the section's gear), steering angle,
    acceleration and steering rate. With first-order-hold controls the control bounds
    at the nodes hold all along the trajectory; the steering angle, a quadratic of time
    between nodes, is kept within its bound there by the rows of
    :attr:`held_between_nodes`.

    Boundary conditions: the car stands still at both ends of the manoeuvre (v = 0), and
    starts with straight wheels (steer = 0: the state of a parked car; the planner knows
    no other). The steering at the goal is free. At joins speed and steering are
    continuous, being states; at a cusp the speed bounds of the two gears meet at 0, and
    the wheels may turn while the car stands.
    """

    name = "rate_limited"
    state_names = ("x", "y", "heading", "v", "steer")
    control_names = ("a", "omega")
    rest = (("x", 3),)
    rest_at_start = (("x", 4),)
    join_controls = ()  # speed and steering are states: continuous at joins already
    steer_join_controls = ()
    limits_kept = ("max_speed", "max_acceleration", "max_steer", "max_steer_rate")
    # Between nodes the steering angle would overshoot full lock where the steering rate
    # falls, and the speed would cross zero next to a stop (up to 0.025 m/s the wrong
    # way over 60 bay and kerb plans, a few mm of creep: a false cusp to a tracker). Both
    # are held; holding the speed cost 4.6 -> 6.1 mean SCvx iterations on those plans.
    held_between_nodes = ((4, 1), (3, 0))
    n_x = 5
    n_u = 2

    def __init__(self, wheelbase: float) -> None:
        self.wheelbase = float(wheelbase)

    def dynamics(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        th = x[:, 2]
        return self._rate(x[:, 3], np.cos(th), np.sin(th), np.tan(x[:, 4]), u)

    def _rate(self, v: np.ndarray, c: np.ndarray, s: np.ndarray, t: np.ndarray,
              u: np.ndarray) -> np.ndarray:
        """f from the speed, the heading's cosine and sine, the steering's tangent and the
        controls (shared with the Jacobians, which need the same values)."""
        f = np.empty((len(v), 5))
        f[:, 0], f[:, 1], f[:, 2] = v * c, v * s, v * t / self.wheelbase
        f[:, 3:] = u
        return f

    def jacobians(self, x: np.ndarray, u: np.ndarray,
                  sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = x.shape[0]
        th, v, steer = x[:, 2], x[:, 3], x[:, 4]
        c, s, t = np.cos(th), np.sin(th), np.tan(steer)
        L = self.wheelbase
        A = np.zeros((n, 5, 5))
        A[:, 0, 2], A[:, 0, 3] = -sigma * v * s, sigma * c
        A[:, 1, 2], A[:, 1, 3] = sigma * v * c, sigma * s
        A[:, 2, 3], A[:, 2, 4] = sigma * t / L, sigma * v * (1 + t * t) / L
        B = np.zeros((n, 5, 2))
        B[:, 3, 0] = sigma
        B[:, 4, 1] = sigma
        return A, B, self._rate(v, c, s, t, u)

    def bounds(self, vehicle: Vehicle, directions: np.ndarray) -> NodeBounds:
        N = len(directions)
        rate = vehicle.max_steer_rate if vehicle.max_steer_rate is not None else np.inf
        x_lo = np.tile([-np.inf, -np.inf, -np.inf, 0.0, -vehicle.max_steer], (N, 1))
        x_hi = np.tile([np.inf, np.inf, np.inf, 0.0, vehicle.max_steer], (N, 1))
        x_lo[:, 3], x_hi[:, 3] = speed_bounds(vehicle, directions)
        u_hi = np.tile([vehicle.max_acceleration, rate], (N, 1))
        return NodeBounds(x_lo, x_hi, -u_hi, u_hi)

    def scaling(self, box: tuple[float, float, float, float], vehicle: Vehicle,
                nominal_duration: float) -> Scaling:
        """The pose as :func:`pose_scaling`, speed and steering by their limits, their
        rates by theirs, durations by a nominal duration (s)."""
        D_pose, C_pose = pose_scaling(box)
        rate = vehicle.max_steer_rate or vehicle.max_steer
        return Scaling(
            Dx=np.concatenate([D_pose, [vehicle.max_speed, vehicle.max_steer]]),
            Cx=np.concatenate([C_pose, [0.0, 0.0]]),
            Du=np.array([vehicle.max_acceleration, rate]),
            Cu=np.zeros(2),
            Ds=float(nominal_duration),
        )

    def rollout(self, layout: Layout, start: np.ndarray, U: np.ndarray, sigma: np.ndarray,
                step_m: float) -> Samples:
        """Integrate the FOH controls from ``start``, all substeps at once.

        With acceleration and steering rate linear in time, speed and steering angle are
        exact quadratics of time within each interval (their values where intervals meet
        follow by a cumulative sum). Each interval is cut into substeps of at most
        ``step_m`` of travel and ``MAX_TURN_PER_SAMPLE`` of heading. The heading rate
        ``v tan(steer) / L`` is integrated by Simpson's rule on each substep (and by the
        quadratic through the substep's ends and midpoint up to its midpoint); x and y
        integrate ``v cos(heading)``, ``v sin(heading)`` by Simpson's rule (error
        O(h^5) per substep, like RK4). No Python loop.
        """
        start = np.asarray(start, dtype=float)
        k0, k1 = layout.interval_start, layout.interval_end
        dt = sigma[layout.interval_section] / layout.intervals_in_section  # (M,) s
        a0, da = U[k0, 0], U[k1, 0] - U[k0, 0]
        w0, dw = U[k0, 1], U[k1, 1] - U[k0, 1]
        # speed and steering where each interval starts: exact (trapezoidal) sums
        v_start = start[3] + np.concatenate([[0.0], np.cumsum(dt * (a0 + da / 2))])
        steer_start = start[4] + np.concatenate([[0.0], np.cumsum(dt * (w0 + dw / 2))])
        v_start, steer_start = v_start[:-1], steer_start[:-1]
        # substeps: a bound on |v| and on the heading rate within each interval
        fastest = (np.maximum(np.abs(v_start), np.abs(v_start + dt * (a0 + da / 2)))
                   + dt * (np.abs(a0) + np.abs(da)) / 2)
        sharpest = np.tan(np.minimum(
            np.maximum(np.abs(steer_start), np.abs(steer_start + dt * (w0 + dw / 2)))
            + dt * (np.abs(w0) + np.abs(dw)) / 2, 1.5)) / self.wheelbase
        n = np.maximum(1, np.ceil(np.maximum(fastest * dt / step_m, fastest * sharpest * dt
                                             / MAX_TURN_PER_SAMPLE))).astype(int)
        j = np.repeat(np.arange(len(k0)), n)  # the interval of each substep
        n_j = n[j]
        i = np.arange(len(j)) - np.repeat(np.cumsum(n) - n, n)  # substep within its interval
        L = self.wheelbase

        def at(lam: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            """Speed, steering and heading rate at fraction ``lam`` of each substep's
            interval."""
            tt = lam * dt[j]
            v = v_start[j] + tt * (a0[j] + lam * da[j] / 2)
            steer = steer_start[j] + tt * (w0[j] + lam * dw[j] / 2)
            return v, steer, v * np.tan(steer) / L

        h = dt[j] / n_j
        lam_a, lam_m, lam_b = i / n_j, (i + 0.5) / n_j, (i + 1) / n_j
        (va, _, ra), (vm, _, rm), (vb, steer_b, rb) = at(lam_a), at(lam_m), at(lam_b)
        heading_b = start[2] + np.cumsum(h / 6 * (ra + 4 * rm + rb))
        heading_a = np.concatenate([[start[2]], heading_b[:-1]])
        heading_m = heading_a + h / 24 * (5 * ra + 8 * rm - rb)
        x = start[0] + np.cumsum(h / 6 * (va * np.cos(heading_a) + 4 * vm * np.cos(heading_m)
                                          + vb * np.cos(heading_b)))
        y = start[1] + np.cumsum(h / 6 * (va * np.sin(heading_a) + 4 * vm * np.sin(heading_m)
                                          + vb * np.sin(heading_b)))
        return Samples(
            t=np.concatenate([[0.0], np.cumsum(h)]),
            states=np.vstack([start[None], np.column_stack([x, y, heading_b, vb, steer_b])]),
            controls=np.vstack([U[:1], np.column_stack([a0[j] + lam_b * da[j],
                                                        w0[j] + lam_b * dw[j]])]),
            section=np.concatenate([[0], layout.interval_section[j]]).astype(int),
        )

    def speed(self, states: np.ndarray, controls: np.ndarray) -> np.ndarray:
        return states[:, 3]

    def curvature(self, states: np.ndarray, controls: np.ndarray) -> np.ndarray:
        return np.tan(states[:, 4]) / self.wheelbase


#: ``PlannerSettings.model``: ``"auto"`` chooses by the vehicle (see :func:`car_model`).
MODEL_CHOICES = ("auto", "kinematic", "rate_limited")


def car_model(choice: str, vehicle: Vehicle, obstacle_form: str = "keepout") -> CarModel:
    """The car model of a planning call.

    ``"auto"``: :class:`RateLimitedCar` whenever ``vehicle.max_steer_rate`` is set (a real
    car's steering takes time), else :class:`KinematicCar`; the paper's trigger
    (``obstacle_form="paper_trigger"``, the paper's scene and model) stays kinematic.

    Raises:
        ValueError: ``choice`` is not one of :data:`MODEL_CHOICES`.
    """
    if choice not in MODEL_CHOICES:
        raise ValueError(f"model must be one of {MODEL_CHOICES}, got {choice!r}")
    if choice == "auto":
        limited = vehicle.max_steer_rate is not None and obstacle_form != "paper_trigger"
        choice = "rate_limited" if limited else "kinematic"
    return RateLimitedCar(vehicle.wheelbase) if choice == "rate_limited" else KinematicCar()
