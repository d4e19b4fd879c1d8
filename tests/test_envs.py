"""Tests of the Gymnasium parking environments (park_env.envs)."""

from __future__ import annotations

import math
import warnings
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import park_env  # noqa: F401  (registers the ids)
from park_env.envs import ENV_IDS, MAX_EPISODE_STEPS
from park_env.envs.parking import ParkingEnv, ParkingEnvConfig, _arc
from park_env.kinematics import arc_step
from park_env.scenario import Scenario
from park_env.scenes import SCENES, make_scene
from park_env.vehicle import TPCAP_CAR

INFO_KEYS = {
    "is_success", "is_parked", "crashed", "clearance",
    "position_error_m", "heading_error_rad", "speed", "steer",
}


def make(env_id: str, **kwargs) -> gym.Env:
    if env_id == "ParkEnv/Scenario-v0" and "scenario" not in kwargs:
        kwargs["scenario"] = make_scene("bay")
    return gym.make(env_id, **kwargs)


def open_box(**changes) -> Scenario:
    """A TPCAP car at the origin, heading +x, in an empty 20 m x 20 m box."""
    fields = dict(start=(0.0, 0.0, 0.0), goal=(5.0, 5.0, 0.0), vehicle=TPCAP_CAR,
                  bounds=(-10.0, -10.0, 10.0, 10.0), name="open_box")
    fields.update(changes)
    return Scenario(**fields)


def rollout(env: gym.Env, seed: int, steps: int) -> tuple[list, list, list]:
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    observations, rewards, flags = [obs], [], []
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        observations.append(obs)
        rewards.append(reward)
        flags.append((terminated, truncated))
        if terminated or truncated:
            obs, _ = env.reset()
            observations.append(obs)
    return observations, rewards, flags


