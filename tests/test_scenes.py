"""Built-in scenes: defaults and seeded draws are valid, reproducible and varied."""

from __future__ import annotations

import math

import numpy as np
import pytest

from park_env.geometry import CollisionChecker
from park_env.kinematics import footprint_corners
from park_env.scenario import Scenario, ScenarioError
from park_env.scenes import (
    HIGHWAY_BOUNDS,
    HIGHWAY_SPOTS,
    MAX_TRIES,
    SCENES,
    SceneSpec,
    _draw,
    highway_pose_to_rear,
    make_scene,
)
from park_env.vehicle import HIGHWAY_CAR, PAPER_CAR, TPCAP_CAR

NAMES = list(SCENES)
EXPECTED = {"paper_reverse", "paper_parallel", "bay", "parallel", "highway_lot",
            "highway_lot_parked", "lot"}


def test_scene_names_and_specs() -> None:
    assert set(NAMES) == EXPECTED
    for name, spec in SCENES.items():
        assert isinstance(spec, SceneSpec)
        assert spec.name == name and spec.description
    with pytest.raises(TypeError):
        SCENES["new"] = SCENES["bay"]  # type: ignore[index]


@pytest.mark.parametrize("name", NAMES)
def test_default_and_seeded_draws_validate(name: str) -> None:
    default = SCENES[name].make(None)
    assert default.validate() is default
    assert default.name == name
    assert make_scene(name) == default
    for seed in range(20):
        scenario = make_scene(name, seed)
        assert isinstance(scenario, Scenario)
        scenario.validate()
        assert scenario.name == name


@pytest.mark.parametrize("name", NAMES)
def test_same_seed_same_scenario_different_seeds_differ(name: str) -> None:
    assert make_scene(name, 7) == make_scene(name, 7)
    assert make_scene(name, 7) == SCENES[name].make(np.random.default_rng(7))
    starts = {make_scene(name, seed).start for seed in range(10)}
    assert len(starts) == 10
    assert make_scene(name, 1) != make_scene(name, 2)


def test_unknown_name_and_bad_rng() -> None:
    with pytest.raises(ValueError, match="paper_reverse") as info:
        make_scene("nowhere")
    assert "nowhere" in str(info.value)
    with pytest.raises(TypeError):
        SCENES["bay"].make(3)  # type: ignore[arg-type]


def test_generators_give_up_after_bounded_tries() -> None:
    blocked = Scenario(start=(0.0, 0.0, 0.0), goal=(1.0, 0.0, 0.0), vehicle=PAPER_CAR,
                       bounds=(5.0, 5.0, 6.0, 6.0), collision_model="point")
    calls = []

    def build(rng: np.random.Generator) -> Scenario:
        calls.append(rng.uniform())
        return blocked

    with pytest.raises(ScenarioError, match="no valid draw") as info:
        _draw(build, np.random.default_rng(0), "blocked")
    assert info.value.field == "start"
    assert len(calls) == MAX_TRIES


# ---------------------------------------------------------------------------- geometry
def test_paper_reverse_geometry() -> None:
    scenario = make_scene("paper_reverse")
    assert scenario.vehicle == PAPER_CAR and scenario.collision_model == "point"
    assert scenario.bounds == (-8.0, 0.0, 8.0, 5.0)
    assert scenario.goal == (0.0, 1.0, math.pi / 2)
    assert scenario.start == (-3.0, 4.0, 0.0)
    assert scenario.obstacles == (
        ((-8.0, 0.0), (-1.0, 0.0), (-1.0, 2.0), (-8.0, 2.0)),
        ((1.0, 0.0), (8.0, 0.0), (8.0, 2.0), (1.0, 2.0)),
    )
    for seed in range(200):
        x, y, h = make_scene("paper_reverse", seed).start
        assert -4 <= x <= 4 and 3 <= y <= 4.5 and -math.pi <= h < math.pi
        degrees = math.degrees(h) % 360
        assert degrees <= 60 + 1e-9 or degrees >= 300 - 1e-9 or 150 - 1e-9 <= degrees <= 210 + 1e-9


def test_paper_parallel_geometry() -> None:
    scenario = make_scene("paper_parallel")
    assert scenario.bounds == (-10.0, 0.0, 10.0, 6.0)
    assert scenario.goal == (-1.0, 1.0, 0.0) and scenario.start == (3.0, 3.5, 0.0)
    gap = scenario.obstacles[1][0][0] - scenario.obstacles[0][1][0]
    assert gap == pytest.approx(5.0)
    for seed in range(50):
        x, y, h = make_scene("paper_parallel", seed).start
        assert 0 <= x <= 5 and 3 <= y <= 4.5 and abs(h) <= math.radians(15) + 1e-12


def test_bay_geometry() -> None:
    scenario = make_scene("bay")
    assert scenario.vehicle == TPCAP_CAR and scenario.collision_model == "footprint"
    assert scenario.bounds == (-15.0, 0.0, 15.0, 12.5)
    assert scenario.start == (-4.0, 9.0, 0.0)
    assert scenario.goal == pytest.approx((0.0, 0.4 + TPCAP_CAR.rear_overhang, math.pi / 2))
    body = footprint_corners(TPCAP_CAR, np.array(scenario.goal))
    assert body[:, 1].min() == pytest.approx(0.4) and body[:, 1].max() < 5.5  # in the bay
    assert np.all(np.abs(body[:, 0]) < 1.4)
    centres = sorted(np.mean(np.array(p), axis=0)[0] for p in scenario.obstacles)
    assert centres == pytest.approx([-2.8, 2.8])
    for seed in range(30):
        draw = make_scene("bay", seed)
        width = draw.extras["bay_width"]
        assert 2.6 <= width <= 3.0 and abs(draw.goal[0]) <= 0.05
        xs = sorted(np.mean(np.array(p), axis=0)[0] for p in draw.obstacles)
        ks = [round(x / width) for x in xs]
        assert -1 in ks and 1 in ks and 0 not in ks
        assert all(abs(x - k * width) < 1e-9 for x, k in zip(xs, ks, strict=True))
        assert all(abs(x) + 0.95 <= 15.0 + 1e-9 for x in xs)
        x, y, h = draw.start
        assert -7 <= x <= 7 and 8 <= y <= 10
        assert min(abs(h), abs(abs(h) - math.pi)) <= math.radians(15) + 1e-9
    counts = {len(make_scene("bay", seed).obstacles) for seed in range(30)}
    assert len(counts) > 3  # further bays are occupied at random


