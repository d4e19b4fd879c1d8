"""Tests of the rates' intervals (agents.evaluation.summary) and of pooling reports
(agents.evaluation.pool)."""

from __future__ import annotations

import json
from dataclasses import asdict

import pytest

from agents.evaluation.pool import PoolError, main, pool
from agents.evaluation.rollout import EpisodeResult, episode_from_record
from agents.evaluation.summary import rate_interval, rate_text, summarise


def _episode(seed: int, success: bool = True, crashed: bool = False) -> EpisodeResult:
    return EpisodeResult(
        seed=seed, success=success, parked=False, crashed=crashed, steps=30,
        episode_return=-2.0, time_to_park_s=float("nan"),
        time_to_success_s=4.0 if success else float("nan"), path_length_m=20.0, cusps=1,
        final_position_error_m=0.5, final_heading_error_deg=3.0, plan_status="",
        plan_path_length_m=float("nan"), plan_cusps=0, planning_time_s=0.0,
        first_planning_time_s=0.0, planner_calls=0, policy_time_s=0.03, replans=0,
        corrections=0, gave_up=False, failure="crash" if crashed else "", reason="")


def _report(seed: int, outcomes: list[tuple[bool, bool]], **entries) -> dict:
    """An agents.evaluate report of episodes ``seed, seed + 1, ...`` (success, crashed)."""
    episodes = [_episode(seed + i, *o) for i, o in enumerate(outcomes)]
    report = summarise(episodes).to_report()
    report.update({"env": "parking-v0", "config": {"vehicles_count": 10}, "seed": seed,
                   "policy": "runs/dagger", "policy_sha256": "ab" * 32, "symmetrised": True,
                   "observation": {"name": "lidar"}, "perturbations": {},
                   "stop_at_success": True,
                   "per_episode": [json.loads(json.dumps(asdict(e)).replace("NaN", "null"))
                                   for e in episodes]})
    report.update(entries)
    return report


def test_rate_interval_is_wilson_and_contains_the_rate() -> None:
    low, high = rate_interval(194, 200)  # 97 %: the textbook Wilson interval
    assert low == pytest.approx(0.93610, abs=1e-4) and high == pytest.approx(0.98618, abs=1e-4)
    assert rate_interval(200, 200)[1] == 1.0 and rate_interval(200, 200)[0] < 1.0
    assert rate_interval(0, 200)[0] == 0.0 and rate_interval(0, 200)[1] > 0.0
    wide, narrow = rate_interval(97, 100), rate_interval(970, 1000)
    assert wide[0] < narrow[0] < 0.97 < narrow[1] < wide[1]  # more episodes, tighter
    for bad in ((3, 0), (-1, 10), (11, 10)):
        with pytest.raises(ValueError, match="count"):
            rate_interval(*bad)


def test_summary_carries_the_intervals_and_the_text_shows_them() -> None:
    summary = summarise([_episode(0), _episode(1, False, True), _episode(2), _episode(3)])
    assert summary.success_interval == rate_interval(3, 4)
    assert summary.crash_interval == rate_interval(1, 4)
    report = summary.to_report()
    assert rate_text(report, "success").startswith("75.0 % (")
    # a report written before reports held intervals: computed from rate and episodes
    old = {k: v for k, v in report.items() if not k.endswith("_interval")}
    assert rate_text(old, "crash") == rate_text(report, "crash")


def test_pool_sums_the_episodes_of_disjoint_seeds() -> None:
    a = _report(3_000_000, [(True, False)] * 199 + [(False, True)])
    b = _report(4_000_000, [(True, False)] * 194 + [(False, True)] * 6)
    pooled = pool([a, b])
    assert pooled["episodes"] == 400
    assert pooled["success_rate"] == pytest.approx(393 / 400)
    assert pooled["crash_rate"] == pytest.approx(7 / 400)
    assert tuple(pooled["crash_interval"]) == rate_interval(7, 400)
    assert pooled["seed_ranges"] == [[3_000_000, 3_000_199], [4_000_000, 4_000_199]]
    assert pooled["policy_sha256"] == "ab" * 32


def test_pool_refuses_what_would_mix_or_double_count() -> None:
    a = _report(0, [(True, False)] * 3)
    with pytest.raises(PoolError, match="no reports"):
        pool([])
    with pytest.raises(PoolError, match="config"):
        pool([a, _report(10, [(True, False)], config={})])
    with pytest.raises(PoolError, match="symmetrised"):
        pool([a, _report(10, [(True, False)], symmetrised=False)])
    with pytest.raises(PoolError, match="another model file"):  # same path, other bytes
        pool([a, _report(10, [(True, False)], policy_sha256="cd" * 32)])
    with pytest.raises(PoolError, match="seed 2 is in two reports"):
        pool([a, _report(2, [(True, False)] * 2)])
    # the same model under another path pools
    moved = pool([a, _report(10, [(True, False)], policy="elsewhere")])
    assert moved["episodes"] == 4 and moved["policy_identity"] == "its sha256"
    # without the hash a path proves nothing (it may have held another model): vouched only
    old = [dict(r, policy_sha256=None) for r in (a, _report(10, [(True, False)]))]
    with pytest.raises(PoolError, match="--same-policy"):
        pool(old)
    vouched = pool(old, same_policy=True)
    assert vouched["episodes"] == 4 and vouched["policy_identity"].startswith("vouched")
    assert vouched["policy_sha256"] is None
    # a report from before symmetrising existed was not symmetrised
    plain = _report(20, [(True, False)], symmetrised=False)
    earlier = {k: v for k, v in _report(30, [(True, False)]).items() if k != "symmetrised"}
    assert pool([plain, earlier])["episodes"] == 2


def test_episode_from_record_turns_null_back_into_nan() -> None:
    row = _report(0, [(False, True)])["per_episode"][0]
    assert row["time_to_success_s"] is None
    episode = episode_from_record(row)
    assert episode.time_to_success_s != episode.time_to_success_s  # NaN
    assert episode.crashed and episode.seed == 0


def test_pool_command_prints_and_writes(tmp_path, capsys) -> None:
    paths = []
    for seed in (0, 100):
        path = tmp_path / f"r{seed}.json"
        path.write_text(json.dumps(_report(seed, [(True, False), (False, True)])))
        paths.append(str(path))
    out = tmp_path / "pooled.json"
    assert main([*paths, "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "4 episodes (seeds 0..1, 100..101)" in text and "success 50.0 % (" in text
    assert json.loads(out.read_text())["episodes"] == 4
    with pytest.raises(SystemExit) as exit_info:
        main([paths[0], paths[0]])
    assert exit_info.value.code == 2
    assert "in two reports" in capsys.readouterr().err
    (tmp_path / "other.json").write_text(json.dumps({"seed": 0}))
    with pytest.raises(SystemExit):
        main(["--same-policy", str(tmp_path / "other.json")])
    assert "not an agents evaluate report" in capsys.readouterr().err
