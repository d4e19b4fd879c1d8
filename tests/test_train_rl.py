"""Tests of the RL baseline trainer (agents.train_rl) and the policy loader (agents.bc_policy).

Short smoke runs only: they check the pipeline, not how well the agent learns. torch,
stable-baselines3 and sb3-contrib come with the ``rl`` extra, which ``dev`` includes.
"""

from __future__ import annotations

import csv
import json

import gymnasium as gym
import numpy as np
import pytest

import park_env  # noqa: F401  (registers the ids)
from agents.common.envs import make_env
from agents.learning.train_rl import (
    EVAL_COLUMNS,
    HyperParams,
    RunSettings,
    episode_length,
    main,
    resolve_learning_starts,
    train,
)
from agents.policies.contract import ParkingPolicy, PolicyInfo
from agents.policies.sb3 import PolicyLoadError, load_policy, load_sb3_model

ENV = "ParkEnv/PaperReverse-v0"
SHORT = '{"max_episode_steps": 40}'  # 40-step episodes keep the smoke runs short
TINY = ["--net", "16,16", "--batch", "32", "--no-progress", "--log-level", "WARNING"]


def _rows(path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def test_smoke_run_writes_model_eval_and_run_json(tmp_path, capsys) -> None:
    out = tmp_path / "sac"
    argv = ["--algo", "sac", "--env", ENV, "--config", SHORT, "--steps", "300", "--seed", "1",
            "--out", str(out), "--eval-freq", "150", "--eval-episodes", "2",
            "--checkpoint-freq", "150", *TINY]
    assert main(argv) == 0
    assert "finished: 300 steps" in capsys.readouterr().out
    assert (out / "model.zip").is_file() and (out / "eval.png").stat().st_size > 0
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == [
        "model_150_steps.zip", "model_300_steps.zip"]
    assert any((out / "tb").rglob("events.out.tfevents.*"))

    rows = _rows(out / "eval.csv")
    assert tuple(rows[0]) == EVAL_COLUMNS
    assert [int(r["env_steps"]) for r in rows] == [0, 150, 300]
    for r in rows:
        assert r["episodes"] == "2"
        assert 0.0 <= float(r["success_rate"]) <= 1.0
        assert 1 <= float(r["mean_episode_steps"]) <= 40

    run = json.loads((out / "run.json").read_text())
    assert run["status"] == "finished" and run["steps_done"] == 300
    assert run["command"].startswith("python -m agents.train_rl --algo sac")
    assert run["seed"] == 1 and run["steps"] == 300 and run["env"] == ENV
    assert run["config"] == {"max_episode_steps": 40}
    assert run["episode_length"] == 40
    assert run["hyperparameters"]["learning_starts"] == 41
    assert run["hyperparameters"]["net_arch"] == [16, 16]
    assert run["wall_time_s"] > 0 and run["steps_per_s"] > 0
    assert run["versions"]["stable-baselines3"] and run["versions"]["torch"]
    assert run["final_eval"]["env_steps"] == 300

    env = gym.make(ENV)
    policy = load_policy(out, env)  # the directory resolves to model.zip
    assert policy.algo == "sac"
    obs, _ = env.reset(seed=0)
    action, state = policy.predict(obs, deterministic=True)
    assert action.shape == (2,) and state is None
    assert np.all(np.abs(action) <= 1.0)
    assert np.array_equal(policy(obs), action)  # agents.evaluate calls policy(obs)

    from stable_baselines3 import SAC

    model = SAC.load(out / "model.zip", env=make_env(ENV, {"max_episode_steps": 40}))
    assert model.num_timesteps == 300


def test_training_evaluations_are_agents_evaluate_numbers(tmp_path) -> None:
    """The one evaluation path: agents.evaluate gives the saved model the numbers of the
    final evaluation (with --eval-freq 0 it runs after the last gradient step)."""
    from agents.evaluation.evaluate import evaluate

    config = {"max_episode_steps": 20}
    run = RunSettings(algo="sac", env_id=ENV, out=tmp_path, steps=30, seed=2, config=config,
                      eval_freq=0, eval_episodes=2, eval_seed=50, checkpoint_freq=0,
                      progress=False, tensorboard=False)
    result = train(run, HyperParams(net_arch=(8,), batch_size=4))
    final = json.loads(result.run_json.read_text())["final_eval"]
    report = evaluate(ENV, 2, seed=50, config=config, policy=str(tmp_path),
                      stop_at_success=True, progress=False)
    for key in EVAL_COLUMNS[2:]:
        assert report[key] == final[key], key
    assert _rows(result.eval_csv)[-1]["mean_return"] == str(final["mean_return"])


def test_same_seed_gives_the_same_training(tmp_path) -> None:
    hyper = HyperParams(net_arch=(16, 16), batch_size=16)
    results = []
    for name in ("a", "b"):
        run = RunSettings(algo="tqc", env_id=ENV, out=tmp_path / name, steps=80, seed=7,
                          config={"max_episode_steps": 30}, eval_freq=0, eval_episodes=1,
                          checkpoint_freq=0, progress=False, tensorboard=False, threads=1)
        results.append(train(run, hyper))
    evals = [[{k: v for k, v in r.items() if k != "wall_time_s"} for r in _rows(res.eval_csv)]
             for res in results]
    assert evals[0] == evals[1]
    a, b = (load_sb3_model(res.model_path) for res in results)
    assert type(a).__name__ == "TQC"
    for (ka, va), (kb, vb) in zip(a.policy.state_dict().items(),
                                  b.policy.state_dict().items(), strict=True):
        assert ka == kb and bool((va == vb).all()), ka


def test_highway_parking_smoke_run(tmp_path) -> None:
    out = tmp_path / "hw"
    # duration 8 s at 5 Hz: 40-step episodes
    argv = ["--algo", "sac", "--env", "parking-v0", "--config", '{"duration": 8}',
            "--steps", "60", "--out", str(out), "--eval-freq", "0", "--eval-episodes", "1",
            "--checkpoint-freq", "0", "--no-tensorboard", *TINY]
    assert main(argv) == 0
    run = json.loads((out / "run.json").read_text())
    assert run["episode_length"] == 40 and run["hyperparameters"]["learning_starts"] == 41
    import highway_env  # noqa: F401

    policy = load_policy(out / "model.zip", gym.make("parking-v0"))
    obs, _ = gym.make("parking-v0").reset(seed=0)
    assert policy(obs).shape == (2,)


def test_lidar_observation_trains_with_her_and_travels_to_evaluation(tmp_path) -> None:
    from agents.common.observations import RANGES_KEY, Observation, policy_observation

    out = tmp_path / "lidar"
    argv = ["--algo", "sac", "--env", "parking-v0", "--config", '{"duration": 8}',
            "--observation", "lidar", "--steps", "60", "--out", str(out), "--eval-freq", "0",
            "--eval-episodes", "1", "--checkpoint-freq", "0", "--no-tensorboard", *TINY]
    assert main(argv) == 0
    assert policy_observation(out / "model.zip") == Observation("lidar")
    env = Observation("lidar").make_env("parking-v0")
    try:
        obs, _ = env.reset(seed=0)
        assert obs[RANGES_KEY].shape == (32,)
        assert load_policy(out / "model.zip", env)(obs).shape == (2,)
    finally:
        env.close()


def test_episode_length_and_learning_starts() -> None:
    assert episode_length(make_env("parking-v0")) == 500  # 100 s at 5 Hz
    assert episode_length(make_env(ENV)) == 300
    short = make_env(ENV, {"max_episode_steps": 40})
    assert episode_length(short) == 40
    assert resolve_learning_starts(HyperParams(), short, ENV) == (41, 40)
    assert resolve_learning_starts(HyperParams(learning_starts=100), short, ENV) == (100, 40)
    with pytest.raises(ValueError, match="must exceed the episode length 40"):
        resolve_learning_starts(HyperParams(learning_starts=40), short, ENV)


def test_rl_zoo_defaults() -> None:
    d = HyperParams()
    assert d.net_arch == (512, 512, 512) and d.batch_size == 1024
    assert (d.gamma, d.tau, d.learning_rate, d.n_sampled_goal) == (0.95, 0.05, 1e-3, 4)
    assert d.goal_selection_strategy == "future" and d.buffer_size == 1_000_000


def test_unknown_env_id_is_named(tmp_path, capsys) -> None:
    argv = ["--algo", "sac", "--env", "NoSuchParking-v9", "--steps", "10", "--out",
            str(tmp_path / "x"), *TINY]
    assert main(argv) == 2
    assert "NoSuchParking-v9" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_existing_run_is_not_overwritten(tmp_path) -> None:
    (tmp_path / "run.json").write_text("{}")
    run = RunSettings(algo="sac", env_id=ENV, out=tmp_path, steps=10, progress=False)
    with pytest.raises(FileExistsError, match="--overwrite"):
        train(run)


def test_bad_settings_are_rejected() -> None:
    with pytest.raises(ValueError, match="unknown algo"):
        RunSettings(algo="ppo", env_id=ENV, out="x", steps=10)
    with pytest.raises(ValueError, match="net_arch"):
        HyperParams(net_arch=())
    with pytest.raises(ValueError, match="eval_freq must be an int >= 0, got -1"):
        RunSettings(algo="sac", env_id=ENV, out="x", steps=10, eval_freq=-1)
    with pytest.raises(ValueError, match="threads must be None or an int >= 1, got 0"):
        RunSettings(algo="sac", env_id=ENV, out="x", steps=10, threads=0)
    with pytest.raises(ValueError, match="gamma must be a finite number in"):
        HyperParams(gamma=1.5)
    with pytest.raises(ValueError, match="learning_starts must be None or an int >= 0"):
        HyperParams(learning_starts=-1)
    with pytest.raises(SystemExit):
        main(["--algo", "sac", "--env", ENV, "--steps", "10", "--out", "x", "--net", "a,b"])


def test_load_policy_errors_name_the_file(tmp_path) -> None:
    missing = tmp_path / "nothing_here.zip"
    with pytest.raises(FileNotFoundError, match="nothing_here.zip"):
        load_policy(missing)
    with pytest.raises(FileNotFoundError, match="model.zip, policy.zip"):
        load_policy(tmp_path)
    junk = tmp_path / "junk.zip"
    junk.write_text("not a zip")
    with pytest.raises(PolicyLoadError, match="junk.zip"):
        load_policy(junk)


def test_policy_for_another_env_is_refused(tmp_path) -> None:
    run = RunSettings(algo="sac", env_id=ENV, out=tmp_path, steps=5, eval_freq=0,
                      eval_episodes=1, config={"max_episode_steps": 5}, checkpoint_freq=0,
                      progress=False, tensorboard=False)
    train(run, HyperParams(net_arch=(8,), batch_size=4))
    with_ranges = gym.make(ENV, range_sensor_beams=8)
    with pytest.raises(PolicyLoadError, match="ranges"):
        load_policy(tmp_path / "model.zip", with_ranges)


def test_loaded_policy_runs_in_agents_evaluate(tmp_path) -> None:
    from agents.evaluation.rollout import run_episode

    run = RunSettings(algo="sac", env_id=ENV, out=tmp_path, steps=5, eval_freq=0,
                      eval_episodes=1, config={"max_episode_steps": 5}, checkpoint_freq=0,
                      progress=False, tensorboard=False)
    train(run, HyperParams(net_arch=(8,), batch_size=4))
    env = make_env(ENV, {"max_episode_steps": 12})
    policy = load_policy(tmp_path, env)
    result = run_episode(env, policy, seed=3)
    assert 1 <= result.steps <= 12 and result.seed == 3
    assert isinstance(policy, ParkingPolicy) and not policy.done
    # a learned policy plans nothing: its compute time is the rollout's measured policy time
    assert policy.info == PolicyInfo() and result.planning_time_s == 0.0
    assert result.policy_time_s > 0 and result.planner_calls == 0


def test_evaluate_threads_sets_torch_threads_of_a_learned_policy(tmp_path, capsys) -> None:
    import torch

    from agents.evaluation import evaluate

    run = RunSettings(algo="sac", env_id=ENV, out=tmp_path, steps=5, eval_freq=0,
                      eval_episodes=1, config={"max_episode_steps": 5}, checkpoint_freq=0,
                      progress=False, tensorboard=False)
    train(run, HyperParams(net_arch=(8,), batch_size=4))
    before = torch.get_num_threads()
    try:
        assert evaluate.main(["--policy", str(tmp_path), "--env", ENV, "--config",
                              '{"max_episode_steps": 5}', "--episodes", "1", "--threads", "1",
                              "--quiet"]) == 0
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)
    with pytest.raises(SystemExit):
        evaluate.main(["--policy", str(tmp_path), "--env", ENV, "--threads", "0", "--quiet"])
    assert "--threads must be >= 1" in capsys.readouterr().err
