"""The planner bench: its tables, the cold/warm identity check and run comparison."""

from __future__ import annotations

import json

from planner import planner_bench as bench


def test_bench_reports_cold_and_warm_and_compares_runs(tmp_path) -> None:
    out = tmp_path / "bench"
    result = bench.run(2, ["reverse_rs", "bay_rs", "bay_rs_linf"], workers=1, out=out,
                       fresh_seeds=1)
    summary = result["summary"]
    assert set(summary) == {"reverse_rs", "bay_rs", "bay_rs_linf"}
    for s in summary.values():
        assert s["cases"] == 2 and s["cold_differs_from_warm"] == 0
        assert s["cold_median_ms"] > 0 and s["warm_median_ms"] > 0
        assert s["iteration_ms"]["solve"] > 0
    text = (out / "bench.md").read_text()
    assert "bay_rs_linf" in text and "Fresh processes" in text
    data = json.loads((out / "bench.json").read_text())
    assert len(data["fresh_processes"]) == 3
    assert all(r["exit"] == 0 for r in data["fresh_processes"])
    path = out / "bench.json"
    assert bench.compare(path, path)[-1] == "6 common cases, 0 differ"
    changed = json.loads(path.read_text())
    changed["cases"][0]["status"] = "iteration_limit"
    other = tmp_path / "other.json"
    other.write_text(json.dumps(changed))
    assert bench.compare(path, other)[-1].endswith(" 1 differ")


def test_bench_counts_every_attempts_iterations_and_takes_planner_settings(tmp_path) -> None:
    """Each case counts the SCvx iterations of all its attempts (at least the returned
    attempt's), and --planner settings reach every suite: a lower max_iterations caps
    them (the paper's straight line needs more than 3 iterations)."""
    free = bench.run(2, ["reverse_linear"], workers=1, out=tmp_path / "a")
    capped = bench.run(2, ["reverse_linear"], workers=1, out=tmp_path / "b",
                       overrides={"max_iterations": 3})
    rows = json.loads((tmp_path / "a" / "bench.json").read_text())["cases"]
    assert all(r["total_iterations"] >= r["iterations"] >= 1 for r in rows)
    assert free["summary"]["reverse_linear"]["mean_total_iterations"] == \
        sum(r["total_iterations"] for r in rows) / len(rows)
    capped_rows = json.loads((tmp_path / "b" / "bench.json").read_text())["cases"]
    assert all(r["iterations"] <= 3 for r in capped_rows)
    assert capped["meta"]["planner"] == {"max_iterations": 3}
    assert '{"max_iterations": 3}' in (tmp_path / "b" / "bench.md").read_text()
    lines = bench.compare(tmp_path / "a" / "bench.json", tmp_path / "b" / "bench.json")
    capped_mean = sum(r["total_iterations"] for r in capped_rows) / len(capped_rows)
    assert (f"reverse_linear: all attempts' iterations "
            f"{free['summary']['reverse_linear']['mean_total_iterations']:.2f} -> "
            f"{capped_mean:.2f} a plan (2 cases)") in lines
    assert free["summary"]["reverse_linear"]["success_rate"] == 1.0
