"""``python -m planner figures OUTDIR``: the paper's figures, made from real runs.

1. an unconstrained manoeuvre beside its Reeds-Shepp curve (paper Fig. 3),
2. reverse parking with the obstacles and the sections colour-coded (Fig. 4),
3. its control signals (Fig. 5),
4. parallel parking (Fig. 6),
each with the paper's initialisation (straight lines, zero controls); and beyond the
paper, the whole car planned into
5. a perpendicular bay between parked cars and
6. a parallel gap at a kerb, with the Reeds-Shepp warm start and the car model the
   vehicle calls for (the TPCAP car: rate-limited), each with its speed and steering
   against the vehicle's limits.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from park_env.scenario import Scenario
from park_env.scenes import make_scene
from park_env.vehicle import PAPER_CAR
from planner.planner import Planner
from planner.plotting import controls_figure, draw_plan, draw_scenario, plan_figure
from planner.settings import PlannerSettings
from planner.warm_start import Route, reeds_shepp_path


def _rs_curve(scenario: Scenario) -> np.ndarray:
    path = reeds_shepp_path(np.array(scenario.start), np.array(scenario.goal),
                            scenario.vehicle.min_turning_radius)
    return Route.from_rs(path).poses


def main(args) -> int:
    out = Path(args.outdir)
    out.mkdir(parents=True, exist_ok=True)
    planner = Planner(PlannerSettings(init="linear"))
    report = {}

    # 1. unconstrained: SCvx from straight lines against the Reeds-Shepp curve
    free = Scenario(start=(0.0, 0.0, 0.0), goal=(-2.0, 2.0, math.pi / 2), vehicle=PAPER_CAR,
                    collision_model="point", name="unconstrained")
    plan = planner.plan(free)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 8))
    rs = _rs_curve(free)
    rs_length = float(np.sum(np.hypot(*np.diff(rs[:, :2], axis=0).T)))
    draw_scenario(top, free)
    top.plot(rs[:, 0], rs[:, 1], "k-", lw=2, label="Reeds-Shepp")
    top.set_title(f"Reeds-Shepp curve, {rs_length:.2f} m")
    draw_scenario(bottom, free)
    draw_plan(bottom, free, plan)
    bottom.set_title(f"SCvx ({plan.status}), {plan.path_length_m:.2f} m, {plan.cusps} cusps")
    for ax in (top, bottom):
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "1_unconstrained_vs_reeds_shepp.png", dpi=120)
    report["unconstrained"] = plan.to_dict()

    # 2-3. reverse parking and its controls
    scene = make_scene("paper_reverse")
    plan = planner.plan(scene)
    fig = plan_figure(scene, plan, reference=_rs_curve(scene))
    fig.savefig(out / "2_reverse_parking.png", dpi=120)
    controls_figure(plan, "reverse parking: control signals").savefig(
        out / "3_reverse_parking_controls.png", dpi=120)
    report["paper_reverse"] = plan.to_dict()

    # 4. parallel parking
    scene = make_scene("paper_parallel")
    plan = planner.plan(scene)
    plan_figure(scene, plan, reference=_rs_curve(scene)).savefig(
        out / "4_parallel_parking.png", dpi=120)
    report["paper_parallel"] = plan.to_dict()

    # 5-6. beyond the paper: the whole car, realistic scenes, Reeds-Shepp warm start
    warm = Planner(PlannerSettings(init="rs"))
    for number, name in ((5, "bay"), (6, "parallel")):
        scene = make_scene(name)
        plan = warm.plan(scene)
        plan_figure(scene, plan, footprints_every=12).savefig(
            out / f"{number}_{name}_whole_car.png", dpi=120)
        controls_figure(plan, f"{name}: speed and steering ({plan.model} car; dashed: the "
                        "vehicle's limits)", scene.vehicle).savefig(
            out / f"{number}_{name}_controls.png", dpi=120)
        report[f"{name}_whole_car"] = plan.to_dict()
    plt.close("all")

    summary = {k: {f: v[f] for f in ("status", "iterations", "planning_time_s", "path_length_m",
                                      "cusps", "min_clearance_m", "model", "limits")}
               for k, v in report.items()}
    (out / "figures.json").write_text(json.dumps(summary, indent=2))
    for name, s in summary.items():
        print(f"{name:14s} {s['status']:10s} {s['iterations']:3d} it  "
              f"{s['planning_time_s'] * 1e3:6.0f} ms  {s['path_length_m']:.2f} m  "
              f"{s['cusps']} cusps")
    print(f"figures -> {out}")
    return 0 if all(s["status"] == "converged" for s in summary.values()) else 1
