"""Tests of the planner-based expert (agents.expert) and the env adapters (agents.adapters)."""

from __future__ import annotations

import math

import gymnasium as gym
import highway_env  # noqa: F401  (registers parking-v0)
import numpy as np
import pytest
import shapely

import park_env  # noqa: F401  (registers the ids)
from agents.expert.adapters import (
    EnvReadError,
    HighwayEnvAdapter,
    ParkEnvAdapter,
    make_adapter,
    strict_parking,
)
from agents.expert.policy import DEFAULT_FALLBACKS, ExpertPolicy, ExpertSettings
from agents.expert.tracking import VehicleState
from park_env.scenes import make_scene
from park_env.vehicle import HIGHWAY_CAR
from planner import Plan


def make_driving_on(env_id: str) -> gym.Env:
    """A park_env env whose episode does not end at the loose success (park_env refuses
    ``step()`` after termination; :func:`rollout` drives on to the strict test)."""
    return gym.make(env_id, success_termination="none")


def rollout(env: gym.Env, policy: ExpertPolicy, seed: int, max_steps: int = 500,
            disturb=None) -> dict:
    """One episode; runs past the env's loose success until the expert is done."""
    obs, info = env.reset(seed=seed)
    policy.reset()
    success = crashed = False
    for k in range(max_steps):
        if disturb is not None:
            disturb(env, k)
        obs, _, _, truncated, info = env.step(policy(obs))
        crashed |= bool(info["crashed"])
        success |= bool(info["is_success"]) and not crashed
        if crashed or truncated or (policy.done and abs(policy.adapter.state().speed) < 0.05):
            break
    parked = info["is_parked"] if "is_parked" in info else policy.adapter.is_parked()
    return {"success": success, "crashed": crashed, "parked": parked, "info": info,
            "policy": policy.info}


# ---------------------------------------------------------------------------- park_env
@pytest.mark.parametrize("env_id, seed", [("ParkEnv/PaperReverse-v0", 3), ("ParkEnv/Bay-v0", 1)])
def test_expert_parks_in_park_env(env_id: str, seed: int) -> None:
    env = make_driving_on(env_id)
    policy = ExpertPolicy(env)
    out = rollout(env, policy, seed, max_steps=300)
    assert out["parked"] and out["success"] and not out["crashed"], out["policy"]
    assert out["info"]["position_error_m"] < 0.1
    assert out["policy"].plans[-1].status == "converged"
    assert out["policy"].planning_time_s > 0


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ["ParkEnv/PaperParallel-v0", "ParkEnv/Parallel-v0",
                                    "ParkEnv/HighwayLot-v0", "ParkEnv/HighwayLotParked-v0"])
def test_expert_parks_in_other_park_env_scenes(env_id: str) -> None:
    env = make_driving_on(env_id)
    policy = ExpertPolicy(env)
    for seed in (2, 3):
        out = rollout(env, policy, seed, max_steps=300)
        assert out["parked"] and not out["crashed"], (seed, out["policy"])


def test_expert_replans_after_a_disturbance() -> None:
    """The car is pushed 0.6 m sideways mid-manoeuvre: the expert stops and replans."""

    def push(env, k):
        if k == 8:
            u = env.unwrapped
            u._x -= 0.6 * math.sin(u._h)
            u._y += 0.6 * math.cos(u._h)

    env = make_driving_on("ParkEnv/PaperReverse-v0")
    policy = ExpertPolicy(env)
    out = rollout(env, policy, 0, max_steps=300, disturb=push)
    assert out["policy"].replans == 1
    assert out["policy"].planner_calls == 2
    assert out["parked"] and not out["crashed"]


def test_new_episode_is_detected_without_reset() -> None:
    env = gym.make("ParkEnv/PaperReverse-v0")
    policy = ExpertPolicy(env)
    obs, _ = env.reset(seed=0)
    policy(obs)
    first = policy.plan
    obs, _ = env.reset(seed=1)  # no policy.reset(): the env's scenario changed
    policy(obs)
    assert policy.plan is not first
    assert policy.info.planner_calls == 1
    assert policy.plan.trajectory.poses[0] == pytest.approx(np.array(env.unwrapped.pose))


