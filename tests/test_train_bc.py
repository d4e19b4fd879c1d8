"""Tests of behaviour cloning (agents.train_bc) on a tiny Minari dataset made here.

torch and stable-baselines3 come with the ``rl`` extra, Minari with ``data``; ``dev``
includes both.
"""

from __future__ import annotations

import csv
import json
import os
import warnings
from typing import Any

import gymnasium as gym
import minari
import numpy as np
import pytest

import park_env  # noqa: F401  (registers the ids)
from agents.learning.train_bc import (
    BCSettings,
    DatasetEnvMismatchError,
    DatasetNotFoundError,
    main,
    split_episodes,
    train_bc,
)
from agents.policies.sb3 import load_policy, load_sb3_model

ENV = "ParkEnv/PaperReverse-v0"
DATASET = "test/paper-reverse/scripted-v0"
STEPS = 30  # time limit per episode (the scripted car may also succeed earlier)


def scripted_action(obs: dict[str, np.ndarray]) -> np.ndarray:
    """A smooth function of the observation: something an MLP can fit quickly."""
    error = obs["desired_goal"] - obs["observation"]
    return np.tanh(np.array([20.0 * error[0] + 3.0 * error[1], 5.0 * error[5] - error[4]],
                            dtype=np.float32))


def record_episode(env: gym.Env, seed: int) -> Any:
    """One scripted episode as a Minari ``EpisodeBuffer`` (observations: T + 1 per key)."""
    from minari.data_collector import EpisodeBuffer

    obs, _ = env.reset(seed=seed)
    observations = {k: [v] for k, v in obs.items()}
    actions, rewards, terminations, truncations = [], [], [], []
    done = False
    while not done:
        action = scripted_action(obs)
        obs, reward, terminated, truncated, _ = env.step(action)
        for k, v in obs.items():
            observations[k].append(v)
        actions.append(action)
        rewards.append(float(reward))
        terminations.append(terminated)
        truncations.append(truncated)
        done = terminated or truncated
    return EpisodeBuffer(id=seed, seed=seed,
                         observations={k: np.array(v) for k, v in observations.items()},
                         actions=np.array(actions), rewards=rewards,
                         terminations=terminations, truncations=truncations)


@pytest.fixture(scope="module")
def datasets_path(tmp_path_factory):
    """MINARI_DATASETS_PATH with a 3-episode dataset recorded on ParkEnv/PaperReverse-v0.

    Built from episode buffers (as agents.collect does), so it needs Minari's storage
    only, not ``minari[create]``'s JAX (which ``DataCollector`` needs).
    """
    path = tmp_path_factory.mktemp("minari")
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(path)
    try:
        env = gym.make(ENV, max_episode_steps=STEPS)
        buffers = [record_episode(env, seed) for seed in range(3)]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # Minari's advice on descriptions and eval envs
            minari.create_dataset_from_buffers(DATASET, buffers, env=env,
                                               algorithm_name="scripted")
        env.close()
        yield path
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def _lengths() -> list[int]:
    return [len(e) for e in minari.load_dataset(DATASET).iterate_episodes()]


def _settings(out, **kw) -> BCSettings:
    base = dict(dataset_id=DATASET, out=out, epochs=15, net_arch=(32, 32), batch_size=16,
                progress=False)
    return BCSettings(**{**base, **kw})


def test_bc_loss_decreases_and_policy_reloads(datasets_path, tmp_path) -> None:
    result = train_bc(_settings(tmp_path, env_id=ENV))
    with result.loss_csv.open() as f:
        rows = list(csv.DictReader(f))
    assert [int(r["epoch"]) for r in rows] == list(range(1, 16))
    losses = [float(r["train_loss"]) for r in rows]
    assert losses[-1] < 0.5 * losses[0]
    assert result.transitions == sum(_lengths()) and result.train_episodes == 3

    run = json.loads(result.run_json.read_text())
    assert run["status"] == "finished" and run["dataset"] == DATASET
    assert run["dataset_env"] == ENV and run["transitions"] == result.transitions
    assert run["wall_time_s"] > 0 and run["versions"]["torch"]

    env = gym.make(ENV)
    policy = load_policy(tmp_path, env)  # the directory resolves to policy.zip
    obs, _ = env.reset(seed=0)
    action, _ = policy.predict(obs, deterministic=True)
    assert action.shape == (2,) and np.all(np.abs(action) <= 1.0)
    # it imitates: closer to the scripted action than a zero action is, on average
    errors, baseline = [], []
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        for _ in range(10):
            target = scripted_action(obs)
            errors.append(np.mean((policy(obs) - target) ** 2))
            baseline.append(np.mean(target ** 2))
            obs, *_ = env.step(target)
    assert np.mean(errors) < 0.5 * np.mean(baseline)

    from stable_baselines3 import SAC

    assert isinstance(SAC.load(result.policy_path), SAC)  # SB3's own loader


def test_first_n_episodes(datasets_path, tmp_path) -> None:
    result = train_bc(_settings(tmp_path, episodes=2, epochs=2))
    assert result.train_episodes == 2 and result.transitions == sum(_lengths()[:2])
    with pytest.raises(ValueError, match="holds 3 episodes"):
        train_bc(_settings(tmp_path / "b", episodes=4, epochs=1))


