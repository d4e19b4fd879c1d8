"""The same-matrices solver bench (benchmarks/solver_matrices.py) records the programs a
plan really solves, leaves the plan unchanged, and compares solvers on those programs."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="module")
def script(benchmark_script):
    return benchmark_script("solver_matrices")


def test_recording_keeps_every_subproblem_and_changes_no_plan(script) -> None:
    import planner.backend as backend
    from planner.planner import Planner
    from planner.planner_bench import SUITES

    suite = next(s for s in SUITES if s.name == "reverse_rs")
    plain = Planner(suite.planner_settings()).plan(suite.make(0))
    recorded, converged = script.record_programs("reverse_rs", 1)
    assert backend.solve_cone is script.solve_cone  # the wrapper is taken off again
    assert converged == 1 and len(recorded) >= len(plain.iterations) >= 1
    again = Planner(suite.planner_settings()).plan(suite.make(0))
    assert again.path_length_m == plain.path_length_m
    assert all(item.program.P is None for item in recorded)


def test_solvers_agree_on_the_same_programs(script) -> None:
    recorded, _ = script.record_programs("reverse_linear", 1)
    table = script.compare(recorded[:3], ["qoco", "ecos", "clarabel"], repeats=1)
    assert all(row["solved"] == 3 for row in table.values())
    assert table["qoco"]["max_relative_cost_difference"] == 0.0
    # QOCO and ECOS agree closely; Clarabel stops at the backend's duality gap in its own
    # scaling (1e-4), which can leave its value further off
    assert table["ecos"]["max_relative_cost_difference"] < 1e-3
    assert table["clarabel"]["max_relative_cost_difference"] < 2e-2
    assert all(row["median_s"] > 0 and row["iterations"] > 0 for row in table.values())


def test_the_script_prints_a_table_and_refuses_unknown_solvers(script, capsys) -> None:
    assert script.main(["--suite", "reverse_rs", "--seeds", "1", "--repeats", "1",
                        "--solvers", "clarabel,qoco"]) == 0
    out = capsys.readouterr().out
    assert "reverse_rs: 1 plans (1 converged)" in out
    assert "| clarabel |" in out and "| qoco |" in out
    with pytest.raises(SystemExit):
        script.main(["--solvers", "gurobi"])