def test_predict_has_sb3_signature() -> None:
    env = gym.make("ParkEnv/PaperReverse-v0")
    policy = ExpertPolicy(env)
    obs, _ = env.reset(seed=0)
    action, state = policy.predict(obs, state=None, episode_start=None, deterministic=True)
    assert action.shape == (2,) and action.dtype == np.float32 and state is None
    assert env.action_space.contains(action)
    batched = {k: v[None] for k, v in obs.items()}
    action, state = policy.predict(batched, state="s", episode_start=np.array([True]))
    assert action.shape == (1, 2) and state == "s"
    assert policy.info.planner_calls == 1  # episode_start re-planned


# ---------------------------------------------------------------------------- failures
def test_planner_failure_is_reported_and_the_car_stops(monkeypatch) -> None:
    env = gym.make("ParkEnv/PaperReverse-v0")
    policy = ExpertPolicy(env)
    calls = []

    def failing(scenario, settings=None):
        calls.append(settings)
        return Plan("infeasible", "test: no way", scenario.name)

    monkeypatch.setattr(policy.planner, "plan", failing)
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        action = policy(obs)
        obs, _, _, _, info = env.step(action)
    assert len(calls) == len(DEFAULT_FALLBACKS)  # every fallback was tried once
    assert {c.init for c in calls} == {"rs", "linear"}
    assert {c.sections for c in calls} >= {3, 4, 5}
    assert policy.done
    info_p = policy.info
    assert info_p.gave_up and info_p.plans[-1].status == "infeasible"
    assert "no way" in info_p.gave_up_reason
    assert info["speed"] == 0.0 and action[0] == 0.0


def test_a_plan_one_millimetre_from_a_car_is_made_again_with_a_few_centimetres(
        monkeypatch) -> None:
    """Whether a margin is worth a plan is judged against the tight point's clearance,
    which between nodes can be far below the planner's own 2 cm: a margin of 3.1 cm is
    tried (it used to be skipped, being within ``margin_step_m`` of the planner's, and a
    Parallel-v0 plan with 1.2 mm clearance was driven into a car)."""
    env = gym.make("ParkEnv/Parallel-v0")
    policy = ExpertPolicy(env)
    margins = []

    def planner(scenario, settings=None):
        margins.append(settings.margin)
        return Plan("local_minimum", "test: stub", scenario.name)

    monkeypatch.setattr(policy.planner, "plan", planner)
    assert policy._plan_with_margin(make_scene("parallel", 0), "test", 0.031, []) is None
    assert margins == [pytest.approx(0.031)]  # its half and quarter are below 2 cm
    margins.clear()
    assert policy._plan_with_margin(make_scene("parallel", 0), "test", 0.019, []) is None
    assert margins == []  # not above the planner's margin: the same plan again


def test_planner_exception_does_not_crash_the_rollout(monkeypatch) -> None:
    env = gym.make("ParkEnv/PaperReverse-v0")
    policy = ExpertPolicy(env, settings=ExpertSettings(fallbacks=({},)))

    def raising(scenario, settings=None):
        raise RuntimeError("solver exploded")

    monkeypatch.setattr(policy.planner, "plan", raising)
    obs, _ = env.reset(seed=0)
    action = policy(obs)
    assert env.action_space.contains(action)
    assert policy.info.plans[-1].status == "solver_error"
    assert "solver exploded" in policy.info.plans[-1].reason


def test_fallback_is_used_when_the_first_plan_fails(monkeypatch) -> None:
    env = make_driving_on("ParkEnv/PaperReverse-v0")
    policy = ExpertPolicy(env)
    real = policy.planner.plan

    def first_fails(scenario, settings=None):
        if settings.init == "rs":
            return Plan("iteration_limit", "test", scenario.name)
        return real(scenario, settings)

    monkeypatch.setattr(policy.planner, "plan", first_fails)
    out = rollout(env, policy, 1, max_steps=300)
    assert out["policy"].plans[-1].fallback == 1
    assert out["parked"]


