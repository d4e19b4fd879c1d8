"""Several fits of the same labels acting as one policy: per action entry, the median of
their actions, all members asked in one pass.

Fits of one dataset that differ only in their seed disagree now and then, and where one
of them cuts a corner into a parked car the others mostly do not: on Bay-v0 three
[512]x3 fits voting by the median park 97.0 % of 600 unseen seeds where the fits alone
park 94.9 % on average. With three members the median is the middle action of each
entry, which no single member can drag.

:class:`EnsemblePolicy` asks every member at once: the observation is made a tensor once
and its features are computed once; a member standardised with other statistics (a fit
of another round's labels) gets its features from those by one multiply-add (found and
checked when the ensemble is made); only the members' hidden layers and heads run K
times, in one ``no_grad`` pass. A step of a policy is mostly that fixed
overhead, so three members cost 1.0-1.5 times what one does on Bay-v0 and 1.8-2.3 times
symmetrised among parking-v0's cars (``benchmarks/policy_speed.py``), not three times. With
``symmetrise`` every member acts on the lot's four images (one batch;
:mod:`agents.policies.symmetric`) and its four actions are reduced as a
:class:`~agents.policies.symmetric.SymmetrisedPolicy`'s before the vote: the action is
exactly that of the median over the members' symmetrised policies.

An ensemble is a folder (:func:`write_ensemble`, ``python -m agents ensemble``): a
``run.json`` with ``"method": "ensemble"`` naming its member folders, each a copy of a
member's model zip and ``run.json``. :func:`agents.policies.factory.make_policy` loads it
as it loads one model, so ``agents.evaluate``, the benchmark and
``benchmarks/policy_speed.py`` take it as they take one policy.
"""

from __future__ import annotations

import argparse
import copy
import json
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from agents.common.cli import command_line
from agents.common.extras import MissingExtraError
from agents.common.provenance import (
    git_commit,
    package_versions,
    read_run_record,
    write_json,
)
from agents.policies.sb3 import (
    PolicyLoadError,
    SB3Policy,
    load_policy,
    resolve_policy_path,
    space_signature,
)
from agents.policies.symmetric import (
    as_batch,
    check_symmetric_lot,
    lot_images_of,
    symmetric_action,
)

if TYPE_CHECKING:
    import gymnasium as gym

#: ``run.json``'s ``"method"`` of an ensemble folder.
ENSEMBLE_METHOD = "ensemble"
#: The run-record fields every member must share (what the members observe and how
#: they act).
SHARED_FIELDS = ("observation", "symmetrise", "env", "config")


def is_ensemble(path: str | Path) -> bool:
    """Whether ``path`` is an ensemble folder (its ``run.json`` says so)."""
    return Path(path).is_dir() and read_run_record(path).get("method") == ENSEMBLE_METHOD


