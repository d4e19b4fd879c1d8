"""The planner's command line: plan one or many scenarios, figures, bench --quick."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from park_env.scenario_io import save_scenario
from park_env.scenes import make_scene


def _run(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "planner", *args], cwd=cwd, text=True,
                          capture_output=True, timeout=600, stdin=subprocess.DEVNULL,
                          env={"MPLBACKEND": "Agg", "PATH": "/usr/bin:/bin"}, check=False)


def test_plan_one_scene_writes_plan_json_and_picture(tmp_path: Path) -> None:
    out, png = tmp_path / "plan.json", tmp_path / "plan.png"
    result = _run("plan", "paper_reverse", "--out", str(out), "--plot", str(png), cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    plan = json.loads(out.read_text())
    assert plan["status"] == "converged"
    assert plan["iterations"] >= 1 and plan["planning_time_s"] > 0
    assert plan["path_length_m"] > 0 and plan["cusps"] >= 0
    traj = plan["trajectory"]
    lengths = {len(traj[k]) for k in ("t", "x", "y", "heading", "v", "steer")}
    assert len(lengths) == 1 and lengths.pop() > 10
    assert png.stat().st_size > 10_000


def test_plan_folder_writes_one_json_each_and_a_summary(tmp_path: Path) -> None:
    scenes = tmp_path / "scenes"
    scenes.mkdir()
    save_scenario(make_scene("paper_parallel"), scenes / "par.json")
    bad = make_scene("paper_reverse").to_dict()
    bad["start"] = [-4.0, 1.0, 0.0]  # inside the left block
    (scenes / "blocked.json").write_text(json.dumps(bad))
    out = tmp_path / "plans"
    result = _run("plan", str(scenes), "--out", str(out), cwd=tmp_path)
    assert result.returncode == 1  # one scenario failed
    summary = {s["name"]: s for s in json.loads((out / "summary.json").read_text())}
    assert summary["par"]["status"] == "converged"
    assert summary["blocked"]["status"] == "bad_input"
    assert "start" in summary["blocked"]["reason"]
    assert json.loads((out / "par.json").read_text())["status"] == "converged"


def test_plan_unknown_scenario_is_a_clear_failure(tmp_path: Path) -> None:
    result = _run("plan", "no_such_scene", "--out", str(tmp_path / "p.json"), cwd=tmp_path)
    assert result.returncode == 1
    plan = json.loads((tmp_path / "p.json").read_text())
    assert plan["status"] == "bad_input" and "no_such_scene" in plan["reason"]


def test_bench_quick_writes_table_and_json(tmp_path: Path) -> None:
    result = _run("bench", "--quick", "--suites", "free_rs", "--workers", "1",
                  "--out", str(tmp_path), cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    data = json.loads((tmp_path / "bench.json").read_text())
    assert data["summary"]["free_rs"]["cases"] == 10
    assert len(data["cases"]) == 10
    assert "| free_rs | 10 |" in (tmp_path / "bench.md").read_text()


def test_plan_polish_is_a_flag_and_a_bad_factor_a_one_line_error(tmp_path: Path) -> None:
    plain, polished = tmp_path / "plain.json", tmp_path / "polished.json"
    assert _run("plan", "parallel", "--out", str(plain), cwd=tmp_path).returncode == 0
    result = _run("plan", "parallel", "--out", str(polished), "--polish", "1.5", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    a, b = json.loads(plain.read_text()), json.loads(polished.read_text())
    assert b["status"] == "converged" and b["path_length_m"] < a["path_length_m"]
    bad = _run("plan", "parallel", "--out", str(tmp_path / "x.json"), "--polish", "0.5",
               cwd=tmp_path)
    assert bad.returncode == 2 and "polish" in bad.stderr and "Traceback" not in bad.stderr


def test_plan_first_gear_sets_the_gear_the_plan_begins_in(tmp_path: Path) -> None:
    for gear, direction in (("forward", 1), ("reverse", -1)):
        out = tmp_path / f"{gear}.json"
        result = _run("plan", "paper_reverse:1", "--out", str(out), "--first-gear", gear,
                      cwd=tmp_path)
        assert result.returncode == 0, result.stderr
        plan = json.loads(out.read_text())
        assert plan["status"] == "converged" and plan["directions"][0] == direction


def test_plan_lazy_rows_is_a_flag(tmp_path: Path) -> None:
    """``--no-lazy-rows`` plans as ``PlannerSettings(lazy_rows=False)`` does, and the
    default as ``lazy_rows=True``; on this scene the two plans differ."""
    from planner import Planner, PlannerSettings

    lengths = {}
    for flag in ("--lazy-rows", "--no-lazy-rows"):
        out = tmp_path / f"{flag}.json"
        result = _run("plan", "parallel", "--out", str(out), flag, cwd=tmp_path)
        assert result.returncode == 0, result.stderr
        lengths[flag] = json.loads(out.read_text())["path_length_m"]
    for flag, lazy in (("--lazy-rows", True), ("--no-lazy-rows", False)):
        plan = Planner(PlannerSettings(lazy_rows=lazy)).plan(make_scene("parallel"))
        assert lengths[flag] == plan.path_length_m
    assert lengths["--lazy-rows"] != lengths["--no-lazy-rows"]