def test_unreadable_env_gets_a_clear_error() -> None:
    env = gym.make("CartPole-v1")
    with pytest.raises(EnvReadError, match="neither park_env's ParkingEnv") as error:
        ExpertPolicy(env)
    assert "scenario" in str(error.value) and "road" in str(error.value)


def test_highway_env_without_goal_names_what_is_missing() -> None:
    env = gym.make("parking-v0")
    env.reset(seed=0)
    env.unwrapped.vehicle.goal = None
    with pytest.raises(EnvReadError, match=r"vehicle\.goal is None"):
        make_adapter(env)


def test_expert_settings_validate() -> None:
    with pytest.raises(ValueError, match="replan_error_m"):
        ExpertSettings(replan_error_m=0.0)
    with pytest.raises(ValueError, match="curvature_margin"):
        ExpertSettings(curvature_margin=1.0)
    with pytest.raises(ValueError, match="fallbacks"):
        ExpertSettings(fallbacks=())


# ---------------------------------------------------------------------------- adapters
def test_park_env_adapter_maps_actions() -> None:
    env = gym.make("ParkEnv/Bay-v0")
    env.reset(seed=0)
    adapter = make_adapter(env)
    assert isinstance(adapter, ParkEnvAdapter)
    v = adapter.vehicle
    action = adapter.action(0.5 * v.max_acceleration, -0.25 * v.max_steer)
    assert action == pytest.approx([0.5, -0.25])
    assert adapter.action(10 * v.max_acceleration, 0.0)[0] == 1.0
    scenario, original = adapter.scenario(), env.unwrapped.scenario
    assert scenario.start == pytest.approx(original.start)
    assert scenario.goal == original.goal and scenario.obstacles == original.obstacles


@pytest.mark.parametrize("vehicles_count, scene", [(0, "highway_lot"),
                                                    (10, "highway_lot_parked")])
def test_highway_adapter_scenario_matches_the_replica(vehicles_count: int, scene: str) -> None:
    """The scenario read from highway-env equals park_env's replica of the same seed."""
    env = gym.make("parking-v0", config={"vehicles_count": vehicles_count})
    for seed in (0, 7):
        env.reset(seed=seed)
        adapter = make_adapter(env)
        assert isinstance(adapter, HighwayEnvAdapter)
        ours, replica = adapter.scenario(), make_scene(scene, seed)
        assert ours.vehicle == HIGHWAY_CAR
        assert ours.collision_model == "footprint"
        assert ours.start == pytest.approx(replica.start)
        assert ours.goal == pytest.approx(replica.goal)
        assert ours.bounds == pytest.approx(replica.bounds)
        assert len(ours.obstacles) == 4 + vehicles_count
        a = shapely.union_all([shapely.Polygon(p) for p in ours.obstacles])
        b = shapely.union_all([shapely.Polygon(p) for p in replica.obstacles])
        assert a.symmetric_difference(b).area < 1e-6


def test_highway_adapter_state_is_the_rear_axle() -> None:
    env = gym.make("parking-v0")
    env.reset(seed=3)
    adapter = make_adapter(env)
    ego = env.unwrapped.vehicle
    s = adapter.state()
    assert s.x == pytest.approx(ego.position[0] - 2.5 * math.cos(ego.heading))
    assert s.y == pytest.approx(ego.position[1] - 2.5 * math.sin(ego.heading))
    assert adapter.action(2.5, 0.0) == pytest.approx([0.5, 0.0], abs=1e-6)
    # Steering maps straight to +-45 deg; the acceleration is for the rear axle's speed
    # v cos(beta), so with the wheels turned the centre must speed up by 1 / cos(beta).
    action = adapter.action(2.5, math.radians(-22.5))
    beta = math.atan(0.5 * math.tan(math.radians(22.5)))
    assert action == pytest.approx([0.5 / math.cos(beta), -0.5], abs=1e-6)


