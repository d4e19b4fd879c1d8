"""The expert with a steering-rate-limited car: plans of the rate-limited model tracked by
their timing, and steering commands for an env that turns the wheels at a bounded rate."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import park_env  # noqa: F401  (registers the ids)
from agents.expert.adapters import make_adapter
from agents.expert.policy import ExpertPolicy
from agents.expert.tracking import (
    Reference,
    TrackerSettings,
    TrackingController,
    VehicleState,
    _ramp_command,
)
from park_env.kinematics import arc_step
from park_env.scenes import make_scene
from park_env.vehicle import HIGHWAY_CAR, TPCAP_CAR
from planner import Planner, PlannerSettings


@pytest.mark.parametrize("current, mean", [(0.0, 0.02), (0.3, 0.25), (-0.2, -0.2),
                                           (0.1, 0.1 + 0.049)])
def test_the_ramp_command_averages_the_wanted_angle(current, mean) -> None:
    """An env that turns the wheels by at most ``reach`` a step and then holds them: the
    command's ramp, integrated finely, averages the wanted angle."""
    reach = 0.1
    command = _ramp_command(mean, current, reach)
    assert abs(command - current) <= reach + 1e-12
    t = np.linspace(0.0, 1.0, 100_001)
    wheels = current + np.clip(t * reach, 0.0, abs(command - current)) * np.sign(
        command - current)
    assert np.mean(wheels) == pytest.approx(mean, abs=1e-5)


def test_a_mean_out_of_reach_gets_the_whole_ramp() -> None:
    assert _ramp_command(0.5, 0.0, 0.1) == pytest.approx(0.1)
    assert _ramp_command(-0.5, 0.2, 0.1) == pytest.approx(0.1)


def test_plans_of_the_rate_limited_car_are_tracked_by_their_timing() -> None:
    planner = Planner()
    rate_limited = planner.plan(make_scene("bay"))
    kinematic = planner.plan(make_scene("bay"), PlannerSettings(model="kinematic"))
    timed = TrackingController.from_plan(rate_limited, TPCAP_CAR, 0.2)
    assert all(seg.time is not None and seg.steer is not None
               for seg in timed.reference.segments)
    assert timed._timed
    untimed = TrackingController.from_plan(kinematic, TPCAP_CAR, 0.2)
    assert not untimed._timed and untimed.reference.segments[0].time is None
    off = TrackingController.from_plan(rate_limited, TPCAP_CAR, 0.2,
                                       TrackerSettings(plan_timing="off"))
    assert not off._timed
    # the plan turns its wheels from straight before it has moved five centimetres:
    # seconds the path alone does not show
    first = timed.reference.segments[0]
    assert np.interp(0.05, first.s, first.time) > 1.0
    assert abs(np.interp(0.05, first.s, first.steer)) > 0.4


def test_timing_settings_and_samples_are_checked() -> None:
    with pytest.raises(ValueError, match="plan_timing"):
        TrackerSettings(plan_timing="sometimes")
    with pytest.raises(ValueError, match="both or neither"):
        Reference.from_samples([0, 1], [0, 0], [0, 0], [1, 1], t=[0, 1])
    with pytest.raises(ValueError, match="must not decrease"):
        Reference.from_samples([0, 1], [0, 0], [0, 0], [1, 1], t=[1, 0], steer=[0, 0])
    with pytest.raises(ValueError, match="steer_rate"):
        TrackingController(Reference.from_arcs((0, 0, 0), [(1.0, 0.0)]), TPCAP_CAR, 0.2,
                           steer_rate=0.0)


def test_the_park_env_adapter_knows_when_the_env_limits_the_steering_rate() -> None:
    limited = gym.make("ParkEnv/Bay-v0", steer_rate_limited=True)
    limited.reset(seed=0)
    assert make_adapter(limited).steer_rate == TPCAP_CAR.max_steer_rate
    free = gym.make("ParkEnv/Bay-v0")
    free.reset(seed=0)
    assert make_adapter(free).steer_rate is None
    highway = gym.make("ParkEnv/HighwayLotParked-v0", steer_rate_limited=True)
    highway.reset(seed=0)
    assert make_adapter(highway).steer_rate == highway.unwrapped.config.default_steer_rate


@pytest.mark.parametrize("env_id, seed", [("ParkEnv/Bay-v0", 9), ("ParkEnv/Parallel-v0", 0),
                                          ("ParkEnv/HighwayLotParked-v0", 3000)])
def test_the_expert_parks_a_steer_rate_limited_car(env_id: str, seed: int) -> None:
    """Bay seed 9 crashed before: the car drove off at once where the plan stands to turn
    the wheels, and the env's wheels lead a ramp the tracker commanded as a jump. The
    highway lot's car has no rate of its own and gets the env's default_steer_rate."""
    env = gym.make(env_id, steer_rate_limited=True, success_termination="none")
    policy = ExpertPolicy(env)
    obs, info = env.reset(seed=seed)
    rate = env.unwrapped.vehicle.max_steer_rate * env.unwrapped.config.policy_dt
    steer = env.unwrapped.steer
    for _ in range(300):
        obs, _, terminated, truncated, info = env.step(policy(obs))
        assert abs(env.unwrapped.steer - steer) <= rate + 1e-9  # the env's own limit
        steer = env.unwrapped.steer
        if terminated or truncated or (policy.done and abs(env.unwrapped.speed) < 0.05):
            break
    assert info["is_parked"] and not info["crashed"], policy.info
    assert policy.plan.model == "rate_limited" and policy.plan.limits.ok
    assert policy.info.replans == 0