def test_validation_split() -> None:
    train, val = split_episodes(100, None, 0.1)
    assert (len(train), list(val[:1])) == (90, [90])
    train, val = split_episodes(100, 50, 0.1)
    assert len(train) == 50 and list(val) == list(range(90, 100))
    train, val = split_episodes(100, 95, 0.1)  # validation shrinks, never overlaps
    assert len(train) == 95 and list(val) == list(range(95, 100))
    train, val = split_episodes(3, None, 0.1)
    assert len(train) == 3 and len(val) == 0


@pytest.mark.parametrize("field, value, message", [
    ("net_arch", (), "net_arch must be positive layer widths"),
    ("episodes", 0, "episodes must be None or an int >= 1, got 0"),
    ("threads", 0, "threads must be None or an int >= 1, got 0"),
    ("learning_rate", float("nan"), "learning_rate must be a finite positive number"),
    ("weight_decay", -1.0, "weight_decay must be a finite number >= 0"),
    ("val_fraction", 1.0, r"val_fraction must be in \[0, 1\)"),
])
def test_bad_settings_name_the_field(tmp_path, field, value, message) -> None:
    with pytest.raises(ValueError, match=message):
        _settings(tmp_path, **{field: value})


def test_missing_dataset_is_named(datasets_path, tmp_path, capsys) -> None:
    with pytest.raises(DatasetNotFoundError, match="test/no-such-dataset-v0"):
        train_bc(_settings(tmp_path, dataset_id="test/no-such-dataset-v0"))
    assert main(["--dataset", "test/no-such-dataset-v0", "--out", str(tmp_path / "x"),
                 "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "test/no-such-dataset-v0" in err and str(datasets_path) in err


def test_dataset_for_another_env_is_refused(datasets_path, tmp_path) -> None:
    with pytest.raises(DatasetEnvMismatchError,
                       match=f"recorded on env '{ENV}', not 'ParkEnv/Bay-v0'"):
        train_bc(_settings(tmp_path, env_id="ParkEnv/Bay-v0"))
    with pytest.raises(DatasetEnvMismatchError, match="not 'parking-v0'"):
        train_bc(_settings(tmp_path, env_id="parking-v0"))
    with pytest.raises(DatasetEnvMismatchError, match="ranges"):
        train_bc(_settings(tmp_path, env_id=ENV, config={"range_sensor_beams": 4}))
    assert not (tmp_path / "run.json").exists()


def test_bc_policy_fine_tunes_with_her(datasets_path, tmp_path) -> None:
    from stable_baselines3 import SAC, HerReplayBuffer

    from agents.common.envs import make_env
    from agents.learning.train_rl import HyperParams, RunSettings, train

    bc = train_bc(_settings(tmp_path / "bc", epochs=2))
    env = make_env(ENV, {"max_episode_steps": 20})
    model = SAC.load(bc.policy_path, env=env, replay_buffer_class=HerReplayBuffer,
                     buffer_size=100, learning_starts=21)
    model.learn(30)
    assert model.num_timesteps == 30

    run = RunSettings(algo="sac", env_id=ENV, out=tmp_path / "rl", steps=5,
                      config={"max_episode_steps": 5}, eval_freq=0, eval_episodes=1,
                      checkpoint_freq=0, init=bc.policy_path, progress=False,
                      tensorboard=False)
    result = train(run, HyperParams(net_arch=(32, 32), batch_size=4))
    started = load_sb3_model(bc.policy_path).actor.state_dict()
    assert json.loads(result.run_json.read_text())["init"] == str(bc.policy_path)
    # 5 steps < learning_starts: no update, so the actor is still the BC actor
    for key, value in load_sb3_model(result.model_path).actor.state_dict().items():
        assert bool((value == started[key]).all()), key


def test_observations_are_standardised_inside_the_saved_policy(datasets_path, tmp_path) -> None:
    from stable_baselines3.common.torch_layers import CombinedExtractor

    from agents.learning.train_bc import load_minari_dataset, load_transitions
    from agents.policies.standardise import StandardisedExtractor

    result = train_bc(_settings(tmp_path / "std", epochs=1))
    extractor = load_sb3_model(result.policy_path).actor.features_extractor
    assert isinstance(extractor, StandardisedExtractor)
    obs, _ = load_transitions(load_minari_dataset(DATASET), np.arange(3))
    np.testing.assert_allclose(extractor.mean_observation.numpy(), obs["observation"].mean(0),
                               rtol=1e-5, atol=1e-6)
    x = obs["observation"]
    scaled = (x - extractor.mean_observation.numpy()) / extractor.std_observation.numpy()
    varying = x.std(0) > 1e-5  # the car moves: positions and speeds vary
    assert varying.sum() >= 2
    np.testing.assert_allclose(scaled.std(0)[varying], 1.0, rtol=1e-3)

    raw = train_bc(_settings(tmp_path / "raw", epochs=1, standardise=False))
    extractor = load_sb3_model(raw.policy_path).actor.features_extractor
    assert type(extractor) is CombinedExtractor


def test_run_json_records_the_epochs_trained(datasets_path, tmp_path) -> None:
    """With gradient_steps the epochs trained follow from the data, and run.json says so
    (it used to repeat the epochs setting)."""
    result = train_bc(_settings(tmp_path, epochs=50, gradient_steps=3, batch_size=1024))
    run = json.loads(result.run_json.read_text())
    with result.loss_csv.open() as f:
        trained = len(list(csv.DictReader(f)))
    assert run["epochs"] == trained == 3