@pytest.mark.parametrize("env_id", ["ParkEnv/Bay-v0", "parking-v0"])
@pytest.mark.parametrize("acceleration, steer, name", [
    (0.0, math.inf, "steer"), (0.0, -math.inf, "steer"), (0.0, math.nan, "steer"),
    (math.inf, 0.0, "acceleration"), (math.nan, 0.0, "acceleration"),
    ("1", 0.0, "acceleration"), (0.0, True, "steer"), (1j, 0.0, "acceleration"),
    (0.0, None, "steer"),
])
def test_adapter_refuses_commands_that_are_not_finite_reals(env_id: str, acceleration,
                                                            steer, name: str) -> None:
    env = gym.make(env_id)
    env.reset(seed=0)
    adapter = make_adapter(env)
    with pytest.raises(ValueError, match=f"{name} must be a finite real number, got "):
        adapter.action(acceleration, steer)
    # numpy and Python reals are fine, and map as floats do
    assert adapter.action(np.float32(1.0), np.int64(0)) == pytest.approx(adapter.action(1.0, 0))


def test_strict_parking_test() -> None:
    goal = (1.0, 2.0, 0.5)
    assert strict_parking(VehicleState(1.05, 2.0, 0.5 + math.radians(2.0), 0.01), goal)
    assert not strict_parking(VehicleState(1.2, 2.0, 0.5, 0.0), goal)
    assert not strict_parking(VehicleState(1.0, 2.0, 0.5 + math.radians(4.0), 0.0), goal)
    assert not strict_parking(VehicleState(1.0, 2.0, 0.5, 0.2), goal)


# ---------------------------------------------------------------------------- highway-env
@pytest.mark.parametrize("seed", [0, 1])
def test_expert_parks_in_highway_env(seed: int) -> None:
    env = gym.make("parking-v0")
    env.reset(seed=seed)
    policy = ExpertPolicy(env)
    out = rollout(env, policy, seed)
    assert out["success"] and not out["crashed"], out["policy"]
    assert out["parked"], policy.adapter.state()


@pytest.mark.slow
@pytest.mark.parametrize("seed", [2, 3])
def test_expert_parks_among_parked_cars_and_reverse_in(seed: int) -> None:
    env = gym.make("parking-v0", config={"vehicles_count": 10})
    env.reset(seed=seed)
    policy = ExpertPolicy(env)
    out = rollout(env, policy, seed)
    assert out["success"] and out["parked"] and not out["crashed"], out["policy"]

    # Reverse-in: flip the goal heading after the reset.
    env.reset(seed=seed)
    goal = env.unwrapped.vehicle.goal
    goal.heading += math.pi
    policy.reset()
    obs = None  # the expert reads the env, not the observation
    crashed = False
    for _ in range(500):
        obs, _, _, truncated, info = env.step(policy(obs))
        crashed |= info["crashed"]
        if crashed or truncated or (policy.done and abs(policy.adapter.state().speed) < 0.05):
            break
    assert policy.adapter.is_parked() and not crashed, policy.info


def test_highway_adapter_lag_model_predicts_the_euler_step() -> None:
    """One policy step of highway-env on a 40 deg arc at ~3.7 m/s: the continuous
    rear-axle model is 16 mm off sideways; started from the motion heading
    ``h - v kappa tau`` it is within 1 mm sideways (the tracker's model)."""
    from park_env.kinematics import arc_step

    env = gym.make("parking-v0")
    env.reset(seed=0)
    ego = env.unwrapped.vehicle
    delta = math.radians(40.0)
    ego.speed = 4.0
    ego.action = {"steering": delta, "acceleration": 0.0}
    adapter = make_adapter(env)
    tau = adapter.lead_time_s
    assert tau == pytest.approx(0.5 / 15)
    s0 = adapter.state()
    assert s0.curvature == pytest.approx(math.tan(delta) / 5.0)
    env.step(adapter.action(0.0, delta))
    s1 = adapter.state()
    assert s1.speed == pytest.approx(s0.speed)  # zero acceleration for the rear axle

    def lateral_miss(heading0: float) -> float:
        p = arc_step(np.array([s0.x, s0.y, heading0]), s0.speed * adapter.dt, s0.curvature, 1.0)
        dx, dy = s1.x - p[0], s1.y - p[1]
        return abs(-math.sin(p[2]) * dx + math.cos(p[2]) * dy)

    assert lateral_miss(s0.heading) > 0.012
    assert lateral_miss(s0.heading - s0.speed * s0.curvature * tau) < 0.001