class EnsemblePolicy(SB3Policy):
    """The per-entry median action of ``members`` (loaded SB3 policies of one network
    shape), all members asked in one pass (see the module doc).

    Attributes:
        members: the member policies (their models are only read).
        symmetrise: each member acts on the lot's four images of each observation.
        path: the ensemble folder (``None``: built in memory).

    Raises:
        PolicyLoadError: fewer than two members, or members of other algorithms, spaces or
            network shapes, or gSDE actors (whose mean is not their action).
    """

    def __init__(self, members: Sequence[SB3Policy], path: Path | None = None,
                 symmetrise: bool = False) -> None:
        if len(members) < 2:
            raise PolicyLoadError(f"an ensemble needs two or more members, got {len(members)}")
        first = members[0]
        super().__init__(first.model, path, first.algo)
        self.members = list(members)
        self.symmetrise = symmetrise
        shapes = _actor_shapes(first)
        for member in self.members[1:]:
            if member.algo != first.algo or _actor_shapes(member) != shapes or (
                    space_signature(member.model.observation_space)
                    != space_signature(first.model.observation_space)):
                raise PolicyLoadError(f"ensemble members {first.path} and {member.path} "
                                      "differ in algorithm, spaces or network shape")
        from agents.policies.gear import GearActor

        self._actors = [m.model.actor for m in self.members]
        for member in self.members:
            member.model.policy.set_training_mode(False)  # as SB3's predict does
        if any(actor.use_sde for actor in self._actors):
            raise PolicyLoadError("an ensemble of gSDE actors is not supported")
        self._gear = isinstance(self._actors[0], GearActor)
        self._feature_maps = [_feature_map(self._actors[0], actor, first.model)
                              for actor in self._actors]

    def member_actions(self, observation: Any) -> np.ndarray:
        """Every member's action for a batch of observations, (K, B, A), in the env's
        action units (SB3's ``predict`` unscales a squashed action the same way)."""
        import torch

        policy = self.model.policy
        obs, _ = policy.obs_to_tensor(observation)
        first = self._actors[0]
        with torch.no_grad():
            base = first.extract_features(obs, first.features_extractor)
            means = []
            for actor, feature_map in zip(self._actors, self._feature_maps, strict=True):
                if feature_map is _SAME:
                    features = base
                elif feature_map is _OWN:
                    features = actor.extract_features(obs, actor.features_extractor)
                else:
                    scale, shift = feature_map
                    features = base * scale + shift
                means.append(actor.mean_of(features, obs) if self._gear
                             else actor.mu(actor.latent_pi(features)))
            squashed = torch.tanh(torch.stack(means)).cpu().numpy()
        return policy.unscale_action(squashed)

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """SB3's ``predict`` for one observation dict or a batch of them; deterministic
        only (the vote is over the members' mean actions)."""
        if not deterministic:
            raise ValueError("an ensemble acts deterministically only")
        batch, single = as_batch(observation)
        rows = len(batch["observation"])
        if self.symmetrise:
            actions = np.stack([symmetric_action(a, rows)
                                for a in self.member_actions(lot_images_of(batch))])
        else:
            actions = self.member_actions(batch)
        action = np.median(actions, axis=0).astype(np.float32)
        return (action[0] if single else action), state

    def __repr__(self) -> str:
        kind = "symmetrised " if self.symmetrise else ""
        return (f"EnsemblePolicy({len(self.members)} {kind}{self.algo.upper()} members, "
                f"{str(self.path) if self.path else None!r})")


def _actor_shapes(policy: SB3Policy) -> tuple[type, dict[str, tuple[int, ...]]]:
    actor = policy.model.actor
    return type(actor), {k: tuple(v.shape) for k, v in actor.state_dict().items()}


#: :func:`_feature_map`'s answers: the first actor's features serve as they are, or the
#: member computes its own.
_SAME, _OWN = "same", "own"


def _feature_map(first: Any, actor: Any, model: Any) -> tuple[Any, Any] | str:
    """How ``actor`` gets its features from the first actor's ``f``: :data:`_SAME` (the
    first itself, or the same features), ``(scale, shift)`` when they are ``scale * f +
    shift`` (a member standardised with other statistics: an element-wise affine image),
    or :data:`_OWN` when they are neither (checked on a third of three sampled
    observations, to 1e-5)."""
    import torch

    if actor is first:
        return _SAME
    space = copy.deepcopy(model.observation_space)  # its own generator, seeded
    space.seed(0)
    samples = [space.sample() for _ in range(3)]
    probe = {key: np.stack([s[key] for s in samples]) for key in samples[0]}
    obs, _ = model.policy.obs_to_tensor(probe)
    with torch.no_grad():
        f0 = first.extract_features(obs, first.features_extractor)
        fk = actor.extract_features(obs, actor.features_extractor)
    if f0.shape != fk.shape:
        return _OWN
    if torch.equal(f0, fk):
        return _SAME
    step = f0[0] - f0[1]
    if bool((step.abs() < 1e-3).any()):
        return _OWN  # a feature the probes do not move: cannot tell
    scale = (fk[0] - fk[1]) / step
    shift = fk[0] - scale * f0[0]
    exact = torch.allclose(scale * f0[2] + shift, fk[2], rtol=1e-5, atol=1e-5)
    return (scale, shift) if exact else _OWN


def load_ensemble(path: str | Path, env: gym.Env | None = None,
                  symmetrise: bool | None = None) -> EnsemblePolicy:
    """The ensemble in folder ``path`` (:func:`write_ensemble`); ``env`` as for
    :func:`agents.policies.sb3.load_policy`; ``symmetrise``: ``None`` as its ``run.json``
    says.

    Raises:
        FileNotFoundError: a member's model is missing.
        PolicyLoadError: not an ensemble folder, members that cannot vote together, or
            symmetrised outside ``parking-v0``.
    """
    folder = Path(path)
    record = read_run_record(folder)
    if record.get("method") != ENSEMBLE_METHOD or not record.get("members"):
        raise PolicyLoadError(f"{folder} is not an ensemble folder (its run.json names no "
                              "members; write one with python -m agents ensemble)")
    members = [load_policy(folder / name, env) for name in record["members"]]
    if symmetrise is None:
        symmetrise = bool(record.get("symmetrise", False))
    if symmetrise:
        check_symmetric_lot(env)
    return EnsemblePolicy(members, folder, symmetrise)


