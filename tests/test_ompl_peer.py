"""The OMPL peer (planner.peers.ompl_peer): finds and verifies paths, seeded, exact
validity screen, a clear error without ompl."""

from __future__ import annotations

import math
import sys
from dataclasses import replace

import numpy as np
import pytest

from park_env.geometry import CollisionChecker
from park_env.scenario import Scenario
from park_env.scenes import make_scene
from park_env.vehicle import TPCAP_CAR
from planner.peers.ompl_peer import (
    BIT_STAR,
    RRT_CONNECT,
    OmplMissingError,
    PeerSettings,
    clear_pose,
    plan_with_ompl,
)


def easy_scene() -> Scenario:
    """Drive past a block into a free goal, TPCAP car, whole-car model, 30 m x 20 m."""
    return Scenario(start=(-10.0, 0.0, 0.0), goal=(10.0, 2.0, 0.5), vehicle=TPCAP_CAR,
                    obstacles=(((-2.0, -3.0), (2.0, -3.0), (2.0, 1.5), (-2.0, 1.5)),),
                    bounds=(-15.0, -10.0, 15.0, 10.0), collision_model="footprint",
                    name="easy")


def test_rrt_connect_finds_a_verified_dense_path() -> None:
    scenario = easy_scene()
    result = plan_with_ompl(scenario, RRT_CONNECT)
    assert result.found and result.verified, result
    assert result.status == "Exact solution"
    poses = result.poses
    assert not CollisionChecker(scenario).collides(poses).any()
    np.testing.assert_allclose(poses[0], scenario.start, atol=1e-9)
    np.testing.assert_allclose(poses[-1], scenario.goal, atol=1e-9)
    steps = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    assert steps.max() <= RRT_CONNECT.dense_step_m + 1e-9
    # The simplified path is no longer than the planner's, and the dense poses follow it.
    assert result.length_m <= result.raw_length_m + 1e-9
    assert steps.sum() == pytest.approx(result.length_m, rel=0.02)
    assert result.length_m >= math.dist(scenario.start[:2], scenario.goal[:2])


def test_bit_star_finds_a_verified_path_within_its_budget() -> None:
    result = plan_with_ompl(easy_scene(), replace(BIT_STAR, budget_s=0.3))
    assert result.found and result.verified, result
    assert result.length_m == result.raw_length_m  # not simplified
    assert result.to_dict()["planner"] == "bit_star"


def test_seeded_rrt_connect_repeats_its_path() -> None:
    scenario = easy_scene()
    first = plan_with_ompl(scenario, replace(RRT_CONNECT, seed=7))
    again = plan_with_ompl(scenario, replace(RRT_CONNECT, seed=7))
    assert first.found and np.array_equal(first.poses, again.poses)
    assert first.raw_length_m == again.raw_length_m


@pytest.mark.parametrize("scene", ["bay", "paper_reverse"])
def test_validity_screen_agrees_with_the_collision_checker(scene: str) -> None:
    scenario = make_scene(scene, 3)
    checker = CollisionChecker(scenario)
    clear = clear_pose(checker)
    rng = np.random.default_rng(0)
    x0, y0, x1, y1 = scenario.bounds
    poses = np.column_stack([rng.uniform(x0, x1, 3000), rng.uniform(y0, y1, 3000),
                             rng.uniform(-math.pi, math.pi, 3000)])
    expected = ~checker.collides(poses)
    assert 0.05 < expected.mean() < 0.95  # both answers occur
    assert [clear(*p) for p in poses] == expected.tolist()


def test_bad_settings_and_bounds_are_refused() -> None:
    with pytest.raises(ValueError, match="planner must be one of"):
        PeerSettings("prm", budget_s=1.0, simplify=False)
    with pytest.raises(ValueError, match="budget_s"):
        replace(BIT_STAR, budget_s=0.0)
    outside = replace(easy_scene(), goal=(20.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="outside the search bounds"):
        plan_with_ompl(outside)


def test_missing_ompl_is_one_clear_line(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "ompl", None)  # import ompl now fails
    with pytest.raises(OmplMissingError) as caught:
        plan_with_ompl(easy_scene())
    message = str(caught.value)
    assert "\n" not in message and "pip install" in message
