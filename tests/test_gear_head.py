"""The two-mode (gear) actor: labels, fit and reload (agents.policies.gear)."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium import spaces

from agents.learning.train_bc import FitSettings, fit_policy
from agents.policies.gear import GearActor, label_gears
from agents.policies.sb3 import load_policy

SCALES = (100.0, 100.0, 5.0, 5.0, 1.0, 1.0)


def _rows(speed_mps: float, heading_rad: float) -> np.ndarray:
    """One ``observation`` row: at the origin, moving at ``speed_mps`` along its heading."""
    c, s = np.cos(heading_rad), np.sin(heading_rad)
    return np.array([0.0, 0.0, speed_mps * c, speed_mps * s, c, s]) / np.asarray(SCALES)


def test_gear_follows_the_motion_and_the_acceleration_at_rest() -> None:
    obs = np.stack([_rows(1.0, 2.0), _rows(-1.0, 2.0), _rows(0.3, -1.0), _rows(0.0, 0.5),
                    _rows(0.0, 0.5), _rows(0.01, 0.5)])
    actions = np.array([[-1.0, 0.0],   # braking while moving forward: forward
                        [1.0, 0.0],    # braking while reversing: reverse
                        [-0.5, 0.3],
                        [-0.2, 0.0],   # at rest: the acceleration's sign
                        [0.2, 0.0],
                        [0.0, 0.0]])   # at rest, no acceleration: forward
    assert label_gears(obs, actions, SCALES).tolist() == [False, True, False, True, False,
                                                          False]


def _space() -> spaces.Dict:
    box = spaces.Box(-np.inf, np.inf, (6,), np.float32)
    return spaces.Dict({"observation": box, "achieved_goal": box, "desired_goal": box})


def _bimodal(n: int, seed: int = 0) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """States at rest whose labels are half full forward and half full reverse, the two
    modes drawn independently of the state (the expert's two manoeuvres of equal length)."""
    rng = np.random.default_rng(seed)
    obs = np.stack([_rows(0.0, h) for h in rng.uniform(-0.3, 0.3, n)]).astype(np.float32)
    goal = np.tile(_rows(0.0, 0.0) + [0.05, 0.0, 0, 0, 0, 0], (n, 1)).astype(np.float32)
    reverse = rng.random(n) < 0.5
    actions = np.stack([np.where(reverse, -0.8, 0.8), np.where(reverse, 0.5, -0.5)],
                       axis=1).astype(np.float32)
    return {"observation": obs, "achieved_goal": obs, "desired_goal": goal}, actions


def _fit_and_predict(obs: dict[str, np.ndarray], actions: np.ndarray, tmp_path,
                     **fit: bool) -> tuple[object, np.ndarray]:
    """A small actor fitted to the labels, and its actions on ``obs``, which the saved and
    reloaded policy repeats exactly."""
    space = spaces.Box(-1.0, 1.0, (2,), np.float32)
    settings = FitSettings(epochs=40, net_arch=(32, 32), batch_size=64, threads=1, **fit)
    model = fit_policy(_space(), space, obs, actions, {}, np.zeros((0, 2)), settings,
                       progress=False).model
    predicted, _ = model.predict(obs, deterministic=True)
    path = tmp_path / "policy.zip"
    model.save(path)
    again, _ = load_policy(path).predict(obs, deterministic=True)
    np.testing.assert_array_equal(again, predicted)
    return model, predicted


@pytest.mark.parametrize("gear_head", [False, True])
def test_a_gear_head_commits_where_mean_squared_error_averages(gear_head: bool,
                                                               tmp_path) -> None:
    obs, actions = _bimodal(400)
    model, predicted = _fit_and_predict(obs, actions, tmp_path, gear_head=gear_head)
    assert isinstance(model.actor, GearActor) == gear_head
    acceleration = np.abs(predicted[:, 0])
    if gear_head:  # a full-throttle label of one gear or the other, and its steering
        assert np.all(acceleration > 0.6)
        assert np.allclose(predicted[:, 1], -0.625 * predicted[:, 0], atol=0.15)
    else:  # the average of the two: it does not move
        assert np.median(acceleration) < 0.3


def _stop_and_start(n: int, seed: int = 0) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Reversing labels at the same poses: a third start to reverse from rest, a third
    brake to a stop while reversing slowly (0.05-0.3 m/s), a third cruise (0.3-2 m/s)."""
    rng = np.random.default_rng(seed)
    kind = np.arange(n) % 3  # 0: at rest, 1: braking, 2: cruising
    speed = np.where(kind == 0, 0.0, np.where(kind == 1, rng.uniform(-0.3, -0.05, n),
                                              rng.uniform(-2.0, -0.3, n)))
    obs = np.stack([_rows(v, h) for v, h in zip(speed, rng.uniform(-0.3, 0.3, n), strict=True)])
    obs = obs.astype(np.float32)
    goal = np.tile(_rows(0.0, 0.0) + [-0.05, 0.0, 0, 0, 0, 0], (n, 1)).astype(np.float32)
    acceleration = np.select([kind == 0, kind == 1], [-0.8, 0.8], 0.0)
    actions = np.stack([acceleration, np.zeros(n)], axis=1).astype(np.float32)
    return {"observation": obs, "achieved_goal": obs, "desired_goal": goal}, actions


@pytest.mark.parametrize("start_heads", [False, True])
def test_start_heads_start_a_car_that_one_gear_head_leaves_standing(start_heads: bool,
                                                                   tmp_path) -> None:
    obs, actions = _stop_and_start(400)
    assert label_gears(obs["observation"], actions, SCALES).all()  # every label: reverse
    model, predicted = _fit_and_predict(obs, actions, tmp_path, gear_head=True,
                                        start_heads=start_heads)
    assert model.actor.start_heads == start_heads
    at_rest, braking = actions[:, 0] < 0, actions[:, 0] > 0
    assert np.median(predicted[braking, 0]) > 0.3  # either way, the braking is there
    if start_heads:  # full reverse from rest
        assert np.all(predicted[at_rest, 0] < -0.6)
    else:  # one head fits both, a few cm/s apart: little acceleration from rest
        assert np.median(np.abs(predicted[at_rest, 0])) < 0.5


def test_gear_head_needs_sac_and_standardisation() -> None:
    with pytest.raises(ValueError, match="gear_head"):
        FitSettings(gear_head=True, algo="tqc")
    with pytest.raises(ValueError, match="gear_head"):
        FitSettings(gear_head=True, standardise=False)
    with pytest.raises(ValueError, match="start_heads needs gear_head"):
        FitSettings(start_heads=True)


def test_a_gear_head_actor_is_refused_by_sac_fine_tuning() -> None:
    from agents.policies.sb3 import (
        PolicyLoadError,
        copy_actor,
        extractor_kwargs,
        make_offline_model,
    )

    obs, actions = _bimodal(64)
    space = spaces.Box(-1.0, 1.0, (2,), np.float32)
    settings = FitSettings(epochs=1, net_arch=(8,), gear_head=True, threads=1)
    gear = fit_policy(_space(), space, obs, actions, {}, np.zeros((0, 2)), settings,
                      progress=False).model
    plain = make_offline_model(_space(), space, net_arch=(8,), extractor=extractor_kwargs(gear))
    with pytest.raises(PolicyLoadError, match="gear-head"):
        copy_actor(gear, plain, "the BC policy")


def test_labels_near_an_obstacle_weigh_more_in_the_loss() -> None:
    """With ``near_weight`` the loss is the weighted mean of the labels' squared errors,
    a label counting 1 + near_weight times when its shortest beam reads at most
    ``near_range``; without it the plain mean. (A learning rate of ~0 and one batch: the
    recorded loss is the initial actor's.)"""
    import torch

    rng = np.random.default_rng(3)
    n = 64
    obs, _ = _bimodal(n)
    ranges = rng.uniform(0.2, 1.0, (n, 8)).astype(np.float32)
    near = np.arange(n) < 16
    ranges[near, 3] = 0.05  # one beam close to an obstacle
    obs = {**obs, "ranges": ranges}
    box = spaces.Box(0.0, 1.0, (8,), np.float32)
    space = spaces.Dict({**_space().spaces, "ranges": box})
    actions = rng.uniform(-1.0, 1.0, (n, 2)).astype(np.float32)
    action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
    losses = {}
    for weight in (0.0, 4.0):
        settings = FitSettings(epochs=1, net_arch=(16,), batch_size=n, learning_rate=1e-12,
                               threads=1, near_weight=weight, near_range=0.1)
        fitted = fit_policy(space, action_space, obs, actions, {}, np.zeros((0, 2)),
                            settings, progress=False)
        with torch.no_grad():
            tensors = {k: torch.as_tensor(v) for k, v in obs.items()}
            predicted = fitted.model.actor(tensors, deterministic=True).numpy()
        per_label = np.mean((predicted - actions) ** 2, axis=1)  # actions are in [-1, 1]
        weights = np.where(near, 1.0 + weight, 1.0)
        np.testing.assert_allclose(fitted.train_losses[0],
                                   np.sum(weights * per_label) / np.sum(weights), rtol=1e-4)
        losses[weight] = fitted.train_losses[0]
    assert losses[4.0] != pytest.approx(losses[0.0], rel=1e-3)
    assert FitSettings(near_weight=2.0).label_weights(obs).tolist() == \
        np.where(near, 3.0, 1.0).tolist()
    with pytest.raises(ValueError, match="range beams"):
        FitSettings(near_weight=1.0).label_weights({"observation": obs["observation"]})
    with pytest.raises(ValueError, match="near_range"):
        FitSettings(near_range=1.5)


@pytest.mark.parametrize("decay", ["none", "cosine"])
def test_the_step_size_stays_or_falls_to_zero_over_the_fit(decay: str, monkeypatch) -> None:
    """``lr_decay="cosine"``: every gradient step's Adam step size, from ``learning_rate``
    down a half cosine to about 0 at the fit's last step; ``"none"``: all alike."""
    import torch

    taken: list[float] = []
    step = torch.optim.Adam.step

    def recording(self, *args, **kwargs):
        taken.append(self.param_groups[0]["lr"])
        return step(self, *args, **kwargs)

    monkeypatch.setattr(torch.optim.Adam, "step", recording)
    obs, actions = _bimodal(64)
    settings = FitSettings(epochs=8, net_arch=(8,), batch_size=16, learning_rate=1e-3,
                           lr_decay=decay, threads=1)
    fit_policy(_space(), spaces.Box(-1.0, 1.0, (2,), np.float32), obs, actions, {},
               np.zeros((0, 2)), settings, progress=False)
    assert len(taken) == 8 * 4 and taken[0] == pytest.approx(1e-3)
    if decay == "none":
        assert set(taken) == {1e-3}
    else:
        assert all(a > b for a, b in zip(taken, taken[1:], strict=False))
        assert taken[-1] < 1e-5


def test_an_unknown_step_size_schedule_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown lr_decay 'linear'; choose one of none, cosine"):
        FitSettings(lr_decay="linear")
