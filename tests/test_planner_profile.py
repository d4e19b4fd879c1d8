"""The planner profile script (benchmarks/planner_profile.py) reads its parts from a real
profile: each part's time is within the planning calls' and the solver's is found."""

from __future__ import annotations

import cProfile
import pstats

import pytest


@pytest.fixture(scope="module")
def script(benchmark_script):
    return benchmark_script("planner_profile")


def test_parts_are_read_from_the_profile_of_a_plan(script) -> None:
    from planner.planner import Planner
    from planner.planner_bench import SUITES

    suite = next(s for s in SUITES if s.name == "reverse_rs")
    planner = Planner(suite.planner_settings())
    profile = cProfile.Profile()
    profile.enable()
    planner.plan(suite.make(0))
    profile.disable()
    total, parts = script.part_times(pstats.Stats(profile))
    assert total > 0 and set(parts) == {p[0] for p in script.PARTS}
    assert parts["Clarabel solve"] > 0 and parts["assembly"] > 0
    assert all(0 <= seconds <= total for seconds in parts.values())


def test_the_script_prints_a_table_and_refuses_bad_counts(script, capsys) -> None:
    assert script.main(["--suite", "reverse_rs", "--seeds", "1", "--top", "0"]) == 0
    out = capsys.readouterr().out
    assert "reverse_rs: 1 plans (1 converged)" in out
    for part, *_ in script.PARTS:
        assert f"| {part} |" in out
    with pytest.raises(SystemExit):
        script.main(["--seeds", "0"])
