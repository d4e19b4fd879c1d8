"""Tests of the comparison benchmark (agents.benchmark) and its method registry.

The quick-mode test runs every scene and method with the baselines kept in the repo
(benchmarks/baselines); its numbers are not checked here (they come from the command).
"""

from __future__ import annotations

import csv
import json
import logging
import shutil
from dataclasses import replace
from pathlib import Path

import pytest

import agents.benchmark.run as benchmark
from agents.benchmark.methods import (
    METHOD_NAMES,
    METHODS,
    ObstacleBlindPlanner,
    TrainingRecord,
    method,
    training_record,
)
from agents.benchmark.run import SUMMARY_COLUMNS, BenchmarkSettings, run_benchmark
from agents.benchmark.scenes import LIDAR_METHODS, SCENES
from park_env.scenes import make_scene
from planner import Planner, PlannerSettings


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


#: (scene, method) of the lidar learners whose policies are committed in benchmarks/baselines.
LIDAR_POLICIES = {("parking", "dagger"), ("parking_cars", "bc_lidar"),
                  ("parking_cars", "dagger"), ("parking_cars", "sb3_lidar"),
                  ("parking_cars", "dagger_vote"),
                  ("bay", "dagger"), ("parallel", "dagger")}


def test_quick_mode_writes_every_scene_method_and_column(tmp_path: Path) -> None:
    out = tmp_path / "quick"
    assert benchmark.main(["--quick", "--out", str(out), "--quiet"]) == 0
    rows = read_csv(out / "results.csv")
    assert list(rows[0]) == list(SUMMARY_COLUMNS)
    assert {(r["scene"], r["method"]) for r in rows} == {
        (s.name, m) for s in SCENES for m in METHOD_NAMES}
    skipped = {(s.name, m) for s in SCENES for m in s.skipped}
    lidar = {(s.name, m) for s in SCENES for m in LIDAR_METHODS}
    assert skipped == {("parallel", "scvx_linear")} | (lidar - LIDAR_POLICIES)
    for r in rows:
        if (r["scene"], r["method"]) in skipped:  # listed with the reason, not run
            assert int(r["episodes"]) == 0 and "default run" in r["note"]
            continue
        assert int(r["episodes"]) == benchmark.QUICK_EPISODES
        for key in ("success_rate", "parked_rate", "crash_rate"):
            assert 0.0 <= float(r[key]) <= 1.0
        assert float(r["policy_ms_per_step"]) > 0.0
    learned = [r for r in rows if r["method"] in ("sb3", "sb3_lidar") and int(r["episodes"])]
    assert all(int(r["train_env_steps"]) > 0 for r in learned)
    ran = [r for r in rows if int(r["episodes"]) > 0]
    assert all(int(r["expert_episodes"]) > 0 for r in ran if r["method"] in ("bc", "dagger"))
    assert all(int(r["expert_labels"]) > 0 for r in ran
               if r["method"] in ("bc_lidar", "dagger", "dagger_vote"))
    # a DAgger run's learner drove (env steps) only where it ran learner rounds: the
    # park_env runs return round 0, where the expert drove every step
    learner_drove = {"parking": True, "parking_cars": True, "bay": False, "parallel": False}
    for r in ran:
        if r["method"] == "dagger":
            assert (int(r["train_env_steps"]) > 0) == learner_drove[r["scene"]], r["scene"]
    assert all(int(r["train_env_steps"]) == 0 for r in rows
               if r["method"] not in ("sb3", "sb3_lidar", "dagger", "dagger_vote"))
    episodes = read_csv(out / "episodes.csv")
    assert len(episodes) == (len(SCENES) * len(METHODS) - len(skipped)) * benchmark.QUICK_EPISODES
    table = (out / "results.md").read_text()
    assert "complete" in table and "INCOMPLETE" not in table
    for m in METHODS:
        assert m.label in table
    for figure in ("success.png", "path_length.png", "trajectories.png", "rl_curve.png"):
        assert (out / figure).stat().st_size > 1000, figure
    traces = json.loads((out / "traces.json").read_text())
    assert set(traces) == {f"{s.name}/{m}" for s in SCENES for m in METHOD_NAMES
                           if (s.name, m) not in skipped}


def small(out: Path, **changes) -> BenchmarkSettings:
    settings = BenchmarkSettings(out=out, episodes=2, scenes=("paper_reverse",),
                                 methods=("scvx_rs", "rs_blind"), workers=1, traces=1,
                                 plots=False, progress=False)
    return replace(settings, **changes)


