"""Tests of the expert's margin rule (agents.expert.margin) and of the expert keeping it."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import park_env  # noqa: F401  (registers the ids)
from agents.expert.margin import (
    ErrorBound,
    MarginSettings,
    body_deviation,
    body_reach,
    choose,
    planner_margin,
    speed_envelope,
)
from agents.expert.policy import ExpertPolicy, ExpertSettings
from park_env.vehicle import TPCAP_CAR

BOUND = ErrorBound(at_rest_m=0.05, per_speed_s=0.02)  # 0.05 m + 0.02 m per m/s


def test_error_bound_and_its_speed_limit() -> None:
    assert BOUND.at(2.0) == pytest.approx(0.09) and BOUND.at(-2.0) == pytest.approx(0.09)
    assert BOUND.speed_limit(0.09) == pytest.approx(2.0)
    assert BOUND.speed_limit(0.04) == 0.0  # not even at rest
    assert ErrorBound(0.05, 0.0).speed_limit(0.06) == math.inf


@pytest.mark.parametrize("clearance, speed, cap, margin", [
    (0.20, 2.0, 2.0, None),     # enough clearance: drive at the planned speed
    (0.09, 2.0, 2.0, None),     # exactly the bound
    (0.07, 2.0, 1.0, None),     # slow down to the speed whose bound is the clearance
    (0.055, 2.0, 0.25, 0.09),   # not even creeping (bound 0.055 at 0.25 m/s): replan
    (0.0018, 4.0, 0.25, 0.13),  # the millimetre plan at 4 m/s: replan with 0.13 m
    (0.03, 0.1, 0.1, 0.052),    # a crawl already: replan, the cap stays the crawl
])
def test_choose_slows_down_or_asks_for_margin(clearance, speed, cap, margin) -> None:
    choice = choose(clearance, speed, BOUND, min_speed=0.25)
    assert choice.speed_cap == pytest.approx(cap)
    if margin is None:
        assert choice.replan_margin_m is None
    else:
        assert choice.replan_margin_m == pytest.approx(margin)


def test_choose_never_drives_a_millimetre_plan_at_speed() -> None:
    for speed in (1.0, 2.0, 4.0):
        choice = choose(0.0018, speed, MarginSettings().bound(), MarginSettings().min_speed)
        assert choice.replan_margin_m is not None and choice.replan_margin_m > 0.02
        assert choice.speed_cap <= MarginSettings().min_speed


def test_the_bound_grows_with_the_deviation_seen() -> None:
    rule = MarginSettings(error_at_rest_m=0.02, observed_factor=1.5)
    assert rule.bound(0.0).at_rest_m == 0.02
    assert rule.bound(0.1).at_rest_m == pytest.approx(0.15)
    assert rule.bound(0.1).per_speed_s == rule.error_per_speed_s


def test_speed_envelope_brakes_in_time_for_a_tight_point() -> None:
    s = np.linspace(0.0, 10.0, 201)
    clearance = np.full_like(s, 1.0)
    clearance[150] = 0.06  # a tight point at 7.5 m: speed limit 0.5 m/s there
    env = speed_envelope(s, clearance, cruise=2.0, bound=BOUND, min_speed=0.25,
                         deceleration=0.5)
    assert env[150] == pytest.approx(0.5)
    assert env[0] == pytest.approx(2.0) and env[-1] == pytest.approx(2.0)
    # from every earlier point, braking at 0.5 m/s^2 reaches 0.5 m/s at the tight point
    before = s < 7.5
    assert np.all(env[before] ** 2 <= 0.5 ** 2 + 2 * 0.5 * (7.5 - s[before]) + 1e-9)
    assert env[140] < 2.0  # it starts braking before the point
    # a point no speed makes safe is crept past
    clearance[150] = 0.01
    env = speed_envelope(s, clearance, 2.0, BOUND, 0.25, 0.5)
    assert env[150] == pytest.approx(0.25)


def test_speed_envelope_refuses_bad_input() -> None:
    with pytest.raises(ValueError, match="one length"):
        speed_envelope(np.zeros(3), np.zeros(4), 1.0, BOUND, 0.2, 0.5)
    with pytest.raises(ValueError, match="deceleration"):
        speed_envelope(np.zeros(3), np.zeros(3), 1.0, BOUND, 0.2, 0.0)


def test_planner_margin_stays_below_the_endpoints_clearance() -> None:
    rule = MarginSettings(max_margin_m=0.3, endpoint_share=0.8)
    assert planner_margin(0.1, 1.0, rule) == pytest.approx(0.1)
    assert planner_margin(0.5, 1.0, rule) == pytest.approx(0.3)
    assert planner_margin(0.2, 0.1, rule) == pytest.approx(0.08)


def test_body_deviation_counts_the_heading_error_at_the_far_corner() -> None:
    reach = body_reach(TPCAP_CAR)
    front = TPCAP_CAR.wheelbase + TPCAP_CAR.front_overhang
    assert reach == pytest.approx(math.hypot(front, TPCAP_CAR.width / 2))
    assert body_deviation(-0.1, 0.01, reach) == pytest.approx(0.1 + 0.01 * reach)


def test_margin_settings_refuse_bad_values_and_come_from_a_dict() -> None:
    with pytest.raises(ValueError, match="min_speed"):
        MarginSettings(min_speed=0.0)
    with pytest.raises(ValueError, match="endpoint_share"):
        MarginSettings(endpoint_share=1.5)
    settings = ExpertSettings(margin={"error_at_rest_m": 0.05})  # type: ignore[arg-type]
    assert settings.margin == MarginSettings(error_at_rest_m=0.05)


def _top_speed(settings: ExpertSettings) -> tuple[float, bool]:
    env = gym.make("ParkEnv/PaperReverse-v0", randomize=False, success_termination="none")
    policy = ExpertPolicy(env, settings=settings)
    obs, _ = env.reset(seed=0)
    top = 0.0
    for _ in range(400):
        obs, _, terminated, truncated, info = env.step(policy(obs))
        top = max(top, abs(env.unwrapped.speed))
        if terminated or truncated or (policy.done and abs(info["speed"]) < 0.01):
            break
    return top, bool(info["is_parked"])


def test_the_expert_creeps_where_the_bound_leaves_no_clearance() -> None:
    free, parked = _top_speed(ExpertSettings(keep_margin=False))
    assert parked and free > 0.5
    # a bound of 2 m at rest: no point of any plan keeps it, so the car creeps everywhere
    creep = MarginSettings(error_at_rest_m=2.0, min_speed=0.2)
    top, parked = _top_speed(ExpertSettings(margin=creep))
    assert parked and top <= 0.2 + 1e-9


def test_steering_noise_sees_noise_but_neither_nominal_actuator() -> None:
    from agents.expert.margin import SteeringNoise

    noise = SteeringNoise(TPCAP_CAR, dt=0.2)
    assert noise.rms == 0.0
    noise.record(0.0, 0.3, 0.3)  # applied at once
    noise.record(0.0, 0.3, 0.1)  # rate-limited: 0.5 rad/s for 0.2 s
    noise.record(0.0, 2.0, TPCAP_CAR.max_steer)  # a command beyond the limit, clipped
    assert noise.samples == 3 and noise.rms == pytest.approx(0.0, abs=1e-12)
    rng = np.random.default_rng(0)
    for _ in range(500):
        noise.record(0.0, 0.0, float(rng.normal(0.0, 0.07)))
    assert noise.rms == pytest.approx(0.07 / TPCAP_CAR.wheelbase, rel=0.1)
    # and the bound follows: about 8 m^2 x 0.025 1/m = 0.2 m at rest
    assert MarginSettings().bound(0.0, noise.rms).at_rest_m == pytest.approx(0.2, rel=0.1)


def _curvature_margins(noise: float) -> list[float]:
    """The curvature margins of the plans made in 15 steps of Bay-v0 seed 7019 with
    Gaussian action noise ``noise`` (the base margin where a plan did not raise it)."""
    from agents.common.perturbations import Perturbations, make_perturbed_env

    env = make_perturbed_env("ParkEnv/Bay-v0", None, Perturbations(action_noise=noise))
    policy = ExpertPolicy(env)
    obs, _ = env.reset(seed=7019)
    for _ in range(15):
        obs, *_ = env.step(policy(obs))
    base = policy.settings.curvature_margin
    return [float(record.changes.get("curvature_margin", base)) for record in policy.info.plans]


def test_noisy_steering_makes_the_expert_replan_with_a_larger_curvature_margin() -> None:
    """Steering noise clipped at full lock bends the car less than commanded: the expert
    replans withholding the noise's RMS curvature too (Bay-v0 seed 7019 with action noise
    0.1 crashed on a full-lock arc whose error the saturated tracker could not correct)."""
    clean = _curvature_margins(0.0)
    assert clean and all(m == ExpertSettings().curvature_margin for m in clean)
    noisy = _curvature_margins(0.1)
    assert max(noisy) > ExpertSettings().curvature_margin + ExpertSettings().noise_replan_step
    assert max(noisy) < 0.3  # about 0.08 + 0.025 1/m / 0.33 1/m


def test_the_noise_curvature_share_is_checked() -> None:
    with pytest.raises(ValueError, match="noise_curvature_share"):
        ExpertSettings(noise_curvature_share=-1.0)