# ---------------------------------------------------------------------------- API
def test_env_ids_registered() -> None:
    assert len(ENV_IDS) == 8
    for env_id in ENV_IDS:
        assert env_id in gym.registry
        assert gym.spec(env_id).max_episode_steps == MAX_EPISODE_STEPS


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_check_env(env_id: str) -> None:
    env = make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any Gymnasium checker warning fails the test
        check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_check_env_with_render_modes(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SDL_VIDEODRIVER", "offscreen")  # "human" opens an off-screen window
    env = gym.make("ParkEnv/PaperReverse-v0", render_mode="rgb_array")
    check_env(env.unwrapped)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_same_episode(env_id: str) -> None:
    first = rollout(make(env_id), seed=11, steps=60)
    second = rollout(make(env_id), seed=11, steps=60)
    for a, b in zip(first[0], second[0], strict=True):
        for key in a:
            np.testing.assert_array_equal(a[key], b[key])
    assert first[1] == second[1]
    assert first[2] == second[2]


def test_randomize_draws_from_the_scene_and_off_uses_default() -> None:
    env = ParkingEnv(scene="bay")
    goals = {env.reset(seed=s)[0]["desired_goal"].tobytes() for s in range(6)}
    assert len(goals) > 1
    fixed = ParkingEnv(scene="bay", randomize=False)
    default = SCENES["bay"].make(None)
    for seed in range(3):
        fixed.reset(seed=seed)
        assert fixed.scenario == default
        np.testing.assert_allclose(fixed.pose, default.start)


def test_reset_options_scenario_overrides_one_episode() -> None:
    env = ParkingEnv(scene="bay", randomize=False)
    other = open_box()
    env.reset(options={"scenario": other})
    assert env.scenario is other
    env.reset()
    assert env.scenario == SCENES["bay"].make(None)


@pytest.mark.parametrize("options", ["str", 5, ["scenario"], ("scenario", None)])
def test_reset_options_must_be_a_dict(options: object) -> None:
    env = ParkingEnv(scene="bay")
    with pytest.raises(TypeError, match="options must be a dict or None"):
        env.reset(options=options)


def test_reset_unknown_option_is_refused_listing_the_known_ones() -> None:
    env = ParkingEnv(scene="bay")
    with pytest.raises(ValueError, match="unknown reset option.*'goal'.*known options: 'scenario'"):
        env.reset(options={"goal": (0.0, 0.0, 0.0)})


def test_reset_scenario_option_must_be_a_scenario() -> None:
    env = ParkingEnv(scene="bay")
    with pytest.raises(TypeError, match=r"options\['scenario'\] must be a Scenario.*got str"):
        env.reset(options={"scenario": "box.json"})


def test_refused_reset_changes_nothing() -> None:
    env = ParkingEnv(scene="bay")
    env.reset(seed=3)
    env.step(np.array([1.0, 0.5]))
    pose, scenario, steps = env.pose, env.scenario, env.elapsed_steps
    state = env.np_random.bit_generator.state
    for bad in ("str", {"nope": 1}):
        with pytest.raises((TypeError, ValueError)):
            env.reset(seed=99, options=bad)
    np.testing.assert_array_equal(env.pose, pose)
    assert env.scenario is scenario and env.elapsed_steps == steps
    assert env.np_random.bit_generator.state == state  # not reseeded either
    env.step(np.zeros(2))  # the episode goes on
    env.reset(options={})  # empty options are fine
    env.reset(options={"scenario": None})


def test_scenario_from_json_path(tmp_path) -> None:
    from park_env.scenario_io import save_scenario

    path = tmp_path / "box.json"
    save_scenario(open_box(), path)
    env = gym.make("ParkEnv/Scenario-v0", scenario=str(path))
    env.reset(seed=0)
    np.testing.assert_allclose(env.unwrapped.pose, [0.0, 0.0, 0.0])
    assert env.unwrapped.scenario.name == "open_box"


def test_constructor_errors() -> None:
    with pytest.raises(ValueError, match="exactly one"):
        ParkingEnv()
    with pytest.raises(ValueError, match="exactly one"):
        ParkingEnv(scene="bay", scenario=open_box())
    with pytest.raises(ValueError, match="unknown scene"):
        ParkingEnv(scene="nope")
    with pytest.raises(ValueError, match="render_mode"):
        ParkingEnv(scene="bay", render_mode="video")
    with pytest.raises(ValueError, match="policy_dt"):
        ParkingEnv(scene="bay", policy_dt=0.0)
    with pytest.raises(TypeError):
        ParkingEnv(scene="bay", no_such_option=1)


@pytest.mark.parametrize("field, value, message", [
    ("observation_scales", (1e-30,) * 6, r"observation_scales\[0\] must be in \[0.001, 1e\+06\]"),
    ("observation_scales", (100.0, 100.0, 5.0, 5.0, 1.0, 1e7),
     r"observation_scales\[5\] must be in \[0.001, 1e\+06\]"),
    ("observation_scales", (100.0, 100.0, 5.0, 5.0, 1.0, 0.0), r"observation_scales\[5\]"),
    ("observation_scales", 1e-30, "observation_scales must be 6 finite numbers"),
    ("observation_scales", ("1",) * 6, "observation_scales must be 6 finite numbers"),
    ("policy_dt", 1e6, r"policy_dt must be a finite number in \[0.01, 2\] s"),
    ("policy_dt", 0.001, r"policy_dt must be a finite number in \[0.01, 2\] s"),
    ("policy_dt", math.inf, "policy_dt"),
    ("policy_dt", True, "policy_dt"),
    ("simulation_substeps", 101, r"simulation_substeps must be an int in \[1, 100\]"),
    ("simulation_substeps", 0, r"simulation_substeps must be an int in \[1, 100\]"),
    ("range_sensor_beams", 100_000, r"range_sensor_beams must be an int in \[0, 1024\]"),
    ("range_sensor_beams", -1, r"range_sensor_beams must be an int in \[0, 1024\]"),
    ("collision_reward", "x", "collision_reward must be finite"),
    ("max_episode_steps", True, "max_episode_steps must be None or an int >= 1"),
])
def test_config_out_of_range_is_refused_naming_the_field(field: str, value: object,
                                                         message: str) -> None:
    with pytest.raises(ValueError, match=message):
        ParkingEnvConfig(**{field: value})
    with pytest.raises(ValueError, match=field):
        ParkingEnv(scene="bay", **{field: value})  # and the env names it too


def test_config_range_ends_are_accepted() -> None:
    for changes in ({"observation_scales": (1e-3,) * 6}, {"observation_scales": (1e6,) * 6},
                    {"policy_dt": 0.01}, {"policy_dt": 2.0, "simulation_substeps": 100},
                    {"range_sensor_beams": 1024}, {"observation_scales": np.full(6, 2.0)}):
        env = ParkingEnv(scenario=open_box(), **changes)
        obs, _ = env.reset(seed=0)
        obs, *_ = env.step(np.array([1.0, 0.5]))
        assert env.observation_space.contains(obs), changes


def test_start_in_collision_is_refused() -> None:
    with pytest.raises(ValueError, match="start"):
        ParkingEnv(scenario=open_box(obstacles=(((-1, -1), (1, -1), (1, 1), (-1, 1)),)))


# ---------------------------------------------------------------------------- observation
def test_observation_features_and_pose_convention() -> None:
    env = ParkingEnv(scenario=open_box(start=(1.0, -2.0, 0.5)))
    obs, info = env.reset(seed=0)
    np.testing.assert_allclose(obs["observation"], [0.01, -0.02, 0, 0, math.cos(0.5),
                                                   math.sin(0.5)], rtol=1e-6)
    np.testing.assert_allclose(obs["desired_goal"], [0.05, 0.05, 0, 0, 1, 0], rtol=1e-6)
    for _ in range(5):
        obs, *_, info = env.step(np.array([1.0, 0.3], dtype=np.float32))
    x, y, h = env.pose
    v = env.speed
    expected = [x / 100, y / 100, v * math.cos(h) / 5, v * math.sin(h) / 5, math.cos(h),
                math.sin(h)]
    np.testing.assert_allclose(obs["achieved_goal"], expected, rtol=1e-6, atol=1e-7)
    np.testing.assert_array_equal(obs["observation"], obs["achieved_goal"])
    assert obs["observation"].dtype == np.float32
    assert env.observation_space.contains(obs)
    assert set(info) >= INFO_KEYS


def test_info_keys_and_types() -> None:
    env = gym.make("ParkEnv/HighwayLotParked-v0")
    _, info = env.reset(seed=3)
    assert set(info) >= INFO_KEYS
    _, _, _, _, info = env.step(env.action_space.sample())
    assert set(info) >= INFO_KEYS
    for key in ("is_success", "is_parked", "crashed"):
        assert isinstance(info[key], bool)
    for key in ("clearance", "position_error_m", "heading_error_rad", "speed", "steer"):
        assert isinstance(info[key], float)
    unwrapped = env.unwrapped
    assert unwrapped.pose.shape == (3,)
    assert info["speed"] == unwrapped.speed and info["steer"] == unwrapped.steer
    assert info["clearance"] == pytest.approx(unwrapped.checker.clearance(unwrapped.pose[None])[0])


# ---------------------------------------------------------------------------- dynamics
def test_substeps_integrate_exactly_like_arc_step() -> None:
    env = ParkingEnv(scenario=open_box(), simulation_substeps=3, policy_dt=0.3)
    env.reset(seed=0)
    env.step(np.array([0.5, 0.0]))  # now moving at 0.15 m/s, wheels straight
    pose, v = env.pose, env.speed
    env.step(np.array([1.0, -0.4]))
    accel, kappa = 1.0 * TPCAP_CAR.max_acceleration, math.tan(-0.4 * 0.7) / 2.8
    for _ in range(3):
        ds = (v + 0.5 * accel * 0.1) * 0.1
        pose = arc_step(pose, ds / 0.1, kappa, 0.1)
        v += accel * 0.1
    np.testing.assert_allclose(env.pose, pose, atol=1e-12)
    assert env.speed == pytest.approx(v)


def test_scalar_arc_matches_arc_step() -> None:
    rng = np.random.default_rng(0)
    for _ in range(200):
        x, y, h = rng.normal(size=3) * 5
        ds = rng.normal()
        kappa = rng.normal() * (1e-9 if rng.uniform() < 0.2 else 1.0)
        expected = arc_step(np.array([x, y, h]), ds, kappa, 1.0)
        np.testing.assert_allclose(_arc(x, y, h, ds, kappa), expected, atol=1e-12)


def test_speed_is_clipped_and_actions_are_clipped() -> None:
    a = ParkingEnv(scene="highway_lot", randomize=False)
    b = ParkingEnv(scene="highway_lot", randomize=False)
    a.reset(seed=0)
    b.reset(seed=0)
    for _ in range(10):
        obs_a, *_ = a.step(np.array([1.0, 0.0]))
        obs_b, *_ = b.step(np.array([7.0, 0.0]))  # clipped to 1
        np.testing.assert_array_equal(obs_a["observation"], obs_b["observation"])
    assert a.speed == pytest.approx(a.vehicle.max_speed)


def test_steer_rate_limit() -> None:
    env = ParkingEnv(scenario=open_box(), steer_rate_limited=True)
    env.reset(seed=0)
    env.step(np.array([0.0, 1.0]))
    assert env.steer == pytest.approx(TPCAP_CAR.max_steer_rate * 0.2)
    free = ParkingEnv(scenario=open_box())
    free.reset(seed=0)
    free.step(np.array([0.0, 1.0]))
    assert free.steer == pytest.approx(TPCAP_CAR.max_steer)


def test_a_car_without_a_steering_rate_gets_the_default_one() -> None:
    """highway-env's car has no steering-rate limit: with steer_rate_limited it gets
    default_steer_rate, and the env reports it (scenario and vehicle) and keeps it."""
    car = replace(TPCAP_CAR, max_steer_rate=None)
    env = ParkingEnv(scenario=open_box(vehicle=car), steer_rate_limited=True)
    env.reset(seed=0)
    assert env.vehicle.max_steer_rate == 0.5 and env.scenario.vehicle is env.vehicle
    first = env.scenario
    env.step(np.array([0.0, 1.0]))
    assert env.steer == pytest.approx(0.5 * 0.2)
    env.reset(seed=1)
    assert env.scenario is first  # the same scenario, the same rated copy (and checker)
    slow = ParkingEnv(scenario=open_box(vehicle=car), steer_rate_limited=True,
                      default_steer_rate=0.2)
    slow.reset(seed=0)
    slow.step(np.array([0.0, -1.0]))
    assert slow.steer == pytest.approx(-0.2 * 0.2)
    own = ParkingEnv(scenario=open_box(), steer_rate_limited=True, default_steer_rate=0.2)
    assert own.vehicle.max_steer_rate == TPCAP_CAR.max_steer_rate  # its own rate wins
    free = ParkingEnv(scene="highway_lot_parked")
    assert free.vehicle.max_steer_rate is None  # unchanged without steer_rate_limited
    lot = gym.make("ParkEnv/HighwayLotParked-v0", steer_rate_limited=True)
    lot.reset(seed=3)
    assert lot.unwrapped.vehicle.max_steer_rate == 0.5


@pytest.mark.parametrize("bad", [0.0, -0.5, 11.0, math.nan, "fast"])
def test_a_bad_default_steer_rate_is_refused(bad: object) -> None:
    with pytest.raises(ValueError, match="default_steer_rate"):
        ParkingEnvConfig(default_steer_rate=bad)


@pytest.mark.parametrize("bad", [[np.nan, 0.0], [0.0, np.inf], [-np.inf, 1.0]])
def test_non_finite_action_is_refused(bad: list[float]) -> None:
    env = ParkingEnv(scene="bay")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array(bad, dtype=np.float32))


