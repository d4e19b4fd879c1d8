"""The plan record a planning call returns, and the dense re-simulation behind it."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from park_env.kinematics import CUSP_MIN_TRAVEL_M, steer_from_curvature
from park_env.kinematics import count_cusps as kinematics_count_cusps
from park_env.scenario import Scenario
from planner.discretisation import Layout
from planner.limits import LimitReport
from planner.model import POSE, CarModel
from planner.scvx import IterationRecord

#: ``infeasible`` only when proven: the goal is cut off even for a point, or the global
#: search visited every cell the car reaches at its finest resolution. SCvx stuck where
#: no step helps is a ``local_minimum``; a plan whose dense trajectory breaks the car's
#: limits is a ``limit_violation``.
STATUSES = ("converged", "iteration_limit", "time_limit", "infeasible", "local_minimum",
            "solver_error", "bad_input", "collision", "limit_violation")


@dataclass(frozen=True)
class Trajectory:
    """Dense samples of the plan re-simulated with the nonlinear model from the controls.

    Attributes (equal-length arrays): t (s), x, y (m, rear-axle centre), heading (rad),
    v (m/s), steer (rad), curvature (1/m), section (index of the section).
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    v: np.ndarray
    steer: np.ndarray
    curvature: np.ndarray
    section: np.ndarray

    @property
    def poses(self) -> np.ndarray:
        return np.stack([self.x, self.y, self.heading], axis=1)

    def to_dict(self) -> dict[str, list[float]]:
        return {k: getattr(self, k).tolist() for k in
                ("t", "x", "y", "heading", "v", "steer", "curvature", "section")}


@dataclass(frozen=True)
class Timings:
    """Wall times of a planning call (s)."""

    build_s: float = 0.0  #: compiling cvxpy problems (cvxpy backend only)
    assembly_s: float = 0.0  #: assembling the solver's data
    discretise_s: float = 0.0  #: the merit's evaluations (propagation, dense end check)
    solve_s: float = 0.0  #: solver calls
    total_s: float = 0.0  #: the whole call


@dataclass(frozen=True)
class Plan:
    """What a planning call returns (see README for the JSON form).

    ``status`` is one of STATUSES; ``reason`` says why in words. ``"collision"``: the
    nodes are clear but the dense trajectory is not; ``"limit_violation"``: the nodes
    keep the vehicle's limits (those of :attr:`model`) but the dense trajectory does not.
    Node arrays are empty for a plan refused before optimisation (status
    ``"bad_input"``); their columns are the model's states and controls
    (:mod:`planner.model`), ``section_nodes`` of them in each section. ``limits``
    measures the dense trajectory against every limit of the vehicle, kept by the model
    or not (``None`` without a trajectory). ``iterations`` are the returned attempt's SCvx
    iterations; ``total_iterations`` counts those of every attempt (and of the polish):
    the call's work in a unit that no machine load changes.
    """

    status: str
    reason: str
    scenario_name: str
    X: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    U: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    sigma: np.ndarray = field(default_factory=lambda: np.zeros(0))
    directions: tuple[int, ...] = ()
    section_nodes: tuple[int, ...] = ()
    init: str = ""
    trajectory: Trajectory | None = None
    iterations: tuple[IterationRecord, ...] = ()
    attempts: int = 0
    total_iterations: int = 0
    timings: Timings = field(default_factory=Timings)
    path_length_m: float = math.nan
    cusps: int = 0
    min_clearance_m: float = math.nan
    collision_free: bool = False
    goal_error_m: float = math.nan
    goal_heading_error_rad: float = math.nan
    model: str = ""
    limits: LimitReport | None = None

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"status must be one of {STATUSES}, got {self.status!r}")

    @property
    def converged(self) -> bool:
        return self.status == "converged"

    def to_dict(self) -> dict[str, Any]:
        """The PLAN.json object written by ``python -m planner plan``."""
        def num(v: float) -> float | None:
            return None if not math.isfinite(v) else float(v)

        return {
            "status": self.status,
            "reason": self.reason,
            "scenario": self.scenario_name,
            "iterations": len(self.iterations),
            "attempts": self.attempts,
            "total_iterations": self.total_iterations,
            "init": self.init,
            "planning_time_s": self.timings.total_s,
            "timings": vars(self.timings),
            "path_length_m": num(self.path_length_m),
            "cusps": self.cusps,
            "min_clearance_m": num(self.min_clearance_m),
            "collision_free": self.collision_free,
            "goal_error_m": num(self.goal_error_m),
            "goal_heading_error_rad": num(self.goal_heading_error_rad),
            "directions": list(self.directions),
            "model": self.model,
            "limits": self.limits.to_dict() if self.limits is not None else None,
            "nodes": {"x": self.X.tolist(), "u": self.U.tolist(), "sigma": self.sigma.tolist(),
                      "section_nodes": list(self.section_nodes)},
            "iteration_log": [vars(r) for r in self.iterations],
            "trajectory": self.trajectory.to_dict() if self.trajectory is not None else None,
        }


def resimulate(
    model: CarModel, layout: Layout, start: np.ndarray, U: np.ndarray, sigma: np.ndarray,
    scenario: Scenario, step_m: float,
) -> Trajectory:
    """The dense trajectory of the controls, re-simulated with the nonlinear model from
    the state ``start`` (n_x,). The steering angle is the model's ``"steer"`` state where
    it has one, else the angle of the path's curvature."""
    samples = model.rollout(layout, start, U, sigma, step_m)
    x, y, heading = samples.states[:, POSE].T
    curvature = model.curvature(samples.states, samples.controls)
    if "steer" in model.state_names:
        steer = samples.states[:, model.state_names.index("steer")]
    else:
        steer = np.asarray(steer_from_curvature(curvature, scenario.vehicle))
    return Trajectory(
        t=samples.t, x=x, y=y, heading=heading,
        v=model.speed(samples.states, samples.controls),
        steer=steer, curvature=curvature, section=samples.section,
    )


def count_cusps(trajectory: Trajectory, min_travel_m: float = CUSP_MIN_TRAVEL_M) -> int:
    """Gear changes between runs of real travel (see park_env.kinematics.count_cusps)."""
    ds = np.hypot(np.diff(trajectory.x), np.diff(trajectory.y))
    gears = np.sign(0.5 * (trajectory.v[1:] + trajectory.v[:-1])).astype(int)
    return kinematics_count_cusps(gears.tolist(), ds.tolist(), min_travel_m)
