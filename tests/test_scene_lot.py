"""The ``lot`` scene family and its Gymnasium id ``ParkEnv/Lot-v0``."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import shapely

import park_env  # noqa: F401  (registers the ids)
from park_env.envs import SCENE_OF_ID
from park_env.geometry import CollisionChecker
from park_env.kinematics import footprint
from park_env.scenario import Scenario
from park_env.scenes import (
    LOT_DEFAULT_LAYOUT,
    LOT_PARKED_MARGIN,
    LOT_START_CLEARANCE,
    SCENES,
    LotLayout,
    make_scene,
)
from park_env.vehicle import TPCAP_CAR

SEEDS = range(200)


@pytest.fixture(scope="module")
def lots() -> list[Scenario]:
    return [make_scene("lot", seed) for seed in SEEDS]


def layout_of(scenario: Scenario) -> LotLayout:
    extras = scenario.extras
    return LotLayout(
        bay_width=extras["bay_width"], bay_depth=extras["bay_depth"],
        aisle_width=extras["aisle_width"], rows=extras["rows"],
        groups=extras["bays_per_row"] // extras["bays_per_group"],
        bays_per_group=extras["bays_per_group"], pillar_size=extras["pillar_size"],
        end_lane=extras["end_lane"],
    )


def bay_box(layout: LotLayout, bay: int) -> shapely.Polygon:
    row, index = divmod(bay, layout.bays_per_row)
    x, y = layout.bay_centre(row, index)
    return shapely.box(x - layout.bay_width / 2, y - layout.bay_depth / 2,
                       x + layout.bay_width / 2, y + layout.bay_depth / 2)


def test_lot_is_registered_with_an_env_id() -> None:
    assert "lot" in SCENES and SCENES["lot"].description
    assert SCENE_OF_ID["ParkEnv/Lot-v0"] == "lot"
    assert "ParkEnv/Lot-v0" in gym.registry


def test_default_instance_is_fixed() -> None:
    scenario = make_scene("lot")
    assert scenario == SCENES["lot"].make(None) == make_scene("lot")
    layout = LOT_DEFAULT_LAYOUT
    assert layout_of(scenario) == layout
    assert scenario.vehicle == TPCAP_CAR and scenario.collision_model == "footprint"
    assert scenario.bounds == pytest.approx((-6.0, 0.0, 30.3, 17.6))
    goal_x = 2 * layout.strip_width + 5.5 * 2.7
    assert scenario.goal == pytest.approx((goal_x, 5.3 / 2 - TPCAP_CAR.centre_offset,
                                           math.pi / 2))
    assert scenario.start == pytest.approx((goal_x - 10.0, 5.3 + 3.5, 0.0))
    assert scenario.extras["parked"] == 12 and scenario.extras["occupancy"] == 0.75
    assert scenario.extras["goal_bay"] == 5 and scenario.extras["reversed_in"] is True
    assert len(scenario.obstacles) == 6 + 12  # pillars, then parked cars


def test_same_seed_same_lot_and_seeds_differ() -> None:
    assert make_scene("lot", 3) == make_scene("lot", 3)
    assert make_scene("lot", 3) == SCENES["lot"].make(np.random.default_rng(3))
    assert make_scene("lot", 3) != make_scene("lot", 4)


def test_200_seeds_validate_with_clear_start_and_goal(lots: list[Scenario]) -> None:
    for seed, scenario in zip(SEEDS, lots, strict=True):
        assert scenario.validate() is scenario and scenario.name == "lot"
        checker = CollisionChecker(scenario)
        poses = np.array([scenario.start, scenario.goal])
        assert not checker.collides(poses).any(), f"seed {seed}"
        assert checker.clearance(poses[:1])[0] >= LOT_START_CLEARANCE - 1e-9, f"seed {seed}"
        distance = math.dist(scenario.start[:2], scenario.goal[:2])
        assert 8.0 <= distance <= 30.0, f"seed {seed}: {distance} m"
        assert -math.pi <= scenario.start[2] < math.pi


def test_start_lies_in_the_aisle_or_an_end_lane(lots: list[Scenario]) -> None:
    for scenario in lots:
        layout = layout_of(scenario)
        x, y, _ = scenario.start
        low, high = layout.aisle
        assert low <= y <= high or x <= 0.0 or x >= layout.row_length


def test_start_headings_cover_every_quadrant(lots: list[Scenario]) -> None:
    quadrants = [int((s.start[2] + math.pi) // (math.pi / 2)) for s in lots]
    counts = np.bincount(quadrants, minlength=4)
    assert len(counts) == 4 and counts.min() >= 25  # about 50 each of 200


def test_parameters_stay_in_their_ranges(lots: list[Scenario]) -> None:
    for scenario in lots:
        extras = scenario.extras
        assert 2.5 <= extras["bay_width"] <= 3.0 and 5.0 <= extras["bay_depth"] <= 5.5
        assert 6.0 <= extras["aisle_width"] <= 8.0 and 6.0 <= extras["end_lane"] <= 8.0
        assert 0.5 <= extras["pillar_size"] <= 0.8
        assert extras["rows"] in (1, 2) and extras["bays_per_group"] in (3, 4)
        bays = extras["rows"] * extras["bays_per_row"]
        assert 0.6 <= extras["occupancy"] <= 0.9
        assert extras["occupancy"] == extras["parked"] / bays
        assert len(scenario.obstacles) == extras["pillars"] + extras["parked"]
        assert scenario.bounds == pytest.approx(layout_of(scenario).bounds)
        width, height = (scenario.bounds[2] - scenario.bounds[0],
                         scenario.bounds[3] - scenario.bounds[1])
        assert width <= 60.0 and height <= 20.0
    assert {s.extras["rows"] for s in lots} == {1, 2}
    assert {s.extras["reversed_in"] for s in lots} == {True, False}


def test_goal_bay_is_free_and_parked_cars_keep_to_their_bays(lots: list[Scenario]) -> None:
    for seed, scenario in enumerate(lots):
        layout = layout_of(scenario)
        goal_bay = bay_box(layout, scenario.extras["goal_bay"])
        body = footprint(TPCAP_CAR, np.array(scenario.goal))
        assert goal_bay.contains(body), f"seed {seed}: the goal's body leaves its bay"
        heading = scenario.goal[2]
        row = scenario.extras["goal_bay"] // layout.bays_per_row
        towards_aisle = layout.entry_heading(row)
        turned = abs(math.remainder(heading - towards_aisle, 2 * math.pi))
        assert turned == pytest.approx(0.0 if scenario.extras["reversed_in"] else math.pi)
        bays = [bay_box(layout, b) for b in range(layout.rows * layout.bays_per_row)]
        parked = scenario.obstacles[scenario.extras["pillars"]:]
        for car in map(shapely.Polygon, parked):
            assert not car.intersects(goal_bay), f"seed {seed}: a car in the goal bay"
            home = [b for b in bays if b.intersects(car)]
            assert len(home) == 1, f"seed {seed}: a car across bay lines"
            assert home[0].buffer(-LOT_PARKED_MARGIN + 1e-9).contains(car)
            assert car.area == pytest.approx(1.9 * 4.7)


def test_aisle_in_front_of_the_goal_is_clear(lots: list[Scenario]) -> None:
    for scenario in lots:
        layout = layout_of(scenario)
        xmin, _, xmax, _ = layout.bounds
        low, high = layout.aisle
        aisle = shapely.box(xmin, low, xmax, high)
        assert not any(shapely.Polygon(p).intersects(aisle.buffer(-1e-9))
                       for p in scenario.obstacles)


def test_pillars_stand_on_back_lines_between_bays(lots: list[Scenario]) -> None:
    for scenario in lots[:50]:
        layout = layout_of(scenario)
        pillars = scenario.obstacles[:scenario.extras["pillars"]]
        assert len(pillars) == layout.rows * (layout.groups + 1)
        bays = [bay_box(layout, b) for b in range(layout.rows * layout.bays_per_row)]
        for pillar in map(shapely.Polygon, pillars):
            assert pillar.area == pytest.approx(layout.pillar_size**2)
            _, low, _, high = pillar.bounds
            assert low == pytest.approx(0.0) or high == pytest.approx(layout.height)
            assert not any(b.intersects(pillar) for b in bays)


def test_env_draws_lots_per_seed_and_renders(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SDL_VIDEODRIVER", "offscreen")
    env = gym.make("ParkEnv/Lot-v0", render_mode="rgb_array", render_size=(320, 200))
    env.reset(seed=5)
    first = env.unwrapped.scenario
    frame = env.render()
    assert frame.shape == (200, 320, 3) and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) >= 6
    env.reset(seed=6)
    assert env.unwrapped.scenario != first
    env.reset(seed=5)
    assert env.unwrapped.scenario == first == make_scene("lot", 5)
    env.close()
