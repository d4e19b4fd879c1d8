"""The limit check of dense trajectories (planner.limits)."""

import numpy as np

from park_env.vehicle import TPCAP_CAR
from planner.limits import check_limits


def test_within_limits_passes():
    t = np.linspace(0.0, 4.0, 41)
    v = np.minimum(t, 2.0) * 1.0  # 1 m/s^2 up to 2 m/s
    steer = 0.4 * np.sin(t)  # rate at most 0.4 rad/s
    report = check_limits(t, v, steer, TPCAP_CAR)
    assert report.ok, report
    assert abs(report.max_acceleration - 1.0) < 1e-9
    assert report.max_steer_rate <= 0.4 + 1e-9


def test_each_limit_is_named_when_exceeded():
    t = np.linspace(0.0, 1.0, 11)
    report = check_limits(t, 3.0 * t, 0.8 * t, TPCAP_CAR)
    assert set(report.violations) == {"max_speed", "max_acceleration", "max_steer",
                                      "max_steer_rate"}


def test_steering_jump_at_one_instant_is_an_infinite_rate():
    t = np.array([0.0, 1.0, 1.0, 2.0])
    report = check_limits(t, np.zeros(4), np.array([0.0, 0.0, 0.3, 0.3]), TPCAP_CAR)
    assert report.max_steer_rate == np.inf
    assert report.violations == ("max_steer_rate",)


def test_unlimited_steer_rate_is_never_a_violation():
    from park_env.vehicle import HIGHWAY_CAR

    t = np.array([0.0, 1.0, 1.0, 2.0])
    report = check_limits(t, np.zeros(4), np.array([0.0, 0.0, 0.3, 0.3]), HIGHWAY_CAR)
    assert report.ok
