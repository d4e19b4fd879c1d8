"""The peer bench (planner.tpcap_bench): suite plumbing on tiny cases, the dense check and
the rate limits of every plan, the summary against BIT*, and the command's errors."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from park_env.scenes import make_scene
from park_env.vehicle import TPCAP_CAR
from planner import tpcap_bench as bench
from planner.limits import check_limits
from planner.peers.ompl_peer import BIT_STAR

#: A quick BIT* for the plumbing tests (the bench's own is 2 s).
FAST = bench.BenchSettings(bit_star=replace(BIT_STAR, budget_s=0.2))


def write_tpcap_case(path: Path) -> Path:
    """An easy TPCAP case: a forward move with a turn past one block, in the file's
    format (x0, y0, theta0, xf, yf, thetaf, m, n_1, then the vertices)."""
    block = [(-2.0, -6.0), (2.0, -6.0), (2.0, -3.0), (-2.0, -3.0)]
    row = [-6.0, 0.0, 0.0, 4.0, 1.5, 0.3, 1.0, float(len(block))]
    row += [c for vertex in block for c in vertex]
    path.write_text(",".join(repr(v) for v in row) + "\n")
    return path


def test_tpcap_suite_plans_each_case_beside_the_peers(tmp_path: Path) -> None:
    folder = tmp_path / "tpcap"
    folder.mkdir()
    write_tpcap_case(folder / "Case1.csv")
    out, figures = tmp_path / "out", tmp_path / "figures"
    result = bench.run("tpcap", bench.tpcap_cases(folder), out, figures, FAST, progress=False)
    [row] = result["cases"]
    ours = row["ours"]
    assert row["case"] == "Case1" and ours["exit"] == 0
    assert ours["status"] == "converged" and ours["verified"] and ours["collision_free"]
    assert ours["planning_time_s"] > 0 and ours["process_s"] > ours["planning_time_s"]
    # The rate limits are measured on the plan and reported.
    limits = ours["limits"]
    assert set(limits) == {"max_speed", "max_acceleration", "max_steer", "max_steer_rate",
                           "violations", "ok"}
    assert ours["within_limits"] == (not limits["violations"])
    for peer in ("rrt_connect", "bit_star"):
        assert row[peer]["found"] and row[peer]["verified"], row[peer]
        assert row[peer]["length_m"] > 0
    assert row["excess_over_bit_star_m"] == ours["path_length_m"] - row["bit_star"]["length_m"]
    summary = result["summary"]
    assert summary["cases"] == 1 and summary["ours"]["verified"] == 1
    assert summary["vs_bit_star"]["both_verified"] == 1
    assert summary["ours"]["verified_within_limits"] == int(ours["within_limits"])
    text = (out / "bench.md").read_text()
    assert "| Case1 | converged | yes |" in text and "rate limits" in text
    assert json.loads((out / "bench.json").read_text())["meta"]["done"] == 1
    assert (figures / "Case1.png").stat().st_size > 10_000


def test_scene_suite_plumbing_on_bay(tmp_path: Path) -> None:
    cases = bench.scene_cases("bay", 1)
    assert cases == [bench.BenchCase("bay:0", "bay:0")]
    result = bench.run("lot", cases, tmp_path, None, FAST, progress=False)
    [row] = result["cases"]
    assert row["ours"]["exit"] in (0, 1) and row["ours"]["limits"] is not None
    assert row["rrt_connect"]["found"]
    assert "| bay:0 |" in (tmp_path / "bench.md").read_text()
    assert not list(tmp_path.glob("*.png"))


def test_assess_plan_checks_dense_collisions_goal_and_limits() -> None:
    scenario = make_scene("bay")
    n = 50
    t = np.linspace(0.0, 5.0, n)
    x = np.linspace(scenario.start[0], scenario.goal[0], n)
    y = np.linspace(scenario.start[1], scenario.goal[1], n)
    heading = np.linspace(scenario.start[2], scenario.goal[2], n)
    steer = np.linspace(0.0, 0.6, n)  # 0.12 rad/s: within the TPCAP car's 0.5 rad/s
    traj = {"t": t, "x": x, "y": y, "heading": heading, "v": np.full(n, 1.0),
            "steer": steer, "curvature": np.zeros(n), "section": np.zeros(n)}
    plan = {"status": "converged", "planning_time_s": 0.1, "path_length_m": 9.0,
            "trajectory": {k: v.tolist() for k, v in traj.items()}}
    row = bench.assess_plan(plan, {"exit": 0, "process_s": 1.0}, scenario)
    expected = check_limits(t, traj["v"], steer, scenario.vehicle)
    assert scenario.vehicle == TPCAP_CAR and expected.ok
    assert row["within_limits"] and row["limits"] == expected.to_dict()
    assert row["goal_error_m"] < 1e-9
    assert row["collision_free"] == (not bench.CollisionChecker(scenario).collides(
        np.column_stack([x, y, heading])).any())
    assert row["verified"] == row["collision_free"]
    # A steering jump at one instant breaks the steering-rate limit.
    fast = dict(plan, trajectory=dict(plan["trajectory"], steer=(steer * 20).tolist()))
    row = bench.assess_plan(fast, {"exit": 0, "process_s": 1.0}, scenario)
    assert not row["within_limits"] and "max_steer_rate" in row["limits"]["violations"]
    # No plan written: reported, never verified.
    row = bench.assess_plan({}, {"exit": None, "process_s": 300.0, "error": "timeout"},
                            scenario)
    assert row["status"] == "timeout" and not row["verified"] and row["limits"] is None
    assert math.isnan(row["path_length_m"])


def test_tpcap_cases_in_numeric_order(tmp_path: Path) -> None:
    for k in (10, 2, 1):
        write_tpcap_case(tmp_path / f"Case{k}.csv")
    (tmp_path / "notes.txt").write_text("not a case")
    assert [c.name for c in bench.tpcap_cases(tmp_path)] == ["Case1", "Case2", "Case10"]


def _bench_cli(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "planner", "bench", *args], cwd=cwd,
                          text=True, capture_output=True, timeout=120, check=False)


def test_command_errors_are_one_line(tmp_path: Path) -> None:
    write_tpcap_case(tmp_path / "Case1.csv")
    empty = tmp_path / "empty"
    empty.mkdir()
    for args in (("--suite", "tpcap"), ("--suite", "tpcap", "--tpcap", str(empty)),
                 ("--suite", "tpcap", "--tpcap", str(tmp_path / "missing")),
                 ("--suite", "lot", "--seeds", "0"),
                 ("--suite", "tpcap", "--tpcap", str(tmp_path), "--peer-seed", "0")):
        done = _bench_cli(*args, cwd=tmp_path)
        assert done.returncode == 2, (args, done.stderr)
        assert done.stderr.startswith("error: ") and done.stderr.count("\n") == 1, done.stderr


def _row(case: str, ours_m: float, bit_m: float | None, verified: bool = True) -> dict:
    ours = {"status": "converged" if verified else "infeasible", "verified": verified,
            "within_limits": False, "path_length_m": ours_m, "cusps": 1,
            "planning_time_s": 0.5, "process_s": 1.5, "exit": 0,
            "limits": {"max_speed": 1.0, "max_acceleration": 3.0, "max_steer": 0.5,
                       "max_steer_rate": 9.0, "violations": ["max_acceleration",
                                                             "max_steer_rate"]}}
    bit = {"planner": "bit_star", "found": bit_m is not None, "verified": bit_m is not None,
           "status": "Exact solution" if bit_m else "Timeout", "time_s": 2.1, "cpu_s": 2.0,
           "length_m": bit_m}
    rrt = dict(bit, planner="rrt_connect", time_s=0.1, cpu_s=0.1,
               length_m=None if bit_m is None else 1.5 * bit_m)
    return {"case": case, "ours": ours, "rrt_connect": rrt, "bit_star": bit,
            "excess_over_bit_star_m": bench.length_excess(ours, bit)}


def test_summary_counts_shorter_ties_and_longer_against_bit_star() -> None:
    rows = [_row("A", 10.0, 10.5), _row("B", 10.004, 10.0), _row("C", 11.0, 10.0),
            _row("D", 9.0, None), _row("E", 9.0, 12.0, verified=False)]
    summary = bench.summarise(rows)
    vs = summary["vs_bit_star"]
    assert (vs["both_verified"], vs["ours_no_longer"], vs["ours_within_tie"]) == (3, 1, 2)
    assert summary["ours"]["verified"] == 4 and summary["ours"]["verified_within_limits"] == 0
    assert summary["ours"]["limit_violations"]["max_steer_rate"] == 5
    assert summary["bit_star"]["found"] == 4
    meta = {"ompl": "2.0.1", "peer_seed": 1, "cpus": 2, "wall_s": 1.0, "interrupted": False}
    text = bench.markdown(rows, summary, meta)
    assert "| yes |" in text and "tie (+4.0 mm)" in text and "| no |" in text
    assert "accel 3 m/s², steer rate 9 rad/s" in text
    assert "1/3 of the cases both verified, 2/3 counting ties" in text
