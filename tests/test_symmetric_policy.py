"""Tests of the symmetrised policy (agents.policies.symmetric): its action in a mirrored
state is the mirrored action, it is the middle two images' mean, and loading asks for it."""

from __future__ import annotations

import json

import numpy as np
import pytest
from gymnasium import spaces

from agents.common.observations import GEAR_KEY, RANGES_KEY
from agents.learning.symmetry import IMAGES, mirrored
from agents.policies.factory import make_policy
from agents.policies.sb3 import PolicyLoadError, SB3Policy
from agents.policies.symmetric import SymmetrisedPolicy


class _Lopsided:
    """A stand-in model whose actions have no symmetry at all."""

    def predict(self, obs, deterministic=True):
        o, r, g = obs["observation"], obs[RANGES_KEY], obs[GEAR_KEY]
        acceleration = np.tanh(0.7 * o[:, 0] + 0.2 * o[:, 1] + 0.5 * r[:, 1] - 0.3 * o[:, 5])
        steering = np.tanh(0.9 * o[:, 1] + 0.3 * o[:, 4] - 0.4 * r[:, 3] + 0.1 * g[:, 0])
        return np.stack([acceleration, steering], axis=1).astype(np.float32), None


def _observations(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    kinematic = {k: rng.normal(size=(n, 6)).astype(np.float32)
                 for k in ("observation", "achieved_goal", "desired_goal")}
    return {**kinematic, RANGES_KEY: rng.uniform(0, 1, (n, 16)).astype(np.float32),
            GEAR_KEY: rng.choice([-1.0, 1.0], (n, 1)).astype(np.float32)}


def _policy() -> SymmetrisedPolicy:
    return SymmetrisedPolicy(_Lopsided(), None, "sac")  # type: ignore[arg-type]


@pytest.mark.parametrize(("sx", "sy"), IMAGES)
def test_the_action_in_a_mirrored_state_is_the_mirrored_action(sx, sy) -> None:
    obs = _observations(7)
    action, _ = _policy().predict(obs)
    image_obs, image_action = mirrored(obs, action, sx, sy)
    again, _ = _policy().predict(image_obs)
    np.testing.assert_allclose(again, image_action, atol=1e-6)
    plain, _ = _Lopsided().predict(image_obs)  # the model alone has no such symmetry
    assert not np.allclose(plain, image_action, atol=1e-2)


def test_the_action_is_the_mean_of_the_middle_two_images_and_one_row_is_a_batch_row() -> None:
    obs = _observations(5, seed=1)
    action, _ = _policy().predict(obs)
    mapped = []
    for sx, sy in ((1.0, 1.0), *IMAGES):
        image_obs, _ = mirrored(obs, np.zeros((5, 2), np.float32), sx, sy)
        a, _ = _Lopsided().predict(image_obs)
        mapped.append(a * np.array([1.0, sx * sy]))  # steering back into this lot
    middle = np.sort(np.stack(mapped), axis=0)[1:3].mean(axis=0)
    np.testing.assert_allclose(action, middle, atol=1e-6)
    one, _ = _policy().predict({k: v[2] for k, v in obs.items()})
    assert one.shape == (2,)
    np.testing.assert_allclose(one, action[2], atol=1e-6)


def _saved_model(folder) -> None:
    """A tiny SAC model over the goal dict saved as ``folder/policy.zip``."""
    from agents.learning.train_bc import FitSettings, fit_policy

    box = spaces.Box(-np.inf, np.inf, (6,), np.float32)
    space = spaces.Dict({"observation": box, "achieved_goal": box, "desired_goal": box})
    obs = {k: v for k, v in _observations(64).items() if k in space.spaces}
    labels = np.tanh(obs["observation"][:, :2])
    settings = FitSettings(epochs=1, net_arch=(8,), batch_size=32, threads=1)
    fit_policy(space, spaces.Box(-1.0, 1.0, (2,), np.float32), obs, labels, {},
               np.zeros((0, 2)), settings, progress=False).model.save(folder / "policy.zip")


def test_loading_symmetrises_as_asked_or_as_the_run_record_says(tmp_path) -> None:
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("highway_env")
    import gymnasium as gym

    _saved_model(tmp_path)
    env = gym.make("parking-v0")
    try:
        assert type(make_policy(tmp_path, env)) is SB3Policy  # no run.json: plain
        assert isinstance(make_policy(tmp_path, env, symmetrise=True), SymmetrisedPolicy)
        (tmp_path / "run.json").write_text(json.dumps({"symmetrise": True}))
        assert isinstance(make_policy(tmp_path, env), SymmetrisedPolicy)
        assert type(make_policy(tmp_path, env, symmetrise=False)) is SB3Policy
    finally:
        env.close()


def test_only_a_learned_policy_in_the_symmetric_lot_is_symmetrised(tmp_path) -> None:
    pytest.importorskip("stable_baselines3")
    import gymnasium as gym

    import park_env  # noqa: F401  (registers the ParkEnv ids)

    with pytest.raises(ValueError, match="only a learned policy"):
        make_policy("expert", None, symmetrise=True)  # type: ignore[arg-type]
    _saved_model(tmp_path)
    env = gym.make("ParkEnv/Bay-v0")
    try:
        with pytest.raises(PolicyLoadError, match="symmetric lot"):
            make_policy(tmp_path, env, symmetrise=True)
    finally:
        env.close()
