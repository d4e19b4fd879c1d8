"""Tests of the noisy world (agents.common.perturbations and park_env's model mismatch)."""

from __future__ import annotations

import argparse
import json
import math

import gymnasium as gym
import numpy as np
import pytest

import park_env  # noqa: F401  (registers the ids)
from agents.common.perturbations import (
    ActionNoise,
    ActuatorLag,
    ObservationDelay,
    ObservationNoise,
    PerturbationError,
    Perturbations,
    add_perturbation_flags,
    make_perturbed_env,
    perturbations_from_args,
    perturbed_config,
)

BAY = "ParkEnv/Bay-v0"


class _Recorder(gym.Wrapper):
    """Records the actions that reach the inner env."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.actions: list[np.ndarray] = []

    def step(self, action):
        self.actions.append(np.asarray(action, dtype=float).copy())
        return self.env.step(action)


def _applied_actions(sigma: float, seed: int, steps: int = 5,
                     action=(0.2, -0.3)) -> np.ndarray:
    recorder = _Recorder(gym.make(BAY))
    env = ActionNoise(recorder, sigma)
    env.reset(seed=seed)
    for _ in range(steps):
        env.step(np.array(action, dtype=np.float32))
    return np.array(recorder.actions)


def test_action_noise_has_sigma_is_clipped_and_is_seeded() -> None:
    a = _applied_actions(0.1, seed=3)
    assert np.array_equal(a, _applied_actions(0.1, seed=3))  # same seed, same noise
    assert not np.allclose(a, _applied_actions(0.1, seed=4))  # another seed, other noise
    assert not np.allclose(a, [0.2, -0.3])
    env = ActionNoise(gym.make(BAY), 0.1)
    env.reset(seed=0)
    big = np.array([env.action(np.array([0.2, -0.3])) for _ in range(2000)])
    assert np.std(big - [0.2, -0.3], axis=0) == pytest.approx([0.1, 0.1], rel=0.1)
    assert np.mean(big - [0.2, -0.3], axis=0) == pytest.approx([0.0, 0.0], abs=0.01)
    env = ActionNoise(gym.make(BAY), 1.0)
    env.reset(seed=0)
    clipped = np.array([env.action(np.array([1.0, -1.0])) for _ in range(100)])
    assert clipped.min() >= -1.0 and clipped.max() <= 1.0
    assert np.array_equal(_applied_actions(0.0, seed=3), np.tile([0.2, -0.3], (5, 1))
                          .astype(np.float32))


def test_observation_noise_changes_the_measured_state_only_and_is_seeded() -> None:
    def first_obs(seed: int, sigma: float = 0.01) -> dict:
        env = ObservationNoise(gym.make(BAY), sigma)
        obs, _ = env.reset(seed=seed)
        return obs

    clean, _ = gym.make(BAY).reset(seed=2)
    noisy = first_obs(2)
    assert not np.allclose(noisy["observation"], clean["observation"])
    assert np.array_equal(noisy["observation"], noisy["achieved_goal"])  # one measurement
    assert np.array_equal(noisy["desired_goal"], clean["desired_goal"])
    assert np.array_equal(first_obs(2)["observation"], noisy["observation"])
    assert not np.allclose(first_obs(5)["observation"], noisy["observation"])
    assert np.max(np.abs(noisy["observation"] - clean["observation"])) < 0.06  # 6 σ


@pytest.mark.parametrize("wrapper", [ActionNoise, ObservationNoise])
@pytest.mark.parametrize("sigma", [-0.1, math.nan, math.inf])
def test_noise_wrappers_refuse_a_bad_sigma(wrapper, sigma: float) -> None:
    with pytest.raises(PerturbationError, match="σ must be a finite number >= 0"):
        wrapper(gym.make(BAY), sigma)


def test_observation_delay_hands_over_the_observation_of_k_steps_ago() -> None:
    plain, delayed = gym.make(BAY), ObservationDelay(gym.make(BAY), 2)
    seen, truth = [delayed.reset(seed=1)[0]], [plain.reset(seed=1)[0]]
    action = np.array([1.0, 0.5], dtype=np.float32)
    for _ in range(4):
        obs, *_ , info = delayed.step(action)
        seen.append(obs)
        truth.append(plain.step(action)[0])
    for k in range(2, 5):
        assert np.array_equal(seen[k]["observation"], truth[k - 2]["observation"])
    assert np.array_equal(seen[1]["observation"], truth[0]["observation"])  # reset's
    assert info["speed"] == pytest.approx(plain.unwrapped.speed)  # info is not delayed


def _drive(config: dict, steps: int = 10, action=(0.5, 0.5)) -> tuple[np.ndarray, float, float]:
    env = gym.make(BAY, **config)
    env.reset(seed=0)
    for _ in range(steps):
        env.step(np.array(action, dtype=np.float32))
    u = env.unwrapped
    return u.pose, u.speed, u.steer


def test_park_env_model_mismatch_changes_the_car_and_is_off_by_default() -> None:
    pose, speed, steer = _drive({})
    assert np.array_equal(_drive({"steer_bias_rad": 0.0, "dynamics_wheelbase_scale": 1.0})[0],
                          pose)  # the defaults are the nominal car, bit for bit
    # a bias to the left turns the car more to the left
    assert _drive({"steer_bias_rad": 0.1})[0][2] > pose[2] + 0.03
    # a longer wheelbase turns it less; the speed is the same
    longer = _drive({"dynamics_wheelbase_scale": 1.2})
    assert abs(longer[0][2] - _drive({}, 0)[0][2]) < abs(pose[2] - _drive({}, 0)[0][2])
    assert longer[1] == pytest.approx(speed)
    # a speed lag makes the car slower to gain speed
    assert 0.0 < _drive({"speed_lag_s": 0.5})[1] < speed
    # a steering lag: the actuator is still short of the command after one step
    assert 0.0 < _drive({"steer_lag_s": 0.5}, steps=1)[2] < _drive({}, steps=1)[2]


def test_speed_lag_approaches_the_command_as_a_first_order_lag() -> None:
    tau = 0.4
    env = gym.make(BAY, speed_lag_s=tau)
    env.reset(seed=0)
    u = env.unwrapped
    a_max = u.vehicle.max_acceleration
    env.step(np.array([1.0, 0.0], dtype=np.float32))
    t = u.config.policy_dt
    expected = a_max * (t - tau * (1.0 - math.exp(-t / tau)))  # integral of the lag
    assert u.speed == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("field, value", [("steer_bias_rad", 0.5), ("steer_lag_s", -1.0),
                                          ("dynamics_wheelbase_scale", 0.0),
                                          ("speed_lag_s", math.nan)])
def test_park_env_refuses_mismatch_out_of_range(field, value) -> None:
    with pytest.raises(ValueError, match=field):
        gym.make(BAY, **{field: value})


def test_perturbations_reach_park_env_config_and_refuse_conflicts() -> None:
    p = Perturbations(steer_bias_rad=0.02, steer_lag_s=0.2, wheelbase_error=0.05,
                      speed_lag_s=0.3)
    config = perturbed_config(BAY, {"policy_dt": 0.2}, p)
    assert config == {"policy_dt": 0.2, "steer_bias_rad": 0.02, "steer_lag_s": 0.2,
                      "dynamics_wheelbase_scale": 1.05, "speed_lag_s": 0.3}
    env = make_perturbed_env(BAY, {}, p)
    assert env.unwrapped.config.dynamics_wheelbase_scale == 1.05
    with pytest.raises(PerturbationError, match="steer_lag_s"):
        perturbed_config(BAY, {"steer_lag_s": 0.1}, p)


def test_highway_env_gets_actuator_wrappers_and_refuses_a_wheelbase_error() -> None:
    with pytest.raises(PerturbationError, match="wheelbase-error.*not supported"):
        make_perturbed_env("parking-v0", {}, Perturbations(wheelbase_error=0.05))
    env = make_perturbed_env("parking-v0", {}, Perturbations(steer_bias_rad=0.05,
                                                             speed_lag_s=0.3, action_noise=0.1))
    assert isinstance(env, ActionNoise) and isinstance(env.env, ActuatorLag)
    lag = env.env
    assert lag.steering_bias == pytest.approx(0.05 / math.radians(45.0))
    assert lag.dt == pytest.approx(0.2)
    env.close()


def test_actuator_lag_holds_the_mean_of_the_first_order_response() -> None:
    env = ActuatorLag(gym.make(BAY), dt=0.2, acceleration_lag_s=0.2, steering_lag_s=0.0,
                      steering_bias=0.1)
    env.reset(seed=0)
    held = env.action(np.array([1.0, 0.5]))
    assert held[0] == pytest.approx(1.0 - (1.0 - math.exp(-1.0)), rel=1e-6)  # mean of 1-e^-t
    assert held[1] == pytest.approx(0.6)
    second = env.action(np.array([1.0, 0.5]))
    assert held[0] < second[0] < 1.0
    env.reset(seed=0)
    assert env.action(np.array([1.0, 0.5]))[0] == pytest.approx(held[0])  # state reset


def test_perturbations_validate_and_round_trip() -> None:
    p = Perturbations(action_noise=0.1, obs_delay=1)
    assert p.active and not Perturbations().active
    assert Perturbations.from_dict(p.to_dict()) == p
    with pytest.raises(PerturbationError, match="unknown perturbation"):
        Perturbations.from_dict({"noise": 0.1})
    with pytest.raises(ValueError, match="action_noise"):
        Perturbations(action_noise=-0.1)
    with pytest.raises(ValueError, match="obs_delay"):
        Perturbations(obs_delay=1.5)  # type: ignore[arg-type]


def test_cli_flags_give_the_perturbations() -> None:
    parser = argparse.ArgumentParser()
    add_perturbation_flags(parser)
    args = parser.parse_args(["--action-noise", "0.1", "--obs-noise", "0.02", "--obs-delay",
                              "1", "--steer-bias", "0.02", "--steer-lag", "0.2",
                              "--wheelbase-error", "0.05", "--speed-lag", "0.3"])
    assert perturbations_from_args(args) == Perturbations(0.1, 0.02, 1, 0.02, 0.2, 0.05, 0.3)
    assert perturbations_from_args(parser.parse_args([])) == Perturbations()


def test_evaluate_records_the_perturbations_in_its_report(tmp_path, capsys) -> None:
    from agents.evaluation.evaluate import main

    out = tmp_path / "report.json"
    assert main(["--env", "ParkEnv/PaperReverse-v0", "--episodes", "1", "--seed", "3",
                 "--action-noise", "0.05", "--steer-lag", "0.1", "--obs-delay", "1",
                 "--json", str(out), "--quiet"]) == 0
    report = json.loads(out.read_text())
    assert report["perturbations"] == Perturbations(action_noise=0.05, obs_delay=1,
                                                    steer_lag_s=0.1).to_dict()
    assert '"action_noise": 0.05' in capsys.readouterr().out


def test_evaluate_refuses_what_the_env_cannot_simulate() -> None:
    from agents.evaluation.evaluate import main

    with pytest.raises(SystemExit):
        main(["--env", "parking-v0", "--episodes", "1", "--wheelbase-error", "0.1",
              "--quiet"])
    with pytest.raises(SystemExit):
        main(["--env", BAY, "--episodes", "1", "--action-noise", "-1", "--quiet"])


def test_collect_records_the_perturbations_in_the_dataset_metadata(tmp_path, monkeypatch,
                                                                   capsys) -> None:
    minari = pytest.importorskip("minari")
    pytest.importorskip("h5py")
    from agents.learning.collect import main

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    assert main(["--env", "ParkEnv/PaperReverse-v0", "--episodes", "1", "--seed", "3",
                 "--out", "test/noisy-v0", "--workers", "1", "--quiet",
                 "--action-noise", "0.05", "--obs-delay", "1"]) == 0
    meta = json.loads(minari.load_dataset("test/noisy-v0").storage.metadata["scvx_parking"])
    assert meta["perturbations"] == Perturbations(action_noise=0.05, obs_delay=1).to_dict()
    # refused before any episode runs, with one line
    assert main(["--env", "parking-v0", "--episodes", "1", "--out", "test/never-v0",
                 "--workers", "1", "--quiet", "--wheelbase-error", "0.05"]) == 2
    err = capsys.readouterr().err
    assert "wheelbase-error is not supported" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("env_id", [BAY, "parking-v0"])
def test_perturbations_wrap_the_lidar_observation(env_id: str) -> None:
    from agents.common.observations import GEAR_KEY, RANGES_KEY, Observation

    p = Perturbations(obs_noise=0.01, obs_delay=1)
    clean = make_perturbed_env(env_id, {}, None, Observation("lidar", beams=8))
    noisy = make_perturbed_env(env_id, {}, p, Observation("lidar", beams=8))
    try:
        a, _ = clean.reset(seed=3)
        b, _ = noisy.reset(seed=3)
        assert set(b) == set(a) >= {RANGES_KEY, GEAR_KEY, "observation"}
        assert np.array_equal(a[RANGES_KEY], b[RANGES_KEY])  # the beams are measured clean
        assert not np.array_equal(a["observation"], b["observation"])
    finally:
        clean.close()
        noisy.close()
