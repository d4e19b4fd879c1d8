"""Tests of expert dataset collection (agents.collect): Minari round trip, replay,
reproducibility across worker counts, nothing left behind on failure, Ray."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

minari = pytest.importorskip("minari")
pytest.importorskip("h5py")

import park_env  # noqa: E402, F401  (registers the ids)
from agents.learning import collect as collect_mod  # noqa: E402
from agents.learning.collect import (  # noqa: E402
    CollectError,
    CollectSettings,
    DatasetExistsError,
    collect,
    main,
)
from agents.policies.contract import PolicyInfo  # noqa: E402

ENV_ID = "ParkEnv/PaperReverse-v0"


def leftovers(root: Path) -> list[str]:
    """Everything under the root but namespace metadata files."""
    if not root.exists():
        return []
    return sorted(str(p.relative_to(root)) for p in root.rglob("*")
                  if p.is_file() and p.name != "namespace_metadata.json")


def episodes_of(dataset_id: str) -> list:
    return list(minari.load_dataset(dataset_id).iterate_episodes())


def assert_same_episodes(a: list, b: list) -> None:
    assert len(a) == len(b)
    for ea, eb in zip(a, b, strict=True):
        assert ea.id == eb.id
        for key in ea.observations:
            np.testing.assert_array_equal(ea.observations[key], eb.observations[key])
        np.testing.assert_array_equal(ea.actions, eb.actions)
        np.testing.assert_array_equal(ea.rewards, eb.rewards)
        np.testing.assert_array_equal(ea.terminations, eb.terminations)
        np.testing.assert_array_equal(ea.truncations, eb.truncations)
        assert set(ea.infos) == set(eb.infos)
        for key in ea.infos:
            np.testing.assert_array_equal(ea.infos[key], eb.infos[key])


# ---------------------------------------------------------------------------- helpers used by
# worker processes (importable as ``test_agents_collect`` there: pytest puts tests/ on sys.path
# and spawned workers inherit it)
class _StepPolicy:
    """Brakes; on its third call in a process it raises (``mode="raise"``) or kills the
    process (``mode="die"``)."""

    calls = 0
    done = False
    info = PolicyInfo()
    planned_poses = None

    def __init__(self, mode: str) -> None:
        self.mode = mode

    def reset(self) -> None:
        pass

    def __call__(self, obs) -> np.ndarray:
        type(self).calls += 1
        if type(self).calls >= 3:
            if self.mode == "die":
                os._exit(3)
            raise RuntimeError("boom: injected worker failure")
        return np.zeros(2, dtype=np.float32)


def raising_policy(env: gym.Env) -> _StepPolicy:
    return _StepPolicy("raise")


def dying_policy(env: gym.Env) -> _StepPolicy:
    return _StepPolicy("die")


# ---------------------------------------------------------------------------- round trip
def test_round_trip_load_and_replay(datasets_root: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    for name in ("jax", "jax.tree_util"):  # collecting must not need minari[create] (JAX)
        monkeypatch.setitem(sys.modules, name, None)
    settings = CollectSettings(ENV_ID, episodes=3, seed=3)
    report = collect(settings, "test/rev-v0", workers=1, progress=False)
    assert report["episodes"] == 3 and report["success_rate"] == 1.0
    assert report["crash_rate"] == 0.0 and report["episodes_per_s"] > 0
    assert Path(report["path"]) == datasets_root / "test" / "rev-v0"

    dataset = minari.load_dataset("test/rev-v0")
    assert dataset.total_episodes == 3 and dataset.total_steps == report["steps"]
    env = gym.make(ENV_ID)
    assert dataset.observation_space == env.observation_space
    assert dataset.action_space == env.action_space
    meta = dataset.storage.metadata
    assert meta["algorithm_name"] == collect_mod.ALGORITHM_NAME
    recorded = json.loads(meta["scvx_parking"])
    assert recorded["env_id"] == ENV_ID and recorded["seed"] == 3
    assert recorded["planner_settings"]["init"] == "rs"
    assert "curvature_margin" in recorded["expert_settings"]
    assert "settings: {" in meta["description"]
    episode_meta = list(dataset.storage.get_episode_metadata(range(3)))
    assert [m["seed"] for m in episode_meta] == [3, 4, 5]
    assert all(bool(m["success"]) and m["plan_status"] == "converged" for m in episode_meta)

    for episode, seed in zip(dataset.iterate_episodes(), (3, 4, 5), strict=True):
        n = len(episode)
        assert n == episode.actions.shape[0] == len(episode.rewards) > 0
        assert episode.observations["observation"].shape == (n + 1, 6)
        assert episode.infos["is_success"].shape == (n + 1,)
        assert bool(episode.terminations[-1]) and not episode.terminations[:-1].any()
        assert bool(episode.infos["is_success"][-1])  # park_env ends at the loose success
        # Replaying the recorded actions from the same seed gives the recorded episode.
        obs, _ = env.reset(seed=seed)
        for key in obs:
            np.testing.assert_array_equal(obs[key], episode.observations[key][0])
        for k in range(n):
            obs, reward, terminated, truncated, info = env.step(episode.actions[k])
            for key in obs:
                np.testing.assert_array_equal(obs[key], episode.observations[key][k + 1])
            assert reward == pytest.approx(episode.rewards[k], abs=0)
            assert terminated == bool(episode.terminations[k])
            assert truncated == bool(episode.truncations[k])
            assert info["position_error_m"] == episode.infos["position_error_m"][k + 1]
    env.close()


def test_same_seed_same_dataset_with_one_and_two_workers(datasets_root: Path) -> None:
    settings = CollectSettings(ENV_ID, episodes=3, seed=10)
    one = collect(settings, "one-v0", workers=1, progress=False)
    two = collect(settings, "two-v0", workers=2, progress=False)
    assert one["backend"] == "this process" and two["backend"] == "2 processes"
    assert_same_episodes(episodes_of("one-v0"), episodes_of("two-v0"))


def test_expert_episodes_do_not_depend_on_earlier_ones() -> None:
    """No solver state carries over: an episode after others equals the same episode
    first."""
    settings = CollectSettings(ENV_ID, episodes=3, seed=0)
    shared = collect_mod.Worker(settings)
    after = [shared.run(i) for i in range(3)][2]
    first = collect_mod.Worker(settings).run(2)
    np.testing.assert_array_equal(after.actions, first.actions)
    np.testing.assert_array_equal(after.observations["observation"],
                                  first.observations["observation"])


# ---------------------------------------------------------------------------- failures
def test_keyboard_interrupt_leaves_nothing(datasets_root: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    real_run = collect_mod.Worker.run

    def run(self, index: int):
        if index == 1:
            raise KeyboardInterrupt
        return real_run(self, index)

    monkeypatch.setattr(collect_mod.Worker, "run", run)
    with pytest.raises(KeyboardInterrupt):
        collect(CollectSettings(ENV_ID, episodes=3, seed=0), "test/int-v0", workers=1,
                progress=False)
    assert leftovers(datasets_root) == []
    assert "test/int-v0" not in minari.list_local_datasets()


@pytest.mark.parametrize("factory", ["raising_policy", "dying_policy"])
def test_crashing_worker_leaves_nothing(datasets_root: Path, factory: str) -> None:
    settings = CollectSettings(ENV_ID, episodes=4, seed=0,
                               policy_factory=f"test_agents_collect:{factory}")
    with pytest.raises(CollectError, match="boom" if factory == "raising_policy" else "died"):
        collect(settings, "crash-v0", workers=2, progress=False)
    assert leftovers(datasets_root) == []


def test_failed_write_keeps_the_old_dataset(datasets_root: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    settings = CollectSettings(ENV_ID, episodes=1, seed=3)
    collect(settings, "keep-v0", workers=1, progress=False)
    before = episodes_of("keep-v0")
    files = leftovers(datasets_root)

    def interrupted(staged: Path, final: Path, overwrite: bool) -> None:
        assert (staged / "data" / "main_data.hdf5").exists()  # the new one was complete
        raise KeyboardInterrupt

    monkeypatch.setattr(collect_mod, "move_into_place", interrupted)
    with pytest.raises(KeyboardInterrupt):
        collect(CollectSettings(ENV_ID, episodes=1, seed=4), "keep-v0", workers=1,
                progress=False, overwrite=True)
    assert leftovers(datasets_root) == files  # no staging directory left, the old data untouched
    assert_same_episodes(episodes_of("keep-v0"), before)


def test_existing_dataset_is_refused_before_collecting(datasets_root: Path, capsys,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    argv = ["--env", ENV_ID, "--episodes", "1", "--seed", "3", "--out", "dup-v0",
            "--workers", "1", "--quiet"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "wrote Minari dataset dup-v0" in out and "episodes/s" in out

    def no_worker(*args, **kwargs):
        raise AssertionError("a worker was built for a refused dataset")

    monkeypatch.setattr(collect_mod, "Worker", no_worker)
    with pytest.raises(DatasetExistsError, match="--overwrite"):
        collect(CollectSettings(ENV_ID, episodes=1), "dup-v0", workers=1, progress=False)
    assert main(argv) == 2
    assert "already exists" in capsys.readouterr().err
    monkeypatch.undo()
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(datasets_root))
    assert main([*argv[:5], "5", *argv[6:], "--overwrite"]) == 0
    dataset = minari.load_dataset("dup-v0")
    assert [m["seed"] for m in dataset.storage.get_episode_metadata([0])] == [5]
    assert not [p for p in datasets_root.iterdir() if p.name.startswith(".")]


def test_malformed_dataset_id(datasets_root: Path, capsys) -> None:
    with pytest.raises(ValueError, match="Malformed dataset ID"):
        collect(CollectSettings(ENV_ID, episodes=1), "no_version", workers=1, progress=False)
    assert main(["--env", ENV_ID, "--episodes", "1", "--out", "bad id", "--quiet"]) == 2
    assert "Malformed" in capsys.readouterr().err


def test_bad_expert_settings_are_refused_before_collecting(datasets_root: Path, capsys) -> None:
    assert main(["--env", ENV_ID, "--episodes", "1", "--out", "bad-v0", "--quiet",
                 "--planner", '{"sections": 0}']) == 2
    assert "sections must be a whole number in [1, 12]" in capsys.readouterr().err
    with pytest.raises(TypeError, match="bogus"):
        collect(CollectSettings(ENV_ID, episodes=1, expert={"bogus": 1}), "bad-v0",
                workers=2, progress=False)
    assert leftovers(datasets_root) == []


def test_collect_settings_validate() -> None:
    with pytest.raises(ValueError, match="episodes"):
        CollectSettings(ENV_ID, episodes=0)
    assert list(CollectSettings(ENV_ID, episodes=3, seed=7).seeds()) == [7, 8, 9]


def test_info_stacking_keeps_numbers_and_drops_the_rest() -> None:
    infos = [{"a": 1.0, "b": True, "c": np.zeros(2), "s": "text", "action": np.zeros(2)},
             {"a": 2.0, "b": False, "c": np.ones(2), "s": "more", "late": 1}]
    out = collect_mod._stack_infos(infos)
    assert set(out) == {"a", "b", "c"}
    assert out["b"].dtype == bool and out["c"].shape == (2, 2)


# ---------------------------------------------------------------------------- highway-env, Ray
@pytest.mark.slow
def test_highway_env_dataset_is_reproducible(datasets_root: Path) -> None:
    pytest.importorskip("highway_env")
    settings = CollectSettings("parking-v0", episodes=1, seed=1000)
    collect(settings, "hw-a-v0", workers=1, progress=False)
    collect(settings, "hw-b-v0", workers=1, progress=False)
    a, b = episodes_of("hw-a-v0"), episodes_of("hw-b-v0")
    assert_same_episodes(a, b)
    assert "action" not in a[0].infos  # highway-env samples it unseeded at reset
    assert bool(a[0].infos["is_success"][-1]) and not a[0].infos["crashed"].any()


def test_ray_local_gives_the_same_dataset(datasets_root: Path) -> None:
    """About 13 s on an idle 2-core machine (Ray's start-up is most of it)."""
    pytest.importorskip("ray")
    settings = CollectSettings(ENV_ID, episodes=3, seed=10)
    collect(settings, "here-v0", workers=1, progress=False)
    report = collect(settings, "ray-v0", workers=2, ray_address="local", progress=False)
    assert report["backend"] == "ray (local)"
    assert_same_episodes(episodes_of("here-v0"), episodes_of("ray-v0"))