def _label_members(records: Sequence[dict[str, Any]]) -> list[int]:
    """The members whose labels are their own, one per label source: refits of one DAgger
    run's labels (``--refit-from``) share them, so the labels behind the ensemble are those
    of these members."""
    sources: dict[str, int] = {}
    for i, record in enumerate(records):
        settings = record.get("settings") or {}
        sources.setdefault(str(settings.get("refit_from") or settings.get("out") or i), i)
    return list(sources.values())


def write_ensemble(out: str | Path, members: Sequence[str | Path],
                   command: str | None = None) -> Path:
    """Copy the model zip and ``run.json`` of each of ``members`` (model zips or run
    folders) into ``out/member_<i>/`` and write ``out/run.json`` naming them; returns it.

    The members must agree on what they observe and how they act (:data:`SHARED_FIELDS`
    of their run records); those fields are the ensemble's too, so ``agents.evaluate``
    makes the same env for it. ``"label_members"`` names one member per label source (a
    benchmark counts the expert labels of those) and ``"wall_time_s"`` sums the members'.

    Raises:
        FileExistsError: ``out`` already holds a ``run.json`` (nothing is overwritten).
        FileNotFoundError: a member has no model.
        ValueError: fewer than two members, or members that disagree.
        PolicyLoadError: members that cannot vote together (checked before writing).
    """
    out = Path(out)
    if len(members) < 2:
        raise ValueError(f"an ensemble needs two or more members, got {len(members)}")
    if (out / "run.json").exists():
        raise FileExistsError(f"{out / 'run.json'} exists; choose another --out")
    zips = [resolve_policy_path(member) for member in members]
    records = [read_run_record(z) for z in zips]
    for field in SHARED_FIELDS:
        values = {json.dumps(r.get(field), sort_keys=True) for r in records}
        if len(values) > 1:
            raise ValueError(f"the members disagree on {field!r}: {sorted(values)}")
    EnsemblePolicy([load_policy(z) for z in zips])  # can they vote together?
    names = []
    for i, (zip_path, record) in enumerate(zip(zips, records, strict=True)):
        name = f"member_{i}"
        (out / name).mkdir(parents=True, exist_ok=True)
        shutil.copyfile(zip_path, out / name / zip_path.name)
        write_json(out / name / "run.json", record)
        names.append(name)
    first = records[0]
    ensemble = {
        "method": ENSEMBLE_METHOD, "vote": "median", "members": names,
        "member_sources": [str(z) for z in zips],
        **{field: first.get(field) for field in SHARED_FIELDS},
        "label_members": _label_members(records),
        "wall_time_s": sum(float(r.get("wall_time_s") or 0.0) for r in records),
        "command": command, "versions": package_versions(), "git": git_commit(),
    }
    write_json(out / "run.json", ensemble)
    return out / "run.json"


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m agents ensemble --out DIR MEMBER MEMBER ...``."""
    parser = argparse.ArgumentParser(
        prog="python -m agents ensemble",
        description="Several fits of the same labels as one policy voting by the median "
                    "action (agents.policies.ensemble): a folder that agents.evaluate, "
                    "the benchmark and benchmarks/policy_speed.py load as one policy.")
    parser.add_argument("members", nargs="+", type=Path,
                        help="model zips or run folders (agents.dagger / agents.train_bc)")
    parser.add_argument("--out", required=True, type=Path, help="the ensemble folder to write")
    args = parser.parse_args(argv)
    try:
        typed = sys.argv[1:] if argv is None else list(argv)
        record = write_ensemble(args.out, args.members,
                                command_line("agents", ["ensemble", *typed]))
    except (OSError, ValueError, MissingExtraError) as error:
        parser.exit(2, f"python -m agents ensemble: error: {error}\n")
    print(f"ensemble of {len(args.members)} members -> {record.parent}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
