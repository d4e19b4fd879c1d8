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
from park_env.vehicle import Vehicle  # noqa: E402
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
    limits = ""
    if plan.limits is not None:
        limits = (", within limits" if plan.limits.ok
                  else f", exceeds {', '.join(plan.limits.violations)}")
    ax.set_title(title or f"{scenario.name}: {plan.status} ({plan.model or '-'} car), "
                 f"{plan.path_length_m:.2f} m, {plan.cusps} cusps, "
                 f"{plan.timings.total_s * 1e3:.0f} ms{built}{limits}", fontsize=9)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return fig


def controls_figure(plan: Plan, title: str = "control signals",
                    vehicle: Vehicle | None = None) -> Figure:
    """Speed, steering angle and steering rate against time, coloured by section; with a
    ``vehicle``, its limits dashed."""
    fig, (top, middle, bottom) = plt.subplots(3, 1, figsize=(8, 6.5), sharex=True)
    traj = plan.trajectory
    if traj is not None:
        dt = np.diff(traj.t)
        moving = dt > 1e-9
        rate = np.full(len(dt), np.nan)
        rate[moving] = np.diff(traj.steer)[moving] / dt[moving]
        middle_t = 0.5 * (traj.t[1:] + traj.t[:-1])
        for sec in np.unique(traj.section):
            mask = traj.section == sec
            colour = SECTION_COLOURS[sec % len(SECTION_COLOURS)]
            top.plot(traj.t[mask], traj.v[mask], color=colour, label=f"section {sec + 1}")
            middle.plot(traj.t[mask], np.degrees(traj.steer[mask]), color=colour)
            inside = mask[1:] & mask[:-1]
            bottom.plot(middle_t[inside], np.degrees(rate[inside]), color=colour)
    if vehicle is not None:
        limits = ((top, vehicle.max_speed), (middle, np.degrees(vehicle.max_steer)),
                  (bottom, None if vehicle.max_steer_rate is None
                   else np.degrees(vehicle.max_steer_rate)))
        for ax, limit in limits:
            if limit is not None:
                for sign in (1, -1):
                    ax.axhline(sign * limit, color="0.3", lw=0.8, ls="--")
    top.axhline(0.0, color="0.5", lw=0.5)
    top.set_ylabel("speed [m/s]")
    middle.set_ylabel("steering [deg]")
    bottom.set_ylabel("steering rate [deg/s]")
    bottom.set_xlabel("time [s]")
    top.legend(fontsize=7)
    top.set_title(title)
    fig.tight_layout()
    return fig