def test_wrong_action_shape_is_refused() -> None:
    env = ParkingEnv(scene="bay")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))


@pytest.mark.parametrize("bad, what", [
    ("ab", "strings"),
    (["1", "0"], "strings"),
    (b"\x00\x01", "bytes"),
    ([True, False], "booleans"),
    ([True, 0.5], "booleans"),  # numpy would silently make this [1.0, 0.5]
    (np.array([True, False]), "booleans"),
    ([1 + 0j, 0.0], "complex numbers"),
    (np.array([0.5j, 0.0]), "complex numbers"),
    ([None, 0.0], "objects"),
    ({"acceleration": 1.0}, "objects"),
])
def test_non_real_action_is_refused(bad: object, what: str) -> None:
    env = ParkingEnv(scene="bay")
    env.reset(seed=0)
    pose = env.pose
    with pytest.raises(TypeError, match=f"action must hold real numbers.*got {what}"):
        env.step(bad)
    np.testing.assert_array_equal(env.pose, pose)  # nothing moved
    assert env.elapsed_steps == 0


@pytest.mark.parametrize("action", [
    [1, 0], (1, 0), np.array([1, 0], dtype=np.int64), np.array([1, 0], dtype=np.uint8),
    np.array([1.0, 0.0], dtype=np.float16), np.array([1.0, 0.0], dtype=np.float32),
    [np.float32(1.0), np.int32(0)],
])
def test_real_actions_of_any_numeric_type_step_alike(action: object) -> None:
    reference = ParkingEnv(scene="bay", randomize=False)
    env = ParkingEnv(scene="bay", randomize=False)
    reference.reset(seed=0)
    env.reset(seed=0)
    expected = reference.step(np.array([1.0, 0.0]))
    got = env.step(action)
    np.testing.assert_array_equal(got[0]["observation"], expected[0]["observation"])
    assert got[1:4] == expected[1:4]