def test_interrupted_run_keeps_finished_episodes_and_resumes(tmp_path: Path,
                                                            monkeypatch) -> None:
    real = benchmark.run_task
    calls = []

    def interrupt_second(task):
        calls.append(task.method)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(task)

    monkeypatch.setattr(benchmark, "run_task", interrupt_second)
    with pytest.raises(KeyboardInterrupt):
        run_benchmark(small(tmp_path))
    kept = read_csv(tmp_path / "episodes.csv")
    assert [(r["method"], r["seed"]) for r in kept] == [("scvx_rs", "2000"), ("scvx_rs", "2001")]
    assert "INCOMPLETE" in (tmp_path / "results.md").read_text()
    assert [r["method"] for r in read_csv(tmp_path / "results.csv")] == ["scvx_rs"]

    with pytest.raises(benchmark.BenchmarkError, match="--resume"):
        run_benchmark(small(tmp_path))  # a run is there: neither resumed nor overwritten

    monkeypatch.setattr(benchmark, "run_task", real)
    calls.clear()
    rows = run_benchmark(small(tmp_path, resume=True))
    assert [r["method"] for r in rows] == ["scvx_rs", "rs_blind"]
    assert len(read_csv(tmp_path / "episodes.csv")) == 4  # only rs_blind's two were run
    assert "INCOMPLETE" not in (tmp_path / "results.md").read_text()


