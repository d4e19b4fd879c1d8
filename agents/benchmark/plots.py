"""The benchmark's figures (matplotlib, files only).

* ``success.png`` — success (solid, its 95 % interval as a line) and strict parking
  (hatched) per scene and method.
* ``path_length.png`` — distributions of the driven path length (m) of successful
  episodes, per scene and method.
* ``trajectories.png`` — rear-axle paths of every method over the same episodes (rows:
  scenes, columns: the first traced episodes), drawn on each episode's scene.
* ``rl_curve.png`` — the SB3 baseline's evaluation success against env steps of
  training, with the expert's and BC's success on ``parking-v0`` as lines.
* ``imitation_curve.png`` — DAgger's evaluation success against the expert labels it
  used (one line per scene with a DAgger run holding a ``curve.csv``; a ring marks the
  round whose policy the run returns), beside the SB3 baseline's success against env
  steps.
"""

from __future__ import annotations

import csv
import json
import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from agents.benchmark.methods import METHOD_BY_NAME, METHOD_NAMES  # noqa: E402
from agents.benchmark.scenes import SCENE_BY_NAME, SCENES  # noqa: E402
from park_env.scenario import Scenario  # noqa: E402
from planner.plotting import draw_scenario  # noqa: E402

log = logging.getLogger(__name__)


def _colour(method: str) -> str:
    return METHOD_BY_NAME[method].colour


def _method_label(method: str) -> str:
    return METHOD_BY_NAME[method].label


