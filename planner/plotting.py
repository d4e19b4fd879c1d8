"""Matplotlib pictures of scenarios and plans (the paper's figure style)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # files only; no display needed

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from park_env.kinematics import footprint_corners  # noqa: E402
from park_env.scenario import Scenario  # noqa: E402
from planner.result import Plan  # noqa: E402

SECTION_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


def draw_scenario(ax: Axes, scenario: Scenario) -> None:
    """Obstacles (hatched), bounds, start (green) and goal (magenta) footprints."""
    for poly in scenario.obstacles:
        xy = np.array(poly)
        ax.fill(xy[:, 0], xy[:, 1], facecolor="0.85", edgecolor="0.3", hatch="//", lw=0.8)
    if scenario.bounds is not None:
        x0, y0, x1, y1 = scenario.bounds
        ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], color="0.2", lw=1.0)
    for pose, colour, label in ((scenario.start, "tab:green", "start"),
                                (scenario.goal, "m", "goal")):
        corners = footprint_corners(scenario.vehicle, np.array(pose))
        ax.fill(corners[:, 0], corners[:, 1], fill=False, ec=colour, lw=1.5, label=label)
        ax.plot(pose[0], pose[1], "o", color=colour, ms=3)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def draw_plan(ax: Axes, scenario: Scenario, plan: Plan, footprints_every: int = 0) -> None:
    """The dense trajectory, coloured by section, with optional body outlines."""
    traj = plan.trajectory
    if traj is None:
        return
    for sec in np.unique(traj.section):
        mask = traj.section == sec
        idx = np.flatnonzero(mask)
        idx = np.r_[max(idx[0] - 1, 0), idx]  # join the pieces
        gear = "forward" if np.mean(traj.v[mask]) >= 0 else "reverse"
        ax.plot(traj.x[idx], traj.y[idx], color=SECTION_COLOURS[sec % len(SECTION_COLOURS)],
                lw=2.0, label=f"section {sec + 1} ({gear})")
    if footprints_every > 0:
        for pose in traj.poses[::footprints_every]:
            c = footprint_corners(scenario.vehicle, pose)
            ax.fill(c[:, 0], c[:, 1], fill=False, ec="0.4", lw=0.4)


def plan_figure(scenario: Scenario, plan: Plan, reference: np.ndarray | None = None,
                title: str | None = None, footprints_every: int = 0) -> Figure:
    """Scenario + plan (+ an optional reference path such as Reeds-Shepp, dashed)."""
    fig, ax = plt.subplots(figsize=(8, 5))
    draw_scenario(ax, scenario)
    if reference is not None:
        ax.plot(reference[:, 0], reference[:, 1], "k--", lw=1.0, label="Reeds-Shepp")
    draw_plan(ax, scenario, plan, footprints_every)
    built = (f" incl. {plan.timings.build_s * 1e3:.0f} ms building the subproblem"
             if plan.timings.build_s > 0 else "")
    ax.set_title(title or f"{scenario.name}: {plan.status}, {plan.path_length_m:.2f} m, "
                 f"{plan.cusps} cusps, {plan.timings.total_s * 1e3:.0f} ms{built}")
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return fig


def controls_figure(plan: Plan, title: str = "control signals") -> Figure:
    """Speed and steering angle against time, coloured by section."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    traj = plan.trajectory
    if traj is not None:
        for sec in np.unique(traj.section):
            mask = traj.section == sec
            colour = SECTION_COLOURS[sec % len(SECTION_COLOURS)]
            top.plot(traj.t[mask], traj.v[mask], color=colour, label=f"section {sec + 1}")
            bottom.plot(traj.t[mask], np.degrees(traj.steer[mask]), color=colour)
    top.axhline(0.0, color="0.5", lw=0.5)
    top.set_ylabel("speed [m/s]")
    bottom.set_ylabel("steering [deg]")
    bottom.set_xlabel("time [s]")
    top.legend(fontsize=7)
    top.set_title(title)
    fig.tight_layout()
    return fig
