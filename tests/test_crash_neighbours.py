"""The crash-against-neighbours script (benchmarks/crash_neighbours.py): it counts a
scene's parked cars near the goal and tabulates episodes by that count."""

from __future__ import annotations

import json

import pytest


@pytest.fixture(scope="module")
def script(benchmark_script):
    return benchmark_script("crash_neighbours")


def test_neighbours_are_the_parked_cars_near_the_goal(script) -> None:
    import gymnasium as gym
    import highway_env  # noqa: F401

    empty = gym.make("parking-v0", config={"vehicles_count": 0})
    busy = gym.make("parking-v0", config={"vehicles_count": 10})
    assert script.goal_neighbours(empty, 3, 4.5) == 0
    assert script.goal_neighbours(busy, 3, 1000.0) == 10  # every parked car
    near = [script.goal_neighbours(busy, seed, 4.5) for seed in range(20)]
    assert all(0 <= n <= 2 for n in near) and len(set(near)) > 1


def test_the_table_counts_each_group(script) -> None:
    text = script.table([(0, True, False), (0, True, False), (1, False, True),
                         (1, True, False), (2, False, False)])
    rows = text.splitlines()[2:]
    assert rows[0].startswith("| 0 | 2 | 100.0 % | 0.0 % | 0.0–")
    assert rows[1].startswith("| 1 | 2 | 50.0 % | 50.0 % |")
    assert rows[2].startswith("| 2 | 1 | 0.0 % | 0.0 % |")


def test_a_record_of_another_env_is_refused(script, tmp_path, capsys) -> None:
    record = tmp_path / "bay.json"
    record.write_text(json.dumps({"env": "ParkEnv/Bay-v0", "per_episode": []}))
    with pytest.raises(SystemExit) as exit_:
        script.main([str(record)])
    assert exit_.value.code == 2 and "parking-v0" in capsys.readouterr().err