# ---------------------------------------------------------------------------- rewards
@pytest.mark.parametrize("env_id", ["ParkEnv/Bay-v0", "ParkEnv/HighwayLot-v0"])
def test_batch_compute_reward_equals_step_reward(env_id: str) -> None:
    env = make(env_id)
    env.reset(seed=5)
    env.action_space.seed(5)
    achieved, desired, rewards = [], [], []
    for _ in range(40):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        if info["crashed"]:
            break
        achieved.append(obs["achieved_goal"])
        desired.append(obs["desired_goal"])
        rewards.append(reward)
        assert reward == pytest.approx(
            env.unwrapped.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
        )
        if terminated or truncated:
            break
    assert len(rewards) >= 5
    batch = env.unwrapped.compute_reward(np.array(achieved), np.array(desired),
                                         [{}] * len(rewards))
    assert batch.shape == (len(rewards),)
    np.testing.assert_allclose(batch, rewards, rtol=1e-12)


def test_reward_is_highway_env_formula() -> None:
    env = ParkingEnv(scene="bay")
    achieved = np.array([0.01, 0.02, 0.1, 0.0, 1.0, 0.0])
    desired = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    expected = -math.sqrt(0.01 + 0.3 * 0.02 + 0.02 + 0.02)
    assert env.compute_reward(achieved, desired, {}) == pytest.approx(expected)