def test_a_car_stopped_past_the_end_of_a_timed_plan_creeps_back() -> None:
    """The plan's clock at its end, where the plan stands (speed 0): the car stopped 5 cm
    past the goal creeps back and finishes (capped by the plan's speed it stood for good,
    in 137 of 200 ``HighwayLotParked-v0`` episodes with the rate limit)."""
    s = np.linspace(0.0, 0.8, 81)
    v = np.minimum(1.0, np.sqrt(2.0 * np.minimum(s, 0.8 - s)))  # 1 m/s^2 ramps, 1 m/s cruise
    t = np.concatenate([[0.0], np.cumsum(np.diff(s) / np.maximum(
        0.5 * (v[1:] + v[:-1]), 1e-3))])
    zeros = np.zeros_like(s)
    reference = Reference.from_samples(s, zeros, zeros, v, t=t, steer=zeros)
    tracker = TrackingController(reference, TPCAP_CAR, 0.2, steer_rate=0.5)
    assert tracker._timed
    x, speed = 0.85, 0.0
    for _ in range(50):
        cmd = tracker.command(VehicleState(x, 0.0, 0.0, speed, 0.0))
        if tracker.finished:
            break
        x += speed * 0.2 + 0.5 * cmd.acceleration * 0.04
        speed += cmd.acceleration * 0.2
    assert tracker.finished
    assert abs(x - 0.8) <= tracker.settings.goal_tolerance_m + 1e-3


def _straight_timed_reference(s: np.ndarray, v: np.ndarray) -> Reference:
    """A straight timed plan along +x with speeds ``v`` at arc lengths ``s`` (wheels
    straight)."""
    t = np.concatenate([[0.0], np.cumsum(np.diff(s) / np.maximum(
        0.5 * (v[1:] + v[:-1]), 1e-3))])
    zeros = np.zeros_like(s)
    return Reference.from_samples(s, zeros, zeros, v, t=t, steer=zeros)


def test_the_car_keeps_to_a_timed_plan_that_brakes_hard() -> None:
    """A plan braking from 4 m/s at 4 m/s^2 (the highway car may: 5 m/s^2): the clock is
    for the end of the step, so the car brakes with the plan. Bounded by the car's
    position at the step's start it asked for about the speed there and ran behind the
    plan's braking, into the stands where the plan turns its wheels."""
    car = HIGHWAY_CAR
    s = np.linspace(0.0, 2.0, 401)
    v = np.sqrt(2.0 * 4.0 * (2.0 - s))
    tracker = TrackingController(_straight_timed_reference(s, v), car, 0.2, steer_rate=0.5)
    x, speed, worst = 0.0, float(v[0]), 0.0
    for _ in range(30):
        if x < 1.9:
            worst = max(worst, speed - float(np.interp(x, s, v)))
        cmd = tracker.command(VehicleState(x, 0.0, 0.0, speed, 0.0))
        if tracker.finished:
            break
        x += speed * 0.2 + 0.5 * cmd.acceleration * 0.04
        speed += cmd.acceleration * 0.2
    assert worst < 0.1  # m/s over the plan's speed at the car's place (0.37 before)
    assert tracker.finished and abs(x - 2.0) <= 0.02


def _cusp_with_a_stand() -> Reference:
    """Reverse along -x from x = 1 to the cusp at the origin (wheels straight), stand
    there 1 s turning the wheels to 0.5 rad (creeping 10 um), then forward on the arc of
    that steering for 1 m."""
    def ramp(s: np.ndarray) -> np.ndarray:  # 1 m/s^2 up and down, at most 1 m/s
        return np.sqrt(2.0 * np.minimum(s, s[-1] - s)).clip(0.0, 1.0)

    def times(s: np.ndarray, t0: float) -> np.ndarray:
        v = ramp(s)
        return t0 + np.concatenate([[0.0], np.cumsum(np.diff(s) / np.maximum(
            0.5 * (v[1:] + v[:-1]), 1e-3))])

    s = np.linspace(0.0, 1.0, 101)
    stand = np.linspace(0.0, 1e-5, 11)[1:]
    t_back = times(s, 0.0)
    t_stand = t_back[-1] + np.linspace(0.0, 1.0, 11)[1:]
    on = np.concatenate([stand, 1e-5 + s[1:]])  # arc length along the forward arc
    k = math.tan(0.5) / TPCAP_CAR.wheelbase
    x = np.concatenate([1.0 - s, np.sin(k * on) / k])
    y = np.concatenate([np.zeros(101), (1.0 - np.cos(k * on)) / k])
    heading = np.concatenate([np.zeros(101), k * on])
    v = np.concatenate([-ramp(s), np.full(10, 1e-5), ramp(s)[1:]])
    t = np.concatenate([t_back, t_stand, times(s, t_stand[-1])[1:]])
    steer = np.concatenate([np.zeros(101), np.linspace(0.0, 0.5, 11)[1:], np.full(100, 0.5)])
    return Reference.from_samples(x, y, heading, v, t=t, steer=steer)


