"""Tests of the pygame renderer (park_env.envs.rendering) and of env rendering."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import park_env  # noqa: F401  (registers the ids)
from park_env.envs.parking import ParkingEnv
from park_env.envs.rendering import render_scenario, save_png
from park_env.scenes import make_scene


def distinct_colours(frame: np.ndarray) -> int:
    return len(np.unique(frame.reshape(-1, 3), axis=0))


def assert_non_blank(frame: np.ndarray, size: tuple[int, int]) -> None:
    assert frame.shape == (size[1], size[0], 3) and frame.dtype == np.uint8
    assert frame.any(), "frame is all black"
    assert distinct_colours(frame) >= 6


@pytest.mark.parametrize("driver", [None, "offscreen"])
def test_rgb_array_frame_is_not_blank(monkeypatch: pytest.MonkeyPatch, driver: str | None) -> None:
    if driver is None:
        monkeypatch.delenv("SDL_VIDEODRIVER", raising=False)
    else:
        monkeypatch.setenv("SDL_VIDEODRIVER", driver)
    env = gym.make("ParkEnv/Bay-v0", render_mode="rgb_array", render_size=(320, 200))
    env.reset(seed=0)
    env.step(np.array([-0.5, 0.5], dtype=np.float32))
    frame = env.render()
    assert_non_blank(frame, (320, 200))
    # The car's blue and the goal's green are both in the picture.
    colours = {tuple(c) for c in np.unique(frame.reshape(-1, 3), axis=0)}
    assert (45, 105, 215) in colours and (30, 150, 60) in colours
    env.close()


def test_path_overlay_changes_the_frame() -> None:
    env = ParkingEnv(scene="paper_reverse", randomize=False, render_mode="rgb_array")
    env.reset(seed=0)
    plain = env.render()
    scenario = env.scenario
    path = np.linspace(scenario.start, scenario.goal, 30)
    env.set_path_overlay(path)
    with_path = env.render()
    assert not np.array_equal(plain, with_path)
    assert (with_path == np.array([240, 115, 20], dtype=np.uint8)).all(axis=-1).sum() > 50
    env.set_path_overlay(None)
    np.testing.assert_array_equal(env.render(), plain)
    with pytest.raises(ValueError, match="NaN"):
        env.set_path_overlay(np.full((3, 2), np.nan))


def test_trace_is_drawn_and_reset_clears_it() -> None:
    env = ParkingEnv(scene="highway_lot", randomize=False, render_mode="rgb_array")
    env.reset(seed=0)
    start_frame = env.render()
    for _ in range(10):
        env.step(np.array([1.0, 0.5]))
    assert env.trace.shape == (11, 2)
    moved = env.render()
    assert not np.array_equal(start_frame, moved)
    env.reset(seed=0)
    assert env.trace.shape == (1, 2)
    np.testing.assert_array_equal(env.render(), start_frame)


def test_render_without_mode_returns_none() -> None:
    env = ParkingEnv(scene="bay")
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


def test_render_scenario_standalone(tmp_path) -> None:
    scenario = make_scene("parallel")
    poses = np.linspace(scenario.start, scenario.goal, 5)
    frame = render_scenario(scenario, poses=poses, path=poses[:, :2], size=(400, 300))
    assert_non_blank(frame, (400, 300))
    alone = render_scenario(scenario, size=(400, 300))
    assert not np.array_equal(frame, alone)
    path = save_png(frame, tmp_path / "pic.png")
    import pygame

    loaded = pygame.image.load(str(path))
    assert loaded.get_size() == (400, 300)