# ---------------------------------------------------------------------------- episode end
def test_termination_on_collision() -> None:
    env = gym.make("ParkEnv/Bay-v0")
    env.reset(seed=0)
    for _ in range(200):
        obs, reward, terminated, truncated, info = env.step(np.array([-1.0, 0.0]))
        if terminated:
            break
    assert terminated and not truncated
    assert info["crashed"] and info["clearance"] == 0.0 and info["speed"] == 0.0
    goal_reward = env.unwrapped.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
    assert reward == pytest.approx(goal_reward - 5.0)
    checker = env.unwrapped.checker
    assert checker.collides(env.unwrapped.pose[None])[0]


def test_crash_flags_and_clearance_agree_with_collision_checker() -> None:
    for env_id in ("ParkEnv/PaperReverse-v0", "ParkEnv/Parallel-v0",
                   "ParkEnv/HighwayLotParked-v0"):
        env = gym.make(env_id)
        env.reset(seed=1)
        env.action_space.seed(1)
        crashes = 0
        for _ in range(400):
            _, _, terminated, truncated, info = env.step(env.action_space.sample())
            unwrapped = env.unwrapped
            pose = unwrapped.pose[None]
            assert info["crashed"] == bool(unwrapped.checker.collides(pose)[0])
            assert info["clearance"] == pytest.approx(unwrapped.checker.clearance(pose)[0],
                                                      abs=1e-9)
            if terminated or truncated:
                crashes += info["crashed"]
                env.reset()
        assert crashes > 0, env_id


