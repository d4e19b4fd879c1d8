"""Tests of the ensemble policy (agents.policies.ensemble): its action is the per-entry
median of its members' (symmetrised or not), its folder loads like one model, and bad
members are refused before anything is written."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from gymnasium import spaces

pytest.importorskip("stable_baselines3")

from agents.common.provenance import file_sha256  # noqa: E402
from agents.policies.ensemble import EnsemblePolicy, main, write_ensemble  # noqa: E402
from agents.policies.factory import make_policy  # noqa: E402
from agents.policies.sb3 import PolicyLoadError, load_policy  # noqa: E402
from agents.policies.symmetric import SymmetrisedPolicy  # noqa: E402

_BOX = spaces.Box(-np.inf, np.inf, (6,), np.float32)
_SPACE = spaces.Dict({"observation": _BOX, "achieved_goal": _BOX, "desired_goal": _BOX})
_ACTIONS = spaces.Box(-1.0, 1.0, (2,), np.float32)


def _observations(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {k: rng.normal(size=(n, 6)).astype(np.float32) for k in _SPACE.spaces}


def _member(folder: Path, fit_seed: int, data_seed: int = 0, net: tuple[int, ...] = (16, 16),
            gear_head: bool = True, record: dict | None = None) -> Path:
    """A tiny fitted model (a two-mode gear-head actor by default) in ``folder``."""
    from agents.learning.train_bc import FitSettings, fit_policy

    obs = _observations(64, data_seed)
    labels = np.tanh(obs["observation"][:, :2] + 0.5 * obs["desired_goal"][:, 2:4])
    settings = FitSettings(epochs=2, net_arch=net, batch_size=32, threads=1, seed=fit_seed,
                           gear_head=gear_head, start_heads=gear_head)
    folder.mkdir(parents=True)
    fit_policy(_SPACE, _ACTIONS, obs, labels, {}, np.zeros((0, 2)), settings,
               progress=False).model.save(folder / "policy.zip")
    (folder / "run.json").write_text(json.dumps(record or {"env": "parking-v0"}))
    return folder


@pytest.fixture(scope="module")
def members(tmp_path_factory) -> list[Path]:
    root = tmp_path_factory.mktemp("members")
    return [_member(root / f"fit{seed}", seed) for seed in range(3)]


@pytest.mark.parametrize("gear_head", [True, False])
def test_the_action_is_each_entry_s_median_over_the_members(tmp_path, gear_head) -> None:
    folders = [_member(tmp_path / f"fit{s}", s, gear_head=gear_head) for s in range(3)]
    policies = [load_policy(folder) for folder in folders]
    ensemble = EnsemblePolicy(policies)
    obs = _observations(9, seed=5)
    action, _ = ensemble.predict(obs)
    each = np.stack([p.predict(obs, deterministic=True)[0] for p in policies])
    assert not np.allclose(each[0], each[1], atol=1e-3)  # the members do disagree
    np.testing.assert_allclose(action, np.median(each, axis=0), atol=1e-6)
    one = ensemble({k: v[4] for k, v in obs.items()})
    assert one.shape == (2,)
    np.testing.assert_allclose(one, action[4], atol=1e-6)


def test_members_with_their_own_statistics_are_each_standardised_by_theirs(tmp_path) -> None:
    folders = [_member(tmp_path / f"fit{s}", s, data_seed=s) for s in range(3)]
    policies = [load_policy(folder) for folder in folders]
    ensemble = EnsemblePolicy(policies)
    obs = _observations(6, seed=7)
    each = np.stack([p.predict(obs, deterministic=True)[0] for p in policies])
    np.testing.assert_allclose(ensemble.predict(obs)[0], np.median(each, axis=0), atol=1e-6)


def test_a_symmetrised_ensemble_votes_over_the_members_symmetrised_actions(members) -> None:
    policies = [load_policy(folder) for folder in members]
    ensemble = EnsemblePolicy(policies, symmetrise=True)
    obs = _observations(8, seed=3)
    each = np.stack([SymmetrisedPolicy(p.model, p.path, p.algo).predict(obs)[0]
                     for p in policies])
    np.testing.assert_allclose(ensemble.predict(obs)[0], np.median(each, axis=0), atol=1e-6)


def test_members_that_cannot_vote_together_are_refused(tmp_path, members) -> None:
    other = load_policy(_member(tmp_path / "wide", 0, net=(32, 16)))
    with pytest.raises(PolicyLoadError, match="network shape"):
        EnsemblePolicy([load_policy(members[0]), other])
    with pytest.raises(PolicyLoadError, match="two or more"):
        EnsemblePolicy([other])
    with pytest.raises(ValueError, match="deterministically"):
        EnsemblePolicy([load_policy(m) for m in members]).predict(_observations(1),
                                                                   deterministic=False)


def test_the_folder_loads_as_one_policy_and_nothing_is_overwritten(tmp_path, members) -> None:
    pytest.importorskip("highway_env")
    import gymnasium as gym

    out = tmp_path / "ensemble"
    assert main(["--out", str(out), *map(str, members)]) == 0
    record = json.loads((out / "run.json").read_text())
    assert record["method"] == "ensemble" and record["members"] == [
        "member_0", "member_1", "member_2"]
    assert record["env"] == "parking-v0" and record["command"].startswith(
        "python -m agents ensemble --out")
    assert record["label_members"] == [0, 1, 2]  # no record of a shared label source
    env = gym.make("parking-v0")
    try:
        policy = make_policy(out, env)
        assert isinstance(policy, EnsemblePolicy) and not policy.symmetrise
        assert make_policy(out, env, symmetrise=True).symmetrise
    finally:
        env.close()
    digest = file_sha256(out)
    with pytest.raises(SystemExit):
        main(["--out", str(out), *map(str, members)])  # out holds a run.json
    assert file_sha256(out) == digest
    (out / "member_2" / "policy.zip").write_bytes(b"changed")
    assert file_sha256(out) != digest


def test_refits_of_one_run_s_labels_count_those_labels_once(tmp_path) -> None:
    shared = {"env": "parking-v0", "settings": {"refit_from": "/runs/labels"}}
    own = {"env": "parking-v0", "settings": {"out": "/runs/other"}}
    folders = [_member(tmp_path / f"fit{i}", i, record=r)
               for i, r in enumerate((shared, own, shared))]
    record = json.loads(write_ensemble(tmp_path / "out", folders).read_text())
    assert record["label_members"] == [0, 1]


def test_members_that_disagree_on_what_they_observe_are_refused(tmp_path, members) -> None:
    other = _member(tmp_path / "ranges", 0, record={"env": "parking-v0",
                                                   "observation": {"name": "lidar"}})
    with pytest.raises(ValueError, match="disagree on 'observation'"):
        write_ensemble(tmp_path / "out", [members[0], other])
    with pytest.raises(ValueError, match="two or more"):
        write_ensemble(tmp_path / "out", [members[0]])
    assert not (tmp_path / "out").exists()