def test_a_car_stopped_short_of_a_cusp_turns_its_wheels_before_it_drives_on() -> None:
    """Stopped 4 cm short of the cusp (within the cusp tolerance), the car is 4 cm into
    the next segment by its place, past the plan's stand there; its wheels are not. It
    stands and turns them first (Parallel-v0 seed 3172 drove off with them straight)."""
    reference = _cusp_with_a_stand()
    assert len(reference.segments) == 2 and reference.segments[1].steer[0] < 0.1
    tracker = TrackingController(reference, TPCAP_CAR, 0.2, steer_rate=0.5)
    pose, speed, wheels = np.array([0.04, 0.0, 0.0]), 0.0, 0.0
    for step in range(40):
        kappa = math.tan(wheels) / TPCAP_CAR.wheelbase
        cmd = tracker.command(VehicleState(*pose, speed, kappa))
        assert tracker.segment_index == 1
        if abs(wheels - 0.5) > 0.1 + 1e-3:
            assert cmd.target_speed == 0.0 and cmd.acceleration == 0.0, step
        wheels += float(np.clip(cmd.steer - wheels, -0.1, 0.1))
        ds = speed * 0.2 + 0.5 * cmd.acceleration * 0.04
        pose = arc_step(pose, ds, math.tan(wheels) / TPCAP_CAR.wheelbase, 1.0)
        speed += cmd.acceleration * 0.2
    assert wheels == pytest.approx(0.5, abs=0.01)
    assert tracker.error.progress_m > 0.3 and abs(tracker.error.heading_rad) < 0.01


def test_a_car_whose_wheels_stay_off_by_noise_drives_on_after_its_wait() -> None:
    """Steering that keeps the wheels 0.15 rad short of the plan's (a bias, or noise) must
    not hold the car at a stand for good: it waits as long as the wheels need at the
    rate (5 steps of 0.1 rad) plus wheel_wait_slack_steps, then drives on."""
    reference = _cusp_with_a_stand()
    tracker = TrackingController(reference, TPCAP_CAR, 0.2, steer_rate=0.5)
    pose, speed, wheels = np.array([0.04, 0.0, 0.0]), 0.0, 0.0
    stood = None  # steps the car stood before it drove on
    for step in range(40):
        kappa = math.tan(wheels) / TPCAP_CAR.wheelbase
        cmd = tracker.command(VehicleState(*pose, speed, kappa))
        if stood is None and cmd.target_speed > 0.0:
            stood = step
        wheels += float(np.clip(cmd.steer - 0.15 - wheels, -0.1, 0.1))
        ds = speed * 0.2 + 0.5 * cmd.acceleration * 0.04
        pose = arc_step(pose, ds, math.tan(wheels) / TPCAP_CAR.wheelbase, 1.0)
        speed += cmd.acceleration * 0.2
    assert stood == 5 + TrackerSettings().wheel_wait_slack_steps
    assert tracker.error.progress_m > 0.9


def test_the_wheel_wait_slack_is_checked() -> None:
    with pytest.raises(ValueError, match="wheel_wait_slack_steps"):
        TrackerSettings(wheel_wait_slack_steps=-1)


@pytest.mark.parametrize("steer_rate, stops", [(None, False), (0.5, True)])
def test_only_rate_limited_wheels_are_waited_for(steer_rate, stops) -> None:
    """A timed plan cruising straight at 1 m/s, the wheels kicked 0.15 rad off the
    command every other step (steering noise). Wheels that reach any command within a
    step (no ``steer_rate``) are no reason to stop: the car drives on at the plan's
    speed. Wheels turning at 0.5 rad/s are 1.5 steps off, so the car stops for them.
    (Bay-v0 with action noise 0.1 stopped and went on every kick and ran out of time.)"""
    s = np.linspace(0.0, 6.0, 601)
    v = np.minimum(1.0, np.sqrt(2.0 * np.minimum(s, 6.0 - s)))
    tracker = TrackingController(_straight_timed_reference(s, v), TPCAP_CAR, 0.2,
                                 steer_rate=steer_rate)
    x, speed, wheels, stopped = 0.0, 0.0, 0.0, False
    for step in range(25):
        kappa = math.tan(wheels) / TPCAP_CAR.wheelbase
        cmd = tracker.command(VehicleState(x, 0.0, 0.0, speed, kappa))
        if 1.0 < x < 4.0 and cmd.target_speed == 0.0:
            stopped = True
        wheels = cmd.steer + (0.15 if step % 2 else 0.0)
        x += speed * 0.2 + 0.5 * cmd.acceleration * 0.04
        speed += cmd.acceleration * 0.2
    assert stopped == stops
    if not stops:
        assert x > 4.0