def test_success_terminates_and_parked_is_strict() -> None:
    env = ParkingEnv(scenario=open_box(goal=(0.05, 0.0, math.radians(1.0))))
    _, info = env.reset(seed=0)
    assert info["is_success"] and info["is_parked"]
    _, _, terminated, _, info = env.step(np.zeros(2))
    assert terminated and info["is_success"] and info["is_parked"]
    loose = ParkingEnv(scenario=open_box(goal=(1.0, 0.0, 0.0)))
    _, info = loose.reset(seed=0)
    assert info["is_success"] and not info["is_parked"]  # highway-env's test is loose
    never = ParkingEnv(scenario=open_box(goal=(1.0, 0.0, 0.0)), success_termination="is_parked")
    never.reset(seed=0)
    _, _, terminated, _, _ = never.step(np.zeros(2))
    assert not terminated


def test_truncation_at_the_limit() -> None:
    env = ParkingEnv(scenario=open_box(), max_episode_steps=5)
    env.reset(seed=0)
    flags = [env.step(np.zeros(2))[2:4] for _ in range(5)]
    assert flags == [(False, False)] * 4 + [(False, True)]
    env.reset(seed=0)
    assert env.elapsed_steps == 0

    made = gym.make("ParkEnv/Scenario-v0", scenario=open_box(), max_episode_steps=3)
    made.reset(seed=0)
    flags = [made.step(np.zeros(2))[2:4] for _ in range(3)]
    assert flags == [(False, False)] * 2 + [(False, True)]
    assert made.spec.max_episode_steps == 3


def _drive_until_terminated(env: gym.Env, action: np.ndarray) -> dict:
    for _ in range(200):
        _, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    assert terminated and not truncated
    return info


@pytest.mark.parametrize("make_env", [
    lambda: ParkingEnv(scenario=open_box(), success_termination="none"),
    lambda: gym.make("ParkEnv/Bay-v0"),  # through Gymnasium's wrappers too
])
def test_step_after_a_crash_is_refused_and_the_car_stays(make_env) -> None:
    env = make_env()
    env.reset(seed=0)
    info = _drive_until_terminated(env, np.array([1.0, 0.0]))
    assert info["crashed"]
    unwrapped = env.unwrapped
    pose, steps = unwrapped.pose, unwrapped.elapsed_steps
    for _ in range(50):
        with pytest.raises(gym.error.ResetNeeded, match="terminated \\(crashed, at step"):
            env.step(np.array([1.0, 0.0]))
    np.testing.assert_array_equal(unwrapped.pose, pose)  # not moved by a millimetre
    assert unwrapped.elapsed_steps == steps and unwrapped.speed == 0.0
    env.reset(seed=0)
    env.step(np.zeros(2))  # a new episode runs


def test_step_after_success_is_refused() -> None:
    env = ParkingEnv(scenario=open_box(goal=(0.05, 0.0, 0.0)))
    env.reset(seed=0)
    assert env.step(np.zeros(2))[2]
    with pytest.raises(gym.error.ResetNeeded, match="is_success"):
        env.step(np.zeros(2))
    env.reset()
    assert env.step(np.zeros(2))[2]  # reset clears the end


def test_step_after_truncation_drives_on_as_with_time_limit() -> None:
    own = ParkingEnv(scenario=open_box(), max_episode_steps=2)
    made = gym.make("ParkEnv/Scenario-v0", scenario=open_box(), max_episode_steps=2)
    for env in (own, made):
        env.reset(seed=0)
        flags = [env.step(np.array([0.5, 0.0]))[2:4] for _ in range(4)]
        assert flags == [(False, False)] + [(False, True)] * 3
        assert env.unwrapped.elapsed_steps == 4
    np.testing.assert_array_equal(own.pose, made.unwrapped.pose)


