"""OMPL's geometric planners as a reference for the parking benchmarks.

A :class:`~park_env.scenario.Scenario` is planned over OMPL's Reeds-Shepp state space
(``ob.ReedsSheppStateSpace`` with the car's smallest turning radius; x, y within the
scenario bounds, heading in [-pi, pi]). A state is valid when the whole car body (or the
rear-axle point, under the ``"point"`` model) is clear by
:class:`park_env.geometry.CollisionChecker`, the same check that verifies the result.
Motions are checked every ``check_step_m`` of Reeds-Shepp length.

Two peers, each as its users run it:

* :data:`RRT_CONNECT`: RRT-Connect until its first solution (capped at 10 s), then
  ``SimpleSetup.simplifySolution()`` (shortcutting and smoothing to its own fixed point,
  no time limit), as OMPL's demos do; ``length_m`` is the simplified path's,
  ``raw_length_m`` the planner's own.
* :data:`BIT_STAR`: BIT* with the path-length objective for ``budget_s`` = 2 s of its
  own CPU time (the thread's, so other processes on the machine do not shorten it),
  unsimplified, with its graph pruning off: on this Reeds-Shepp space a pruning step
  can run for seconds without looking at the termination condition (7.3 s of CPU in
  one step on TPCAP Case20, 4x the budget). Without pruning the budget held to within
  0.05 s on all 20 TPCAP cases, and against the pruning runs (which got up to 8 s of
  CPU) the paths were shorter on 5 cases (up to 2.3 %), longer on 3 (up to 2.3 %) and
  the same on 10 (measured once, seed 1).

OMPL's random numbers are seeded (``ou.RNG.setSeed``) at the start of every call, so a
call with the same scenario and seed returns the same RRT-Connect path. BIT*'s result
depends on how many batches fit in its time budget, so it is reproducible only as far
as the CPU's speed is.

The ``ompl`` package (import name ``ompl``; pip ``ompl`` 2.0.1, nanobind bindings) is
optional: :func:`plan_with_ompl` raises :class:`OmplMissingError` with a one-line message
when it is not installed.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from types import ModuleType
from typing import Any, Literal

import numpy as np
import shapely

from park_env.geometry import CollisionChecker
from park_env.kinematics import body_to_world_at, count_cusps, wrap_angle
from park_env.scenario import Scenario

PeerName = Literal["rrt_connect", "bit_star"]
PEERS: tuple[str, ...] = ("rrt_connect", "bit_star")

#: Margin (m) around start, goal and obstacles that bounds a scenario without bounds.
UNBOUNDED_MARGIN_M = 10.0
#: Largest distance (m) and heading difference (rad) of a path's end from the goal that
#: still counts as reaching it.
GOAL_TOLERANCE_M = 0.01
GOAL_TOLERANCE_RAD = 0.01
#: Spacing (m) of the obstacle distance grid that screens poses before the exact test.
DISTANCE_GRID_STEP_M = 0.2


class OmplMissingError(RuntimeError):
    """The optional ``ompl`` package is not installed."""


@dataclass(frozen=True)
class PeerSettings:
    """How one OMPL peer runs.

    Attributes:
        planner: ``"rrt_connect"`` or ``"bit_star"``.
        budget_s: RRT-Connect: the cap on its search for a first solution (s of wall
            time; it stops at the first solution); BIT*: its exact run time (s of the
            planning thread's CPU time).
        simplify: run ``simplifySolution()`` on the solution (no time limit).
        pruning: BIT*'s graph pruning (``setPruning``; BIT* only, see the module
            docstring).
        seed: OMPL's random seed (>= 1; OMPL maps 0 to 1).
        check_step_m: motion validation resolution, m of Reeds-Shepp length.
        dense_step_m: spacing (m of path length) of the dense poses returned and verified.
    """

    planner: PeerName
    budget_s: float
    simplify: bool
    pruning: bool = False
    seed: int = 1
    check_step_m: float = 0.05
    dense_step_m: float = 0.05

    def __post_init__(self) -> None:
        if self.planner not in PEERS:
            raise ValueError(f"planner must be one of {PEERS}, got {self.planner!r}")
        for name in ("budget_s", "check_step_m", "dense_step_m"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        if not isinstance(self.seed, int) or not 1 <= self.seed < 2**32:
            raise ValueError(f"seed must be an integer in [1, 2**32), got {self.seed!r}")


RRT_CONNECT = PeerSettings("rrt_connect", budget_s=10.0, simplify=True)
BIT_STAR = PeerSettings("bit_star", budget_s=2.0, simplify=False)


@dataclass(frozen=True)
class PeerResult:
    """What one OMPL run found.

    Attributes:
        planner: the peer's name (``"rrt_connect"`` or ``"bit_star"``).
        found: OMPL reports an exact solution.
        status: OMPL's planner status in words (e.g. ``"Exact solution"``, ``"Timeout"``).
        time_s: wall time of the whole call (s): setup, search, simplification, dense
            interpolation and the verification.
        solve_s: OMPL's own search time (s of wall time, ``getLastPlanComputationTime``).
        cpu_s: CPU time of the search (s, the planning thread's).
        length_m: Reeds-Shepp length of the reported path (m; after simplification when
            ``simplify``); NaN when nothing was found.
        raw_length_m: the planner's path length before simplification (m).
        cusps: gear changes along the dense path.
        poses: the dense path (n, 3): x, y (m, rear-axle centre), heading (rad), at most
            ``dense_step_m`` of path apart; empty when nothing was found.
        verified: the dense path is clear by :meth:`CollisionChecker.path_collides`
            (between its poses too) and ends at the goal.
    """

    planner: str
    found: bool
    status: str
    time_s: float
    solve_s: float
    cpu_s: float
    length_m: float
    raw_length_m: float
    cusps: int
    poses: np.ndarray
    verified: bool

    def to_dict(self, with_poses: bool = False) -> dict[str, Any]:
        """A JSON-ready record (NaN as None); the dense poses only with ``with_poses``."""
        def num(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        data: dict[str, Any] = {
            "planner": self.planner, "found": self.found, "status": self.status,
            "time_s": self.time_s, "solve_s": self.solve_s, "cpu_s": self.cpu_s,
            "length_m": num(self.length_m),
            "raw_length_m": num(self.raw_length_m), "cusps": self.cusps,
            "verified": self.verified,
        }
        if with_poses:
            data["poses"] = self.poses.tolist()
        return data


def _ompl() -> tuple[ModuleType, ModuleType, ModuleType]:
    try:
        from ompl import base, geometric, util
    except ImportError:
        raise OmplMissingError("the OMPL peers need the 'ompl' package: pip install "
                          "'scvx-parking[bench]' (or pip install ompl)") from None
    return base, geometric, util


def ompl_available() -> bool:
    """Whether the ``ompl`` package can be imported."""
    try:
        _ompl()
    except OmplMissingError:
        return False
    return True


@contextlib.contextmanager
def _ompl_log_level(util: ModuleType, level: Any) -> Iterator[None]:
    """OMPL's (process-wide) console log level for the block, restored after it."""
    before = util.getLogLevel()
    util.setLogLevel(level)
    try:
        yield
    finally:
        util.setLogLevel(before)


def workspace_bounds(scenario: Scenario) -> tuple[float, float, float, float]:
    """The x, y box the search samples (m): the scenario bounds, or, without bounds, the
    box of start, goal and obstacles grown by :data:`UNBOUNDED_MARGIN_M`."""
    if scenario.bounds is not None:
        return tuple(float(b) for b in scenario.bounds)  # type: ignore[return-value]
    points = np.array([scenario.start[:2], scenario.goal[:2]]
                      + [v for polygon in scenario.obstacles for v in polygon], dtype=float)
    low, high = points.min(axis=0) - UNBOUNDED_MARGIN_M, points.max(axis=0) + UNBOUNDED_MARGIN_M
    return float(low[0]), float(low[1]), float(high[0]), float(high[1])


def _dense(space: Any, states: list, step_m: float) -> np.ndarray:
    """Poses along the Reeds-Shepp curves joining ``states``, at most ``step_m`` apart."""
    poses = []
    scratch = space.allocState()
    for a, b in zip(states[:-1], states[1:], strict=True):
        n = max(1, math.ceil(space.distance(a, b) / step_m))
        for k in range(n):
            space.interpolate(a, b, k / n, scratch)
            poses.append((scratch.getX(), scratch.getY(), scratch.getYaw()))
    last = states[-1]
    poses.append((last.getX(), last.getY(), last.getYaw()))
    return np.array(poses, dtype=float)


def _gear_cusps(poses: np.ndarray) -> int:
    """Gear changes of a dense path: each step's gear is the sign of its displacement
    along the heading."""
    if len(poses) < 2:
        return 0
    d = np.diff(poses[:, :2], axis=0)
    along = d[:, 0] * np.cos(poses[:-1, 2]) + d[:, 1] * np.sin(poses[:-1, 2])
    return count_cusps(np.sign(along).astype(int).tolist(), np.hypot(d[:, 0], d[:, 1]).tolist())


def _reaches(poses: np.ndarray, goal: tuple[float, ...]) -> bool:
    end = poses[-1]
    return bool(math.hypot(end[0] - goal[0], end[1] - goal[1]) <= GOAL_TOLERANCE_M
                and abs(wrap_angle(float(end[2] - goal[2]))) <= GOAL_TOLERANCE_RAD)


def clear_pose(checker: CollisionChecker,
               grid_step_m: float = DISTANCE_GRID_STEP_M) -> Callable[[float, float, float], bool]:
    """``not checker.collides(pose)`` for one pose, fast, for the search's validity callback.

    The same geometry (the body rectangle, or the rear-axle point, against the checker's
    obstacles and bounds) with a distance grid in front: a grid of the distance from
    points ``grid_step_m`` apart to the obstacles is computed once, and a pose whose
    body centre lies further from every obstacle than the body's circumradius, by the
    grid value less the grid's own error (half a cell diagonal; distance is 1-Lipschitz),
    is clear without building its polygon. Every other pose gets the exact shapely test.
    The bounds are tested corner by corner (a rectangle lies in a box iff its corners do).
    """
    scenario = checker.scenario
    vehicle = scenario.vehicle
    point_model = scenario.collision_model == "point"
    body = [(0.0, 0.0)] if point_model else [tuple(c) for c in vehicle.body_corners().tolist()]
    offset = 0.0 if point_model else vehicle.centre_offset
    radius = 0.0 if point_model else math.hypot(vehicle.length / 2, vehicle.width / 2)
    obstacles, box = checker.obstacles, scenario.bounds
    x0, y0, x1, y1 = workspace_bounds(scenario)
    xs = np.arange(x0, x1 + grid_step_m, grid_step_m)
    ys = np.arange(y0, y1 + grid_step_m, grid_step_m)
    if obstacles.is_empty:
        far = np.full((len(ys), len(xs)), np.inf)
    else:
        gx, gy = np.meshgrid(xs, ys)
        far = shapely.distance(obstacles, shapely.points(gx, gy))
    far = far - grid_step_m / math.sqrt(2.0) - radius  # > 0: provably clear
    rows, cols = far.shape

    def clear(x: float, y: float, heading: float) -> bool:
        corners = body_to_world_at(x, y, heading, body)
        if box is not None and not all(box[0] <= cx <= box[2] and box[1] <= cy <= box[3]
                                       for cx, cy in corners):
            return False
        cx, cy = x + offset * math.cos(heading), y + offset * math.sin(heading)
        i, j = round((cy - y0) / grid_step_m), round((cx - x0) / grid_step_m)
        if 0 <= i < rows and 0 <= j < cols and far[i, j] > 0.0:
            return True
        shape = shapely.Point(x, y) if point_model else shapely.Polygon(corners)
        return not obstacles.intersects(shape)

    return clear


def plan_with_ompl(scenario: Scenario, settings: PeerSettings = RRT_CONNECT) -> PeerResult:
    """Plan ``scenario`` with one OMPL peer (see the module docstring).

    Raises:
        OmplMissingError: the ``ompl`` package is not installed.
        ValueError: the start or goal lies outside the search bounds.
    """
    ob, og, ou = _ompl()
    t_start = time.perf_counter()
    checker = CollisionChecker(scenario)
    x0, y0, x1, y1 = workspace_bounds(scenario)
    for label, pose in (("start", scenario.start), ("goal", scenario.goal)):
        if not (x0 <= pose[0] <= x1 and y0 <= pose[1] <= y1):
            raise ValueError(f"{label}: {pose[:2]} lies outside the search bounds "
                             f"{(x0, y0, x1, y1)}")

    space = ob.ReedsSheppStateSpace(scenario.vehicle.min_turning_radius)
    bounds = ob.RealVectorBounds(2)
    for axis, (low, high) in enumerate(((x0, x1), (y0, y1))):
        bounds.setLow(axis, low)
        bounds.setHigh(axis, high)
    space.setBounds(bounds)

    clear = clear_pose(checker)

    def valid(state: Any) -> bool:
        return clear(state.getX(), state.getY(), state.getYaw())

    def state_of(pose: tuple[float, ...]) -> Any:
        state = space.allocState()
        state.setX(float(pose[0]))
        state.setY(float(pose[1]))
        state.setYaw(float(wrap_angle(float(pose[2]))))
        return state

    with _ompl_log_level(ou, ou.LOG_NONE):  # re-seeding logs an error after the first run
        ou.RNG.setSeed(settings.seed)
    with _ompl_log_level(ou, ou.LOG_WARN):
        setup = og.SimpleSetup(space)
        setup.setStateValidityChecker(valid)
        info = setup.getSpaceInformation()
        info.setStateValidityCheckingResolution(settings.check_step_m / space.getMaximumExtent())
        setup.setStartAndGoalStates(state_of(scenario.start), state_of(scenario.goal))
        t_cpu = time.thread_time()
        if settings.planner == "rrt_connect":
            setup.setPlanner(og.RRTConnect(info))
            status = setup.solve(settings.budget_s)
        else:
            setup.setOptimizationObjective(ob.PathLengthOptimizationObjective(info))
            planner = og.BITstar(info)
            planner.setPruning(settings.pruning)
            setup.setPlanner(planner)
            status = setup.solve(ob.PlannerTerminationCondition(
                lambda: time.thread_time() - t_cpu >= settings.budget_s))
        cpu_s = time.thread_time() - t_cpu
        solve_s = float(setup.getLastPlanComputationTime())
        found = bool(setup.haveExactSolutionPath())
        poses = np.zeros((0, 3))
        length = raw_length = math.nan
        if found:
            raw_length = float(setup.getSolutionPath().length())
            if settings.simplify:
                setup.simplifySolution()
            path = setup.getSolutionPath()
            length = float(path.length())
            poses = _dense(space, list(path.getStates()), settings.dense_step_m)
    verified = bool(found and len(poses) and not checker.path_collides(poses).any()
                    and _reaches(poses, scenario.goal))
    return PeerResult(
        planner=settings.planner, found=found, status=str(status),
        time_s=time.perf_counter() - t_start, solve_s=solve_s, cpu_s=cpu_s, length_m=length,
        raw_length_m=raw_length, cusps=_gear_cusps(poses) if found else 0, poses=poses,
        verified=verified)
