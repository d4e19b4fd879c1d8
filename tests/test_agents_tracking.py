"""Tests of the tracking controller (agents.tracking) in park_env."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import rsplan

import park_env  # noqa: F401  (registers the ids)
from agents.expert.adapters import ParkEnvAdapter
from agents.expert.tracking import (
    LATERAL_LAWS,
    Reference,
    TrackerSettings,
    TrackingController,
    VehicleState,
)
from park_env.scenario import Scenario
from park_env.vehicle import HIGHWAY_CAR, TPCAP_CAR, Vehicle


def open_env(start, goal, vehicle: Vehicle = TPCAP_CAR, steps: int = 600):
    """A park_env env on an empty 100 m box; returns (env, adapter)."""
    scenario = Scenario(start=tuple(start), goal=tuple(goal), vehicle=vehicle,
                        bounds=(-50.0, -50.0, 50.0, 50.0), name="open")
    env = gym.make("ParkEnv/Scenario-v0", scenario=scenario, max_episode_steps=steps,
                   success_termination="none")
    env.reset(seed=0)
    return env, ParkEnvAdapter(env)


def drive(env, adapter, controller: TrackingController, steps: int = 600):
    """Run the controller to the end; return (info, lateral errors, speeds, segments)."""
    lateral, speeds, segments = [], [], []
    info = {}
    for _ in range(steps):
        cmd = controller.command(adapter.state())
        lateral.append(controller.error.lateral_m)
        segments.append(controller.error.segment)
        _, _, terminated, truncated, info = env.step(adapter.action(cmd.acceleration, cmd.steer))
        speeds.append(info["speed"])
        if terminated or truncated or (controller.finished and abs(info["speed"]) < 1e-3):
            break
    return info, np.array(lateral), np.array(speeds), np.array(segments)


def rs_reference(start, goal, radius: float, speed: float) -> Reference:
    """The exact shortest Reeds-Shepp path as a reference (rsplan waypoints)."""
    path = rsplan.path(tuple(start), tuple(goal), radius, 0.0, 0.02, length_tolerance=0.0)
    points = path.waypoints()
    return Reference.from_samples(
        [p.x for p in points], [p.y for p in points], [p.yaw for p in points],
        [p.driving_direction * speed for p in points],
    )


# ---------------------------------------------------------------------------- reference
def test_reference_splits_at_cusps() -> None:
    ref = Reference.from_arcs((0.0, 0.0, 0.0), [(2.0, 0.0), (-3.0, 0.2), (1.0, -0.1)])
    assert [seg.direction for seg in ref.segments] == [1, -1, 1]
    assert ref.cusps == 2
    assert [seg.length for seg in ref.segments] == pytest.approx([2.0, 3.0, 1.0], abs=1e-4)
    assert ref.length == pytest.approx(6.0, abs=1e-4)
    # Curvature and heading agree: heading' = direction * curvature per metre.
    seg = ref.segments[1]
    slope = np.diff(seg.heading) / np.diff(seg.s)
    assert np.allclose(slope, seg.direction * 0.2, atol=1e-9)
    # The segments join: each starts where the previous one ends.
    for a, b in zip(ref.segments, ref.segments[1:], strict=False):
        assert np.allclose(a.end_pose, [b.x[0], b.y[0], b.heading[0]])


def test_reference_from_rsplan_matches_its_gear_pattern() -> None:
    path = rsplan.path((0.0, 0.0, 0.0), (0.0, 3.0, 0.0), 3.3, 0.0, 0.02, length_tolerance=0.0)
    ref = rs_reference((0.0, 0.0, 0.0), (0.0, 3.0, 0.0), 3.3, 1.0)
    assert ref.cusps == path.number_of_cusp_points
    assert ref.length == pytest.approx(path.total_length, rel=1e-3)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(x=[0.0], y=[0.0], heading=[0.0], v=[1.0]), ">= 2 samples"),
        (dict(x=[0.0, math.nan], y=[0.0, 0.0], heading=[0.0, 0.0], v=[1.0, 1.0]), "NaN"),
        (dict(x=[1.0, 1.0], y=[2.0, 2.0], heading=[0.0, 0.0], v=[0.0, 0.0]), "does not move"),
        (dict(x=[0.0, 1.0], y=[0.0, 0.0], heading=[0.0, 0.0], v=[1.0, 1.0],
              curvature=[0.0]), "one value per sample"),
    ],
)
def test_reference_rejects_bad_samples(kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        Reference.from_samples(**kwargs)


@pytest.mark.parametrize(
    "changes, match",
    [
        (dict(lateral_law="stanley"), "lateral_law"),
        (dict(bandwidth=0.0), "bandwidth"),
        (dict(speed_fraction=1.5), "<= 1"),
        (dict(damping=0.5), "damping"),
    ],
)
def test_tracker_settings_validate(changes, match) -> None:
    with pytest.raises(ValueError, match=match):
        TrackerSettings(**changes)


def test_controller_rejects_bad_dt() -> None:
    ref = Reference.from_arcs((0.0, 0.0, 0.0), [(1.0, 0.0)])
    with pytest.raises(ValueError, match="dt"):
        TrackingController(ref, TPCAP_CAR, 0.0)


# ---------------------------------------------------------------------------- tracking
def test_tracks_a_known_arc_and_stops_on_its_end() -> None:
    """A quarter circle of radius 5 m (TPCAP car) from rest to rest."""
    radius = 5.0
    ref = Reference.from_arcs((0.0, 0.0, 0.0), [(radius * math.pi / 2, 1.0 / radius)],
                              speed=TPCAP_CAR.max_speed)
    env, adapter = open_env((0.0, 0.0, 0.0), ref.goal)
    controller = TrackingController(ref, TPCAP_CAR, adapter.dt)
    info, lateral, speeds, _ = drive(env, adapter, controller)
    assert controller.finished
    assert info["is_parked"]
    assert info["position_error_m"] < 0.02
    assert math.degrees(info["heading_error_rad"]) < 0.5
    assert np.max(np.abs(lateral)) < 0.02
    assert np.max(np.abs(speeds)) <= 0.8 * TPCAP_CAR.max_speed + 1e-9
    # The speed never changes faster than the car can.
    accel = np.diff(np.concatenate([[0.0], speeds])) / adapter.dt
    assert np.max(np.abs(accel)) <= TPCAP_CAR.max_acceleration + 1e-9


@pytest.mark.parametrize("law", LATERAL_LAWS)
def test_corrects_an_initial_offset_forward_and_reverse(law: str) -> None:
    """Start 0.3 m beside and 5 deg off a straight-then-arc path, forward and reverse."""
    radius = 5.0
    for direction in (1, -1):
        arcs = [(direction * 8.0, 0.0), (direction * radius * math.pi / 2, 1.0 / radius),
                (direction * 6.0, 0.0)]
        ref = Reference.from_arcs((0.0, 0.0, 0.0), arcs, speed=TPCAP_CAR.max_speed)
        env, adapter = open_env((0.0, 0.3, math.radians(5.0)), ref.goal)
        controller = TrackingController(ref, TPCAP_CAR, adapter.dt,
                                        TrackerSettings(lateral_law=law))
        info, lateral, _, _ = drive(env, adapter, controller)
        assert controller.finished, (law, direction)
        assert abs(lateral[0]) == pytest.approx(0.3, abs=1e-6)
        tolerance = 0.1 if law == "pure_pursuit" else 0.03
        assert abs(lateral[-1]) < tolerance, (law, direction, lateral[-1])
        assert info["position_error_m"] < 0.1


def test_tracks_a_reeds_shepp_cusp_manoeuvre() -> None:
    """A sideways shift of 3 m: the shortest Reeds-Shepp path has cusps."""
    car = TPCAP_CAR
    start, goal = (0.0, 0.0, 0.0), (0.0, 3.0, 0.0)
    ref = rs_reference(start, goal, car.min_turning_radius, car.max_speed)
    assert ref.cusps >= 1
    env, adapter = open_env(start, goal)
    controller = TrackingController(ref, car, adapter.dt)
    info, lateral, speeds, segments = drive(env, adapter, controller)
    assert controller.finished
    assert info["is_parked"], info
    assert not info["crashed"]
    assert np.max(np.abs(lateral)) < 0.05
    # Every segment was driven, in its own gear, stopping at each cusp.
    assert segments[-1] == len(ref.segments) - 1
    for k, seg in enumerate(ref.segments):
        moving = speeds[(segments == k) & (np.abs(speeds) > 0.05)]
        assert len(moving) > 0 and np.all(np.sign(moving) == seg.direction), k
    for k in range(1, len(ref.segments)):
        first = int(np.argmax(segments == k))
        assert abs(speeds[first - 1]) < 0.02  # stopped before the gear change


def test_tracks_a_reverse_in_manoeuvre_with_the_highway_car() -> None:
    """A reverse-in parking move of the 5 m highway car: forward, cusp, reverse."""
    car = HIGHWAY_CAR
    arcs = [(6.0, 0.0), (-car.min_turning_radius * 1.2 * math.pi / 2,
                         -1.0 / (1.2 * car.min_turning_radius)), (-3.0, 0.0)]
    ref = Reference.from_arcs((0.0, 0.0, 0.0), arcs, speed=car.max_speed)
    env, adapter = open_env((0.0, 0.0, 0.0), ref.goal, vehicle=car)
    controller = TrackingController(ref, car, adapter.dt)
    info, lateral, _, _ = drive(env, adapter, controller)
    assert info["is_parked"], info
    assert np.max(np.abs(lateral)) < 0.05


def test_hold_after_finishing() -> None:
    ref = Reference.from_arcs((0.0, 0.0, 0.0), [(1.0, 0.0)], speed=1.0)
    controller = TrackingController(ref, TPCAP_CAR, 0.2)
    cmd = controller.command(VehicleState(1.0, 0.0, 0.0, 0.0))
    assert controller.finished and cmd.finished
    assert cmd.acceleration == 0.0
    cmd = controller.command(VehicleState(1.0, 0.0, 0.0, 0.1))  # rolling: brake
    assert cmd.acceleration == pytest.approx(-0.5)
