"""Hostile input to the planner and its command line: every case ends quickly with a
one-line message or a ``bad_input`` plan naming the field; nothing hangs, nothing
already written is lost."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

import park_env.scenario_io as scenario_io
from park_env.scenario import MAX_OBSTACLES, Scenario, ScenarioError
from park_env.scenes import make_scene
from park_env.vehicle import PAPER_CAR
from planner import Planner
from planner.cli import main

VEHICLE = {"wheelbase": 1.0, "front_overhang": 0.1, "rear_overhang": 0.1, "width": 0.5,
           "max_steer": 0.5, "max_speed": 1.0}


def scenario_file(tmp_path: Path, text: str, name: str = "s.json") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def plan_json(tmp_path: Path, spec: str, *extra: str) -> tuple[int, dict]:
    out = tmp_path / "plan.json"
    code = main(["plan", spec, "--out", str(out), *extra])
    return code, json.loads(out.read_text())


def test_a_fifo_is_refused_without_blocking(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe.json"
    os.mkfifo(fifo)
    code, plan = plan_json(tmp_path, str(fifo))
    assert code == 1 and plan["status"] == "bad_input"
    assert "not a regular file" in plan["reason"]


def test_a_symlink_to_dev_zero_is_refused(tmp_path: Path) -> None:
    link = tmp_path / "zero.json"
    link.symlink_to("/dev/zero")
    _, plan = plan_json(tmp_path, str(link))
    assert plan["status"] == "bad_input" and "not a regular file" in plan["reason"]


def test_an_oversized_file_is_refused(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(scenario_io, "MAX_FILE_BYTES", 100)
    path = scenario_file(tmp_path, json.dumps({"start": [0, 0, 0], "pad": "x" * 200}))
    _, plan = plan_json(tmp_path, str(path))
    assert plan["status"] == "bad_input" and "more than the limit" in plan["reason"]


@pytest.mark.parametrize("text,words", [
    ('{"start": [' + "9" * 400 + ', 0, 0], "goal": [1, 1, 0], "vehicle": VEHICLE}',
     "not a representable number"),
    ('{"start": [' + "9" * 5000 + ", 0, 0]}", "JSON that cannot be read"),
    ('{"start": ' + "[" * 100_000 + "]" * 100_000 + "}", "JSON that cannot be read"),
], ids=["400-digit integer", "5000-digit integer", "nested 100000 deep"])
def test_unreadable_numbers_and_nesting_are_refused(tmp_path: Path, text, words) -> None:
    path = scenario_file(tmp_path, text.replace("VEHICLE", json.dumps(VEHICLE)))
    _, plan = plan_json(tmp_path, str(path))
    assert plan["status"] == "bad_input" and words in plan["reason"]


@pytest.mark.parametrize("start,goal,field,words", [
    ([1e300, 0, 0], [1, 1, 0], "start", "coordinates"),
    ([0, 0, 0], [5, 1, 1e20], "goal", "heading"),
    (["1", 0, 0], [5, 1, 0], "start", "not a number"),
    ([True, 0, 0], [5, 1, 0], "start", "not a number"),
], ids=["coordinate 1e300", "heading 1e20", "string", "boolean"])
def test_bad_pose_numbers_name_the_field(tmp_path: Path, start, goal, field, words) -> None:
    path = scenario_file(tmp_path, json.dumps({"start": start, "goal": goal,
                                               "vehicle": VEHICLE}))
    _, plan = plan_json(tmp_path, str(path))
    assert plan["status"] == "bad_input"
    assert plan["reason"].startswith(field) and words in plan["reason"]


def test_a_boolean_vehicle_number_is_refused(tmp_path: Path) -> None:
    path = scenario_file(tmp_path, json.dumps({"start": [0, 0, 0], "goal": [5, 1, 0],
                                               "vehicle": VEHICLE | {"wheelbase": True}}))
    _, plan = plan_json(tmp_path, str(path))
    assert plan["status"] == "bad_input" and "wheelbase" in plan["reason"]


def test_too_many_obstacles_are_refused() -> None:
    square = ((0, 0), (1, 0), (1, 1), (0, 1))
    with pytest.raises(ScenarioError, match="limit"):
        Scenario(start=(5, 5, 0), goal=(9, 9, 0), vehicle=PAPER_CAR,
                 obstacles=(square,) * (MAX_OBSTACLES + 1))


def test_an_enclosed_goal_is_found_wherever_the_start_is() -> None:
    """The goal inside a closed ring of walls, the start 50 m away and no bounds."""
    ring = [((-3, -3), (3, -3), (3, -2), (-3, -2)), ((-3, 2), (3, 2), (3, 3), (-3, 3)),
            ((-3, -2), (-2, -2), (-2, 2), (-3, 2)), ((2, -2), (3, -2), (3, 2), (2, 2))]
    scenario = Scenario(start=(50.0, 0.0, 0.0), goal=(0.0, 0.0, 0.0), vehicle=PAPER_CAR,
                        obstacles=tuple(ring), collision_model="point")
    plan = Planner().plan(scenario)
    assert plan.status == "infeasible" and "enclosed" in plan.reason


@pytest.mark.parametrize("flags,words", [
    (["--nodes", "2"], "nodes_per_section"),
    (["--nodes", "100000"], "nodes_per_section"),
    (["--sections", "0"], "sections"),
    (["--time-budget", "nan"], "time_budget_s"),
])
def test_bad_settings_end_in_one_line(tmp_path: Path, capsys, flags, words) -> None:
    assert main(["plan", "bay", "--out", str(tmp_path / "p.json"), *flags]) == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith("error:") and words in error and "\n" not in error


def test_out_that_is_a_folder_or_unwritable(tmp_path: Path, capsys) -> None:
    assert main(["plan", "bay", "--out", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err
    blocker = tmp_path / "file"
    blocker.write_text("keep me")
    assert main(["plan", "bay", "--out", str(blocker / "p.json")]) == 2
    assert "cannot" in capsys.readouterr().err
    assert main(["plan", "bay", "paper_reverse", "--out", str(blocker)]) == 2
    assert "is a file" in capsys.readouterr().err
    assert blocker.read_text() == "keep me"


def test_a_failed_write_keeps_the_previous_plan(tmp_path: Path, monkeypatch) -> None:
    import planner.cli as cli

    out = tmp_path / "p.json"
    out.write_text("previous")

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(cli.os, "replace", full_disk)  # the last step of the write fails
    assert main(["plan", "bay", "--out", str(out)]) == 2
    assert out.read_text() == "previous"
    assert [p.name for p in tmp_path.iterdir()] == ["p.json"]  # no temporary left


def test_a_batch_goes_on_past_bad_files_and_keeps_every_output(tmp_path: Path) -> None:
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
    (tmp_path / "a" / "x.json").write_text("{not json")
    (tmp_path / "b" / "x.json").write_text(json.dumps(make_scene("paper_reverse").to_dict()))
    os.mkfifo(tmp_path / "b" / "pipe.json")
    out = tmp_path / "out"
    code = main(["plan", str(tmp_path / "a" / "x.json"), str(tmp_path / "b" / "x.json"),
                 str(tmp_path / "b" / "pipe.json"), "--out", str(out)])
    assert code == 1  # not every scene converged
    summary = json.loads((out / "summary.json").read_text())
    assert [(s["name"], s["status"]) for s in summary] == [
        ("x", "bad_input"), ("x-2", "converged"), ("pipe", "bad_input")]
    assert {p.name for p in out.iterdir()} == {"x.json", "x-2.json", "pipe.json",
                                              "summary.json"}


def test_verbose_flag_works_after_the_command(tmp_path: Path, caplog) -> None:
    import logging

    caplog.set_level(logging.DEBUG, logger="planner.scvx")
    assert main(["plan", "paper_reverse", "-v", "--out", str(tmp_path / "p.json")]) == 0
    assert any("merit" in r.getMessage() for r in caplog.records)


def test_a_car_steering_nearly_90_degrees_moves_along_its_heading() -> None:
    """With max_steer 1.5707 rad a car turns through radians in millimetres; the dense
    rollout samples by heading too, so the re-simulated path never slides sideways."""
    import dataclasses

    import numpy as np

    car = dataclasses.replace(PAPER_CAR, max_steer=1.5707)
    for goal in ((3.0, 1.0, 2.0), (-2.0, 2.5, -1.0)):
        plan = Planner().plan(Scenario(start=(0.0, 0.0, 0.0), goal=goal, vehicle=car))
        assert plan.converged, plan.reason
        traj = plan.trajectory
        mid = 0.5 * (traj.heading[1:] + traj.heading[:-1])
        dx, dy = np.diff(traj.x), np.diff(traj.y)
        sideways = np.abs(-np.sin(mid) * dx + np.cos(mid) * dy)
        assert sideways.max() < 1e-4
        assert np.abs(np.diff(traj.heading)).max() <= 0.05 + 1e-9


@pytest.mark.parametrize("name", ["../../evil", "a/b", "", "nul\0"])
def test_a_scenario_name_that_is_not_a_file_name_is_refused(name) -> None:
    with pytest.raises(ScenarioError, match="name"):
        Scenario(start=(0, 0, 0), goal=(1, 1, 0), vehicle=PAPER_CAR, name=name)
