"""The ensemble probe (benchmarks/ensemble_probe.py): the median vote and its command line."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "ensemble_probe.py"
BAY_POLICY = ROOT / "benchmarks" / "baselines" / "dagger" / "bay"


def _probe_module():
    spec = importlib.util.spec_from_file_location("ensemble_probe", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class _Fixed:
    """A member that always gives the same action and counts its resets."""

    info = None

    def __init__(self, action: list[float]) -> None:
        self.action = np.array(action, dtype=np.float32)
        self.resets = 0

    def reset(self) -> None:
        self.resets += 1

    def __call__(self, observation: object) -> np.ndarray:
        return self.action


def test_the_ensemble_takes_each_entry_s_median_over_its_members() -> None:
    members = [_Fixed([1.0, -0.5]), _Fixed([0.2, 0.9]), _Fixed([-1.0, 0.1])]
    policy = _probe_module().MedianPolicy(members)
    policy.reset()
    assert all(m.resets == 1 for m in members)
    np.testing.assert_array_equal(policy(None), np.array([0.2, 0.1], dtype=np.float32))
    assert policy.calls == 1


@pytest.mark.skipif(not (BAY_POLICY / "policy.zip").is_file(), reason="no committed policy")
def test_an_ensemble_of_one_policy_twice_runs_from_the_command_line(tmp_path: Path) -> None:
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "probe.json"
    result = subprocess.run(
        [sys.executable, str(SCRIPT), str(BAY_POLICY), str(BAY_POLICY), "--env",
         "ParkEnv/Bay-v0", "--seed", "3000000", "--episodes", "2", "--json", str(out)],
        capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert result.returncode == 0, result.stderr
    report = json.loads(out.read_text())
    assert report["episodes"] == 2 and len(report["members"]) == 2
    assert 0.0 <= report["success_rate"] <= 1.0 and report["cpu_ms_per_step"] > 0.0
    assert "2 members on ParkEnv/Bay-v0" in result.stdout
