"""Tests of the evaluation command (agents.evaluate)."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import park_env  # noqa: F401  (registers the ids)
from agents.common.envs import rollout_config
from agents.evaluation.evaluate import main
from agents.evaluation.rollout import EpisodeResult, run_episode
from agents.evaluation.summary import summarise
from park_env.scenario import Scenario
from park_env.vehicle import TPCAP_CAR

REQUIRED = {"episodes", "success_rate", "crash_rate", "mean_path_length_m", "parked_rate",
            "mean_time_to_park_s", "mean_cusps", "mean_planning_time_s", "per_episode"}


@pytest.mark.parametrize("env_id, config", [
    ("ParkEnv/PaperReverse-v0", None),
    ("parking-v0", '{"vehicles_count": 2}'),
])
def test_evaluate_writes_a_json_report(tmp_path, capsys, env_id, config) -> None:
    out = tmp_path / "report.json"
    argv = ["--policy", "expert", "--env", env_id, "--episodes", "2", "--seed", "5",
            "--json", str(out), "--quiet"]
    if config:
        argv += ["--config", config]
    assert main(argv) == 0
    report = json.loads(out.read_text())
    assert set(report) >= REQUIRED
    assert report["episodes"] == 2 and len(report["per_episode"]) == 2
    assert [e["seed"] for e in report["per_episode"]] == [5, 6]
    assert report["success_rate"] == 1.0 and report["crash_rate"] == 0.0
    assert report["parked_rate"] == 1.0
    assert report["mean_path_length_m"] > 0
    if config:
        assert report["config"] == {"vehicles_count": 2}
    text = capsys.readouterr().out
    assert "strict parked 100.0%" in text and str(out) in text


def test_evaluate_rejects_bad_json() -> None:
    with pytest.raises(SystemExit, match="--config"):
        main(["--env", "parking-v0", "--config", "{not json", "--episodes", "1"])


def test_summarise_counts_failures() -> None:
    base = dict(seed=0, success=True, parked=True, crashed=False, steps=10,
                episode_return=-3.0, time_to_park_s=2.0, time_to_success_s=1.0,
                path_length_m=5.0, cusps=1,
                final_position_error_m=0.01, final_heading_error_deg=0.1,
                plan_status="converged", plan_path_length_m=5.0, plan_cusps=1,
                planning_time_s=0.5, first_planning_time_s=0.5, planner_calls=1,
                policy_time_s=0.6, replans=0, corrections=0, gave_up=False, failure="", reason="")
    failed = dict(base, seed=1, success=False, parked=False, time_to_park_s=float("nan"),
                  failure="planner", gave_up=True, plan_status="infeasible")
    failed.update(path_length_m=1.0, cusps=0, episode_return=-5.0, steps=30)
    summary = summarise([EpisodeResult(**base), EpisodeResult(**failed)])
    assert summary.success_rate == 0.5 and summary.parked_rate == 0.5
    assert summary.planner_failure_rate == 0.5
    assert summary.failures == {"planner": 1}
    assert summary.mean_time_to_park_s == 2.0
    # plain means over every episode, success_ means over the successful ones
    assert (summary.mean_path_length_m, summary.mean_success_path_length_m) == (3.0, 5.0)
    assert (summary.mean_cusps, summary.mean_success_cusps) == (0.5, 1.0)
    assert (summary.mean_return, summary.mean_episode_steps) == (-4.0, 20.0)
    assert summary.policy_ms_per_step == pytest.approx(1e3 * 1.2 / 40)
    report = summary.to_report()
    assert report["mean_time_to_success_s"] == 1.0 and report["failures"] == {"planner": 1}


def test_summary_report_has_none_for_missing_means() -> None:
    base = dict(seed=0, success=False, parked=False, crashed=True, steps=3,
                episode_return=0.0, time_to_park_s=float("nan"),
                time_to_success_s=float("nan"), path_length_m=0.5, cusps=0,
                final_position_error_m=4.0, final_heading_error_deg=10.0, plan_status="",
                plan_path_length_m=float("nan"), plan_cusps=0, planning_time_s=0.0,
                first_planning_time_s=0.0, planner_calls=0, policy_time_s=0.01, replans=0,
                corrections=0, gave_up=False, failure="crash", reason="")
    report = summarise([EpisodeResult(**base)]).to_report()
    assert report["mean_time_to_park_s"] is None and report["mean_success_cusps"] is None
    assert report["mean_first_planning_time_s"] is None and report["crash_rate"] == 1.0
    json.dumps(report, allow_nan=False)  # JSON-ready: no NaN
    with pytest.raises(ValueError, match="no episodes"):
        summarise([])


# ---------------------------------------------------------------------------- episode end
class _Coast:
    """A ParkingPolicy that coasts forward and never says it is done."""

    done = False
    planned_poses = None

    def __init__(self) -> None:
        from agents.policies.contract import PolicyInfo

        self.info = PolicyInfo()

    def reset(self) -> None:
        pass

    def __call__(self, observation) -> np.ndarray:
        return np.array([0.2, 0.0], dtype=np.float32)


def _near_goal(**config) -> gym.Env:
    """park_env with the goal 0.3 m ahead: the loose success fires on the first step."""
    scenario = Scenario(start=(0.0, 0.0, 0.0), goal=(0.3, 0.0, 0.0), vehicle=TPCAP_CAR,
                        bounds=(-10.0, -10.0, 10.0, 10.0), name="near_goal")
    return gym.make("ParkEnv/Scenario-v0", scenario=scenario, max_episode_steps=20, **config)


def test_run_episode_ends_at_park_env_termination_and_never_steps_past_it() -> None:
    result = run_episode(_near_goal(), _Coast(), seed=0)  # no ResetNeeded
    assert result.steps == 1 and result.success and not result.crashed
    assert result.failure == ""  # ended at the env's own success


def test_run_episode_drives_on_past_success_with_success_termination_none() -> None:
    env = _near_goal(**rollout_config("ParkEnv/Scenario-v0", None, stop_at_success=False))
    result = run_episode(env, _Coast(), seed=0)
    assert result.steps == 20 and result.success  # ran to the time limit
    assert result.failure == "timeout"


def test_rollout_config_turns_success_termination_off_only_when_driving_on() -> None:
    assert rollout_config("ParkEnv/Bay-v0", None, False) == {"success_termination": "none"}
    assert rollout_config("ParkEnv/Bay-v0", {"range_sensor_beams": 4}, False) == {
        "range_sensor_beams": 4, "success_termination": "none"}
    kept = {"success_termination": "is_parked"}
    assert rollout_config("ParkEnv/Bay-v0", kept, False) == kept  # the user's choice stays
    assert rollout_config("ParkEnv/Bay-v0", None, True) == {}  # stop_at_success: unchanged
    assert rollout_config("parking-v0", {"vehicles_count": 2}, False) == {"vehicles_count": 2}


def _report(policy: str) -> dict:
    result = EpisodeResult(
        seed=0, success=True, parked=False, crashed=False, steps=10, time_to_park_s=np.nan,
        time_to_success_s=2.0, path_length_m=3.0, cusps=0, final_position_error_m=1.0,
        final_heading_error_deg=2.0, plan_status="", plan_path_length_m=np.nan,
        plan_cusps=0, planning_time_s=0.0, first_planning_time_s=0.0, planner_calls=0,
        policy_time_s=0.01, replans=0, corrections=0, gave_up=False, failure="", reason="",
        episode_return=-1.0)
    report = summarise([result]).to_report()
    report.update({"env": "parking-v0", "config": {}, "seed": 0, "policy": policy,
                   "perturbations": {"action_noise": 0.1}, "stop_at_success": True,
                   "wall_time_s": 1.0, "steps_per_s": 10.0, "per_episode": [vars(result)]})
    return report


def test_format_report_prints_planner_fields_for_the_expert_only() -> None:
    from agents.evaluation.evaluate import format_report

    learned = format_report(_report("runs/bc/model.zip"))
    assert "planning" not in learned and "planner failures" not in learned
    assert "(plan" not in learned and "env's own termination" in learned
    assert '"action_noise": 0.1' in learned
    expert = format_report(_report("expert"))
    assert "planner failures" in expert and "(plan" in expert
