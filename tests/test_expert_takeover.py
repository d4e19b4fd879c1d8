"""The expert-takeover script (benchmarks/expert_takeover.py): it replays a crash and
finds the latest step from which the expert, taking over, parks."""

from __future__ import annotations

import json

import numpy as np
import pytest


@pytest.fixture(scope="module")
def script(benchmark_script):
    return benchmark_script("expert_takeover")


@pytest.fixture(scope="module")
def lot():
    from agents.common.observations import Observation
    from agents.expert.labeller import ExpertLabeller

    env = Observation(name="lidar").make_env("parking-v0", {"vehicles_count": 10})
    env.reset(seed=0)
    return env, ExpertLabeller(env)


class Constant:
    """A policy that always takes the same action."""

    def __init__(self, action: tuple[float, float]) -> None:
        self.action = np.asarray(action, np.float32)

    def reset(self) -> None:
        pass

    def __call__(self, observation) -> np.ndarray:
        return self.action


def test_a_crash_is_replayed_and_the_expert_takes_over_in_time(script, lot) -> None:
    env, labeller = lot
    policy = Constant((1.0, 0.3))  # full throttle, a little left: into the lot's edge
    outcome, step, actions, _ = script.drive(env, 3, [], policy, labeller, None, 100)
    assert outcome == "crash"
    takeover = script.replay_crash(env, 3, policy, labeller, 10, 100, 30.0)
    assert takeover.crash_step == step
    assert takeover.policy_action == pytest.approx((1.0, 0.3))
    assert takeover.rescue_steps_before is not None
    assert takeover.speed_mps > 5.0 and 0.0 < takeover.nearest_m < 30.0
    start = takeover.crash_step - takeover.rescue_steps_before
    assert script.drive(env, 3, actions, policy, labeller, start, 100)[0] == "success"
    if start > 0:  # one step later is too late, or it would have been found
        assert script.drive(env, 3, actions, policy, labeller, start + 1, 100)[0] != "success"


def test_an_episode_without_a_crash_gives_no_takeover(script, lot) -> None:
    env, labeller = lot
    assert script.replay_crash(env, 3, Constant((0.0, 0.0)), labeller, 10, 5, 30.0) is None


def test_the_table_counts_the_rescues(script) -> None:
    rows = [script.Takeover(1, 20, 0, 4.0, 2.5, (0.1, 0.9), (-1.0, 0.0)),
            script.Takeover(2, 25, None, 4.4, 3.0, (0.0, -0.9), (0.3, 0.5)),
            script.Takeover(3, 30, 0, 2.0, 2.0, (0.5, 0.5), (0.5, 0.4))]
    text = script.table(rows, 10)
    assert "| 1 | 20 | 0 | 4.00 | 2.50 | [0.1, 0.9] | [-1.0, 0.0] |" in text
    assert "| 2 | 25 | > 10 |" in text
    assert text.endswith("3 crashes; the expert parks 2 from 0; 1 not within 10 steps")


def test_a_perturbed_record_is_refused(script, tmp_path, capsys) -> None:
    record = tmp_path / "noisy.json"
    record.write_text(json.dumps({"env": "parking-v0", "per_episode": [],
                                  "perturbations": {"action_noise": 0.1}}))
    with pytest.raises(SystemExit) as exit_:
        script.main([str(record)])
    assert exit_.value.code == 2 and "perturbations" in capsys.readouterr().err