def test_parallel_geometry() -> None:
    scenario = make_scene("parallel")
    length = TPCAP_CAR.length
    gap = 1.5 * length
    assert scenario.bounds == (-15.0, 0.0, 15.0, 7.0)
    assert scenario.start == pytest.approx((gap / 2 + 1.0, 4.0, 0.0))
    body = footprint_corners(TPCAP_CAR, np.array(scenario.goal))
    np.testing.assert_allclose(body[:, 0].min() + body[:, 0].max(), 0.0, atol=1e-12)  # centred
    assert body[:, 1].min() == pytest.approx(0.3)
    rear_car, front_car = (np.array(p) for p in scenario.obstacles)
    assert rear_car[:, 0].max() == pytest.approx(-gap / 2)
    assert front_car[:, 0].min() == pytest.approx(gap / 2)
    assert front_car[:, 0].max() - front_car[:, 0].min() == pytest.approx(4.7)
    for seed in range(30):
        draw = make_scene("parallel", seed)
        gap = draw.extras["gap"]
        assert 1.35 * length <= gap <= 1.6 * length
        x, y, h = draw.start
        assert gap / 2 - 1 <= x <= gap / 2 + 3 and 3.5 <= y <= 4.8
        assert abs(h) <= math.radians(10) + 1e-12


# ---------------------------------------------------------------------------- highway lot
def test_highway_lot_layout() -> None:
    scenario = make_scene("highway_lot")
    assert scenario.vehicle == HIGHWAY_CAR and scenario.collision_model == "footprint"
    assert scenario.bounds == HIGHWAY_BOUNDS
    assert len(scenario.obstacles) == 4  # walls only
    assert scenario.start == (-2.5, 0.0, 0.0)  # centre (0, 0), heading 0
    assert len(HIGHWAY_SPOTS) == 28
    xs = sorted({x for x, _, _ in HIGHWAY_SPOTS})
    assert xs == [float(x) for x in range(-26, 27, 4)]
    goal_centres = set()
    for seed in range(40):
        draw = make_scene("highway_lot", seed)
        centre = draw.goal[0], draw.goal[1] + 2.5 * math.sin(draw.goal[2])
        assert (centre[0], centre[1], draw.goal[2]) in HIGHWAY_SPOTS  # nose in
        goal_centres.add(centre)
        np.testing.assert_allclose(
            np.array(draw.start[:2]) + 2.5 * np.array([math.cos(draw.start[2]),
                                                       math.sin(draw.start[2])]),
            [0.0, 0.0], atol=1e-12,
        )
    assert len(goal_centres) > 10


def test_highway_lot_parked_cars() -> None:
    default = make_scene("highway_lot_parked")
    assert default == make_scene("highway_lot_parked")
    for scenario in [default] + [make_scene("highway_lot_parked", s) for s in range(10)]:
        cars = [np.array(p) for p in scenario.obstacles[4:]]
        assert len(cars) == 10
        centres = {tuple(c.mean(axis=0)) for c in cars}
        spot_centres = {(x, y) for x, y, _ in HIGHWAY_SPOTS}
        assert centres <= spot_centres and len(centres) == 10
        for car in cars:
            assert np.ptp(car, axis=0) == pytest.approx([2.0, 5.0])
        goal_body = footprint_corners(HIGHWAY_CAR, np.array(scenario.goal)).mean(axis=0)
        assert tuple(np.round(goal_body, 9)) not in centres
        assert not CollisionChecker(scenario).collides(np.array([scenario.goal]))[0]


def test_highway_lot_matches_highway_env() -> None:
    """A draw from default_rng(seed) is highway-env's reset(seed=seed) episode."""
    gym = pytest.importorskip("gymnasium")
    highway_env = pytest.importorskip("highway_env")
    gym.register_envs(highway_env)
    for env_id, scene in (("parking-v0", "highway_lot"), ("parking-parked-v0",
                                                          "highway_lot_parked")):
        env = gym.make(env_id)
        try:
            for seed in range(5):
                env.reset(seed=seed)
                ego = env.unwrapped.controlled_vehicles[0]
                ours = make_scene(scene, seed)
                start = highway_pose_to_rear(*ego.position, ego.heading)
                np.testing.assert_allclose(ours.start[:2], start[:2], atol=1e-9)
                assert math.remainder(ours.start[2] - start[2], 2 * math.pi) == pytest.approx(0)
                goal = highway_pose_to_rear(*ego.goal.position, ego.goal.heading)
                np.testing.assert_allclose(ours.goal, goal, atol=1e-9)
                theirs = sorted(
                    tuple(np.round(v.position, 9)) for v in env.unwrapped.road.vehicles
                    if v is not ego
                )
                mine = sorted(tuple(np.round(np.mean(p, axis=0), 9)) for p in ours.obstacles[4:])
                assert mine == theirs
        finally:
            env.close()