@pytest.mark.parametrize("cut", ["fields", "last_value"])
def test_resume_drops_a_torn_last_row_and_runs_it_again(tmp_path: Path, caplog,
                                                       cut: str) -> None:
    """A run killed while writing a row leaves a partial last line: --resume drops it
    (warning), redoes that episode, and appends on a line of its own."""
    settings = small(tmp_path / "run", methods=("rs_blind",))
    clean = run_benchmark(small(tmp_path / "clean", methods=("rs_blind",)))
    run_benchmark(settings)
    path = tmp_path / "run" / "episodes.csv"
    text = path.read_bytes()
    last = text.rstrip(b"\r\n").rfind(b"\n") + 1  # where the last row starts
    end = len(text.rstrip(b"\r\n"))
    torn = text[:(last + end) // 2] if cut == "fields" else text[:end - 2]
    path.write_bytes(torn)
    with caplog.at_level(logging.WARNING, logger="agents.benchmark.run"):
        rows = run_benchmark(replace(settings, resume=True))
    assert any("torn last row" in r.getMessage() for r in caplog.records)
    episodes = read_csv(path)
    assert [e["seed"] for e in episodes] == ["2000", "2001"]  # 2001 run again
    assert all(None not in e.values() and None not in e for e in episodes)
    assert path.read_bytes().count(b"\n") == 3 and path.read_bytes().endswith(b"\r\n")
    drop = ("policy_ms_per_step",)  # wall time
    assert [{k: v for k, v in r.items() if k not in drop} for r in rows] == \
        [{k: v for k, v in r.items() if k not in drop} for r in clean]


def test_resume_repairs_a_torn_header_and_refuses_a_broken_file(tmp_path: Path) -> None:
    out = tmp_path / "run"
    out.mkdir()
    path = out / "episodes.csv"
    path.write_text("scene,meth")  # killed as the header was written
    assert benchmark.read_episodes(path) == []
    assert path.read_bytes() == (",".join(benchmark.EPISODE_COLUMNS) + "\r\n").encode()
    row = ",".join(["paper_reverse", "rs_blind", *"0" * (len(benchmark.EPISODE_COLUMNS) - 2)])
    path.write_text(path.read_text() + "paper_reverse,rs_blind,2000\n" + row + "\n")
    with pytest.raises(benchmark.BenchmarkError, match="row 2 has 3 fields"):
        benchmark.read_episodes(path)
    path.write_text("a,b,c\n1,2,3\n")
    with pytest.raises(benchmark.BenchmarkError, match="--overwrite"):
        run_benchmark(small(out, resume=True))


def test_resume_upgrades_an_earlier_version_and_keeps_its_rows(tmp_path: Path,
                                                               caplog) -> None:
    """An episodes.csv written before a column was added is not taken for a torn file:
    --resume rewrites it in this version's columns, every earlier value kept."""
    settings = small(tmp_path, methods=("rs_blind",))
    run_benchmark(settings)
    path = tmp_path / "episodes.csv"
    new = read_csv(path)
    earlier = [c for c in benchmark.EPISODE_COLUMNS if c not in benchmark.ADDED_COLUMNS]
    with path.open("w", newline="") as f:  # the same episodes as an earlier version wrote
        writer = csv.writer(f)
        writer.writerows([earlier, *([e[c] for c in earlier] for e in new)])
    with caplog.at_level(logging.WARNING, logger="agents.benchmark.run"):
        rows = run_benchmark(replace(settings, resume=True))
    assert any("earlier version" in r.getMessage() for r in caplog.records)
    assert not any("torn" in r.getMessage() for r in caplog.records)
    upgraded = read_csv(path)
    assert list(upgraded[0]) == list(benchmark.EPISODE_COLUMNS)
    for before, after in zip(new, upgraded, strict=True):  # no episode run again or lost
        assert {c: after[c] for c in earlier} == {c: before[c] for c in earlier}
        assert after["episode_return"] == "nan"
    assert [r["episodes"] for r in rows] == [2]
    path.write_text(",".join(earlier[:-1]) + "\n")  # a column lost: not an earlier version
    with pytest.raises(benchmark.BenchmarkError, match="--overwrite"):
        benchmark.read_episodes(path)


def test_same_seed_gives_the_same_episodes(tmp_path: Path) -> None:
    a = run_benchmark(small(tmp_path / "a", methods=("scvx_rs",)))
    b = run_benchmark(small(tmp_path / "b", methods=("scvx_rs",)))
    drop = ("policy_ms_per_step",)  # wall time
    assert [{k: v for k, v in r.items() if k not in drop} for r in a] == \
        [{k: v for k, v in r.items() if k not in drop} for r in b]


def test_missing_model_and_unknown_names_are_refused(tmp_path: Path, capsys) -> None:
    missing = tmp_path / "no_such_model.zip"
    with pytest.raises(SystemExit):
        benchmark.main(["--quick", "--out", str(tmp_path / "x"), "--sb3", str(missing)])
    assert str(missing) in capsys.readouterr().err
    with pytest.raises(SystemExit):
        benchmark.main(["--out", str(tmp_path / "y"), "--scenes", "moon"])
    assert "moon" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        benchmark.main(["--out", str(tmp_path / "z"), "--methods", "teleport"])
    assert "teleport" in capsys.readouterr().err
    with pytest.raises(ValueError, match="workers must be an int >= 1, got 0"):
        BenchmarkSettings(out=tmp_path, workers=0)
    with pytest.raises(ValueError, match="traces must be an int >= 0, got -1"):
        BenchmarkSettings(out=tmp_path, traces=-1)


def test_obstacle_blind_planner_plans_the_empty_scene() -> None:
    scene = make_scene("bay")
    settings = PlannerSettings()
    blind = ObstacleBlindPlanner(settings).plan(scene, settings)
    empty = Planner(settings).plan(replace(scene, obstacles=(), bounds=None), settings)
    assert blind.converged and empty.converged
    assert blind.path_length_m == pytest.approx(empty.path_length_m, rel=1e-3)


def test_training_record_reads_rl_and_bc_runs(tmp_path: Path) -> None:
    rl, bc = tmp_path / "rl", tmp_path / "bc"
    rl.mkdir()
    bc.mkdir()
    (rl / "run.json").write_text(json.dumps({"env": "parking-v0", "steps": 100,
                                             "steps_done": 90, "wall_time_s": 5.0}))
    (bc / "run.json").write_text(json.dumps({"env": "parking-v0", "train_episodes": 50,
                                             "wall_time_s": 2.0}))
    assert training_record(rl / "model.zip").env_steps == 90
    record = training_record(bc)
    assert (record.env_steps, record.expert_episodes, record.trained_on) == (0, 50, "parking-v0")
    dagger, cloned = tmp_path / "dagger", tmp_path / "cloned"
    for folder, beta in ((dagger, [1.0, 0.5]), (cloned, [1.0])):
        folder.mkdir()
        (folder / "run.json").write_text(json.dumps({
            "method": "dagger", "env": "ParkEnv/Bay-v0", "train_episodes": 20, "labels": 900,
            "beta": beta, "wall_time_s": 3.0}))
    assert training_record(dagger) == TrainingRecord(900, 20, "ParkEnv/Bay-v0", 3.0, 900)
    assert training_record(cloned).env_steps == 0  # the expert drove every step
    ensemble = tmp_path / "ensemble"
    for i in range(3):
        (ensemble / f"member_{i}").mkdir(parents=True)
        shutil.copyfile(dagger / "run.json", ensemble / f"member_{i}" / "run.json")
    (ensemble / "run.json").write_text(json.dumps({
        "method": "ensemble", "env": "ParkEnv/Bay-v0", "members": ["member_0", "member_1",
                                                                   "member_2"],
        "label_members": [0], "wall_time_s": 9.0}))  # refits of one run's labels
    assert training_record(ensemble) == TrainingRecord(900, 20, "ParkEnv/Bay-v0", 9.0, 900)
    with pytest.raises(FileNotFoundError, match="run.json"):
        training_record(tmp_path / "nothing" / "model.zip")


def test_summary_means_count_successful_episodes_only() -> None:
    scene = benchmark.SCENE_BY_NAME["bay"]
    nan = float("nan")
    base = {name: 0 for name in benchmark.EPISODE_FIELDS}
    base.update(steps=10, policy_time_s=0.01, cusps=1, time_to_park_s=nan, plan_status="",
                failure="", reason="")
    episodes = [
        {**base, "success": True, "parked": True, "crashed": False, "path_length_m": 10.0,
         "time_to_success_s": 4.0, "time_to_park_s": 5.0},
        {**base, "success": False, "parked": False, "crashed": True, "path_length_m": 2.0,
         "time_to_success_s": nan, "cusps": 3, "failure": "crash"},
    ]
    row = benchmark.summarise_cell(scene, "scvx_rs", episodes, None)
    assert (row["success_rate"], row["parked_rate"], row["crash_rate"]) == (0.5, 0.5, 0.5)
    assert row["path_length_m"] == 10.0 and row["time_to_park_s"] == 5.0
    assert row["cusps"] == 1.0 and row["time_to_success_s"] == 4.0
    assert row["policy_ms_per_step"] == pytest.approx(1.0)
    # each rate with its 95 % interval, in the table too: 1 of 2 is 9-91 %
    assert (row["success_low"], row["success_high"]) == pytest.approx((0.0945, 0.9055),
                                                                      abs=1e-4)
    assert (row["crash_low"], row["crash_high"]) == (row["success_low"], row["success_high"])
    assert "| 50 % (9–91) | 50 % | 50 % (9–91) |" in benchmark.markdown_table([row])


def test_method_registry_has_one_entry_per_method() -> None:
    assert METHOD_NAMES == ("scvx_linear", "scvx_rs", "rs_blind", "sb3", "bc", "bc_lidar",
                            "dagger", "sb3_lidar", "dagger_vote")
    assert [m.name for m in METHODS if m.learned] == ["sb3", "bc", "bc_lidar", "dagger",
                                                     "sb3_lidar", "dagger_vote"]
    assert len({m.colour for m in METHODS}) == len(METHODS)
    with pytest.raises(ValueError, match="teleport"):
        method("teleport")


def test_imitation_curve_draws_each_evaluated_round(tmp_path: Path) -> None:
    from agents.benchmark.plots import evaluated_rounds, imitation_curve_figure, returned_round

    def run(folder: Path, rounds: list[tuple[int, tuple[float, float] | None]]) -> Path:
        for i, (labels, evaluation) in enumerate(rounds):
            round_folder = folder / f"round_{i:02d}"
            round_folder.mkdir(parents=True)
            (round_folder / "round.json").write_text(json.dumps({"labels_total": labels}))
            if evaluation is not None:  # a round not evaluated has no eval.json
                (round_folder / "eval.json").write_text(json.dumps(
                    {"success_rate": evaluation[0], "crash_rate": evaluation[1]}))
        return folder

    dagger = run(tmp_path / "dagger", [(100, (0.5, 0.5)), (200, None), (300, (0.975, 0.01))])
    bc = run(tmp_path / "bc", [(300, (0.8, 0.15))])
    assert evaluated_rounds(dagger) == [(100, 50.0, 50.0), (300, 97.5, 1.0)]
    assert returned_round(dagger) is None  # no run.json
    (dagger / "run.json").write_text(json.dumps({"rounds": 3}))
    assert returned_round(dagger) == (300, 97.5)  # recorded before selection: the last
    (dagger / "run.json").write_text(json.dumps({"selected_round": 0}))
    assert returned_round(dagger) == (100, 50.0)
    out = tmp_path / "curve.png"
    assert imitation_curve_figure({"parking_cars": dagger}, None, out, {"parking_cars": bc})
    assert out.stat().st_size > 1000
    assert evaluated_rounds(tmp_path / "none") == []
    assert not imitation_curve_figure({"parking_cars": tmp_path / "none"}, None,
                                      tmp_path / "no.png")