# ---------------------------------------------------------------------------- range sensor
def test_range_sensor_shape_bounds_and_values() -> None:
    env = ParkingEnv(scenario=open_box(), range_sensor_beams=4)
    obs, _ = env.reset(seed=0)
    ranges = obs["ranges"]
    assert ranges.shape == (4,) and ranges.dtype == np.float32
    assert env.observation_space.contains(obs)
    max_range = 4 * TPCAP_CAR.length
    front = TPCAP_CAR.wheelbase + TPCAP_CAR.front_overhang
    expected = [10 - front, 10 - TPCAP_CAR.width / 2, 10 - TPCAP_CAR.rear_overhang,
                10 - TPCAP_CAR.width / 2]  # ahead, left, behind, right
    np.testing.assert_allclose(ranges, np.array(expected) / max_range, rtol=1e-6)

    many = gym.make("ParkEnv/HighwayLotParked-v0", range_sensor_beams=16)
    obs, _ = many.reset(seed=2)
    many.action_space.seed(2)
    for _ in range(50):
        assert obs["ranges"].shape == (16,)
        assert np.all((obs["ranges"] >= 0) & (obs["ranges"] <= 1))
        assert many.observation_space.contains(obs)
        obs, _, terminated, truncated, _ = many.step(many.action_space.sample())
        if terminated or truncated:
            obs, _ = many.reset()


def test_range_sensor_point_model_sees_wall() -> None:
    env = ParkingEnv(scene="paper_reverse", randomize=False, range_sensor_beams=8,
                     range_sensor_max_range=50.0)
    obs, _ = env.reset(seed=0)
    x, y, h = env.pose
    assert h == pytest.approx(0.0)
    xmin, ymin, xmax, ymax = env.scenario.bounds
    assert obs["ranges"][0] == pytest.approx((xmax - x) / 50.0, rel=1e-6)  # straight ahead
    assert obs["ranges"][2] == pytest.approx((ymax - y) / 50.0, rel=1e-6)  # to the left


def test_strict_parking_test_is_one_definition() -> None:
    from park_env.envs.parking import ParkingEnvConfig
    from park_env.goal import STRICT_PARKING, ParkingTolerance, is_parked

    assert ParkingEnvConfig().parking_tolerance == STRICT_PARKING
    goal = (0.0, 0.0, 0.0)
    assert is_parked((0.09, 0.0, math.radians(2.9)), 0.04, goal)
    assert not is_parked((0.11, 0.0, 0.0), 0.0, goal)
    assert not is_parked((0.0, 0.0, math.radians(3.1)), 0.0, goal)
    assert not is_parked((0.0, 0.0, 0.0), 0.06, goal)
    assert is_parked((0.0, 0.0, 2 * math.pi), 0.0, goal)  # headings wrap
    assert is_parked((0.5, 0.0, 0.0), 0.0, goal, ParkingTolerance(position_m=1.0))


def test_settings_checks_name_the_field() -> None:
    from park_env.checks import (
        check_count,
        check_non_negative,
        check_optional_count,
        check_positive,
    )
    from park_env.vehicle import PAPER_CAR

    with pytest.raises(ValueError, match="vehicle.wheelbase must be a finite positive"):
        replace(PAPER_CAR, wheelbase=0.0)

    class Owner:
        a, b, n = 1.0, -1.0, True

    check_positive(Owner(), ("a",))
    with pytest.raises(ValueError, match="b must be a finite number >= 0"):
        check_non_negative(Owner(), ("a", "b"))
    with pytest.raises(ValueError, match="n must be an int >= 1"):
        check_count(Owner(), ("n",))  # a bool is no count

    class Optional:
        none, zero, flag = None, 0, False

    check_optional_count(Optional(), ("none",))
    check_optional_count(Optional(), ("zero",), minimum=0)
    with pytest.raises(ValueError, match="zero must be None or an int >= 1, got 0"):
        check_optional_count(Optional(), ("none", "zero"))
    with pytest.raises(ValueError, match="flag must be None or an int >= 0"):
        check_optional_count(Optional(), ("flag",), minimum=0)