def _scenes(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    present = {r["scene"] for r in rows}
    return [s.name for s in SCENES if s.name in present]


def _label(scene: str) -> str:
    return SCENE_BY_NAME[scene].label


def success_figure(rows: Sequence[Mapping[str, Any]], path: Path) -> None:
    scenes = _scenes(rows)
    methods = [m for m in METHOD_NAMES if any(r["method"] == m for r in rows)]
    width = 0.8 / max(len(methods), 1)
    fig, ax = plt.subplots(figsize=(max(7.0, 1.6 * len(scenes)), 3.8))
    x = np.arange(len(scenes))
    for k, method in enumerate(methods):
        by_scene = {r["scene"]: r for r in rows if r["method"] == method}
        success = [100 * by_scene[s]["success_rate"] if s in by_scene else np.nan for s in scenes]
        parked = [100 * by_scene[s]["parked_rate"] if s in by_scene else np.nan for s in scenes]
        low = [100 * by_scene[s].get("success_low", np.nan) if s in by_scene else np.nan
               for s in scenes]
        high = [100 * by_scene[s].get("success_high", np.nan) if s in by_scene else np.nan
                for s in scenes]
        pos = x - 0.4 + width * (k + 0.5)
        ax.bar(pos, success, width, color=_colour(method), alpha=0.45, label=_method_label(method))
        ax.bar(pos, parked, width, color="none", edgecolor=_colour(method), hatch="///", lw=0)
        ax.vlines(pos, low, high, color=_colour(method), lw=1)
    ax.set_xticks(x, [_label(s) for s in scenes], rotation=15, ha="right", fontsize=8)
    ax.set_ylabel("episodes [%]")
    ax.set_ylim(0, 105)
    ax.set_title("success (bars, 95 % interval as a line) and strict parking (hatched)")
    ax.legend(fontsize=7, ncol=3, loc="lower center", bbox_to_anchor=(0.5, 1.08))
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def path_length_figure(episodes: Sequence[Mapping[str, Any]], path: Path) -> None:
    scenes = _scenes(episodes)
    fig, axes = plt.subplots(1, len(scenes), figsize=(2.6 * len(scenes), 3.6), squeeze=False)
    for ax, scene in zip(axes[0], scenes, strict=True):
        data, names, colours = [], [], []
        for method in METHOD_NAMES:
            lengths = [float(e["path_length_m"]) for e in episodes
                       if e["scene"] == scene and e["method"] == method and e["success"]]
            if lengths:
                data.append(lengths)
                names.append(method)
                colours.append(_colour(method))
        if data:
            parts = ax.boxplot(data, patch_artist=True, widths=0.6)
            for patch, colour in zip(parts["boxes"], colours, strict=True):
                patch.set_facecolor(colour)
                patch.set_alpha(0.5)
            ax.set_xticks(range(1, len(names) + 1), names, rotation=45, ha="right", fontsize=7)
        ax.set_title(_label(scene), fontsize=8)
    axes[0][0].set_ylabel("path length of successful episodes [m]")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def trajectories_figure(traces: Mapping[str, Mapping[str, Any]], path: Path) -> None:
    scenes = _scenes([{"scene": key.split("/")[0]} for key in traces])
    seeds = sorted({int(s) for t in traces.values() for s in t})
    if not scenes or not seeds:
        return
    fig, axes = plt.subplots(len(scenes), len(seeds),
                             figsize=(3.6 * len(seeds), 3.0 * len(scenes)), squeeze=False)
    for i, scene in enumerate(scenes):
        for j, seed in enumerate(seeds):
            ax = axes[i][j]
            drawn = False
            extent: list[np.ndarray] = []
            for method in METHOD_NAMES:
                episode = traces.get(f"{scene}/{method}", {}).get(str(seed))
                if episode is None:
                    continue
                if not drawn:
                    scenario = Scenario.from_dict(episode["scenario"])
                    draw_scenario(ax, scenario)
                    extent += [np.array(scenario.start[:2]), np.array(scenario.goal[:2])]
                    drawn = True
                xy = np.array(episode["path"])
                extent.append(xy[:, :2])
                ax.plot(xy[:, 0], xy[:, 1], color=_colour(method), lw=1.2,
                        label=_method_label(method) if (i, j) == (0, 0) else None)
            if extent:  # zoom on the manoeuvre (highway-env's lot is 70 m wide)
                pts = np.vstack(extent)
                lo, hi = pts.min(axis=0) - 5.0, pts.max(axis=0) + 5.0
                ax.set_xlim(lo[0], hi[0])
                ax.set_ylim(lo[1], hi[1])
            ax.set_title(f"{_label(scene)}, seed {seed}", fontsize=8)
            ax.tick_params(labelsize=6)
            ax.set_xlabel("")
            ax.set_ylabel("")
    handles, labels = axes[0][0].get_legend_handles_labels()
    method_labels = {m.label for m in METHOD_BY_NAME.values()}
    keep = [(h, lab) for h, lab in zip(handles, labels, strict=True) if lab in method_labels]
    if keep:
        fig.legend(*zip(*keep, strict=True), loc="upper center", ncol=len(keep), fontsize=8)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def rl_curve_figure(sb3_run: Path, rows: Sequence[Mapping[str, Any]], path: Path) -> bool:
    """Plot the baseline's learning curve; ``False`` when its eval.csv is missing."""
    run = sb3_run if sb3_run.is_dir() else sb3_run.parent
    eval_csv = run / "eval.csv"
    if not eval_csv.is_file():
        return False
    with eval_csv.open(newline="") as f:
        curve = [(int(r["env_steps"]), 100 * float(r["success_rate"])) for r in csv.DictReader(f)]
    fig, ax = plt.subplots(figsize=(6.0, 3.6))
    steps, success = zip(*curve, strict=True)
    ax.plot(steps, success, "o-", color=_colour("sb3"), label="SB3 baseline (evaluation)")
    for method in ("scvx_rs", "scvx_linear", "bc"):
        row = next((r for r in rows if r["scene"] == "parking" and r["method"] == method), None)
        if row is not None:
            ax.axhline(100 * row["success_rate"], color=_colour(method), ls="--", lw=1,
                       label=f"{_method_label(method)} (0 env steps)")
    ax.set_xlabel("env steps of training")
    ax.set_ylabel("success on parking-v0 [%]")
    ax.set_ylim(-3, 103)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return True


def _round_point(folder: Path) -> tuple[int, float, float] | None:
    """(expert labels so far, success %, crashes %) of one round folder of an
    ``agents.dagger`` run, or ``None`` when it lacks ``round.json`` or ``eval.json``."""
    record, report = folder / "round.json", folder / "eval.json"
    if not (record.is_file() and report.is_file()):
        return None
    evaluation = json.loads(report.read_text())
    return (int(json.loads(record.read_text())["labels_total"]),
            100 * float(evaluation["success_rate"]), 100 * float(evaluation["crash_rate"]))


def evaluated_rounds(run: Path) -> list[tuple[int, float, float]]:
    """(expert labels so far, success %, crashes %) of each evaluated round of an
    ``agents.dagger`` run: the round's ``round_XX/eval.json`` (written by the run with
    ``--eval-episodes``, or afterwards by ``agents evaluate --json`` on the round's
    policy) at the label count of its ``round.json``."""
    points = [_round_point(folder) for folder in sorted(run.glob("round_*"))]
    return [p for p in points if p is not None]


def returned_round(run: Path) -> tuple[int, float] | None:
    """(expert labels, success %) of the evaluated round whose policy an ``agents.dagger``
    run returns (``run.json``'s ``selected_round``; the last round for runs recorded
    before it was written), or ``None``."""
    try:
        info = json.loads((run / "run.json").read_text())
    except (OSError, json.JSONDecodeError):
        return None
    rounds = sorted(run.glob("round_*"))
    index = info.get("selected_round", len(rounds) - 1)
    point = _round_point(rounds[index]) if 0 <= index < len(rounds) else None
    return None if point is None else point[:2]


def imitation_curve_figure(dagger_runs: Mapping[str, Path], sb3_run: Path | None,
                           path: Path, bc_runs: Mapping[str, Path] | None = None) -> bool:
    """DAgger's success against expert labels beside SB3's against env steps; ``False``
    when no DAgger run has an evaluated round. ``bc_runs`` (scene -> a BC run of
    :mod:`agents.learning.dagger` with ``beta = 1``, same observation) add their evaluated
    points, drawn as squares in the scene's colour."""
    curves: dict[str, list[tuple[int, float, float]]] = {}
    seen: set[Path] = set()
    for scene, run in dagger_runs.items():  # scenes sharing a run draw it once
        if run.resolve() not in seen and (curve := evaluated_rounds(run)):
            seen.add(run.resolve())
            curves[scene] = curve
    if not curves:
        return False
    fig, (left, right) = plt.subplots(1, 2, figsize=(10.0, 5.4), sharey=True)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, (scene, curve) in enumerate(curves.items()):
        labels, success, crashes = zip(*curve, strict=True)
        colour = colours[k % len(colours)]
        left.plot(labels, success, "o-", color=colour, label=f"{_label(scene)}: success")
        left.plot(labels, crashes, "x:", color=colour, lw=1, label=f"{_label(scene)}: crashes")
        if (returned := returned_round(dagger_runs[scene])) is not None:
            left.plot(*returned, "o", ms=12, mfc="none", color=colour,
                      label=f"{_label(scene)}: the policy the run returns")
        bc = (bc_runs or {}).get(scene)
        if bc is not None and (points := evaluated_rounds(bc)):
            left.plot([p[0] for p in points], [p[1] for p in points], "s", color=colour,
                      mfc="none", label=f"{_label(scene)}: BC, same labels: success")
            left.plot([p[0] for p in points], [p[2] for p in points], "+", color=colour,
                      label=f"{_label(scene)}: BC, same labels: crashes")
    left.set_xlabel("expert labels (states) used")
    left.set_ylabel("evaluation rate [%]")
    left.set_title("DAgger, lidar observation (one point per round)", fontsize=9)
    left.set_ylim(-3, 103)
    left.grid(alpha=0.3)
    # below the axes: with four scenes the entries would cover the points
    left.legend(fontsize=7, ncol=2, loc="upper center", bbox_to_anchor=(0.5, -0.16))
    run = None if sb3_run is None else (sb3_run if sb3_run.is_dir() else sb3_run.parent)
    if run is not None and (run / "eval.csv").is_file():
        with (run / "eval.csv").open(newline="") as f:
            rows = [(int(r["env_steps"]), 100 * float(r["success_rate"]),
                     100 * float(r["crash_rate"])) for r in csv.DictReader(f)]
        steps, success, crashes = zip(*rows, strict=True)
        right.plot(steps, success, "o-", color=_colour("sb3"), label="success")
        right.plot(steps, crashes, "x:", color=_colour("sb3"), lw=1, label="crashes")
        trained_on = _run_env(run)
        right.set_title(f"SB3 baseline (HER), trained on {trained_on}", fontsize=9)
        right.legend(fontsize=7, loc="center right")
    else:
        right.text(0.5, 0.5, "no SB3 eval.csv", ha="center", transform=right.transAxes)
    right.set_xlabel("env steps of training")
    right.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return True


def _run_env(run: Path) -> str:
    try:
        info = json.loads((run / "run.json").read_text())
    except (OSError, json.JSONDecodeError):
        return "?"
    config = info.get("config") or {}
    return str(info.get("env", "?")) + (f" {json.dumps(config)}" if config else "")


def write_plots(out: Path, rows: Sequence[Mapping[str, Any]],
                episodes: Sequence[Mapping[str, Any]],
                traces: Mapping[str, Mapping[str, Any]], sb3_run: Path | None,
                dagger_runs: Mapping[str, Path] | None = None,
                bc_lidar_runs: Mapping[str, Path] | None = None) -> list[Path]:
    """Write the figures of the module doc into ``out``; returns the files written."""
    written = [out / "success.png", out / "path_length.png"]
    success_figure(rows, written[0])
    path_length_figure(episodes, written[1])
    if traces:
        trajectories_figure(traces, out / "trajectories.png")
        written.append(out / "trajectories.png")
    if sb3_run is not None and rl_curve_figure(sb3_run, rows, out / "rl_curve.png"):
        written.append(out / "rl_curve.png")
    if dagger_runs and imitation_curve_figure(dagger_runs, sb3_run,
                                              out / "imitation_curve.png", bc_lidar_runs):
        written.append(out / "imitation_curve.png")
    return written
