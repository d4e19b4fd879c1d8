"""Learned policies (the SB3 RL baseline and behaviour cloning) as SB3 models: build, load
and run them.

Both learned baselines are stored as ordinary Stable-Baselines3 model zips, so one loader
serves both and SB3 itself can restore or fine-tune either:

* :mod:`agents.learning.train_rl` writes ``DIR/model.zip`` (``SAC`` or sb3-contrib's ``TQC``).
* :mod:`agents.learning.train_bc` writes ``DIR/policy.zip``: a ``SAC`` (or ``TQC``) model whose
  actor was trained by behaviour cloning and whose critics are untrained. It loads with
  ``SAC.load(path)``; to fine-tune it with HER, load it with the env and a replay buffer::

      from stable_baselines3 import SAC, HerReplayBuffer
      model = SAC.load("out/bc/policy.zip", env=env, replay_buffer_class=HerReplayBuffer,
                       learning_starts=501)
      model.learn(10_000)

  or start :mod:`agents.learning.train_rl` from its actor with ``--init out/bc/policy.zip``.

:func:`load_policy` returns a :class:`SB3Policy`: SB3's
``predict(obs, deterministic=True) -> (action, state)`` and the
:class:`~agents.policies.contract.ParkingPolicy` contract the rollout drives.

torch and stable-baselines3 (and sb3-contrib for TQC) come with the ``rl`` extra; they are
imported when a function needs them, so importing this module stays light.
"""

from __future__ import annotations

import json
import logging
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from agents.common.extras import require
from agents.common.provenance import read_run_record
from agents.policies.contract import PolicyInfo

if TYPE_CHECKING:
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

log = logging.getLogger(__name__)

#: Algorithms a policy zip may hold (SB3 class name in lower case).
ALGOS = ("sac", "tqc")
#: File names looked for when :func:`load_policy` is given a directory, in this order.
POLICY_FILES = ("model.zip", "policy.zip")

_POLICY_MODULES = {
    "stable_baselines3.sac.policies": "sac",
    "sb3_contrib.tqc.policies": "tqc",
    "agents.policies.gear": "sac",  # SAC with the two-mode actor of imitation
}


class PolicyLoadError(ValueError):
    """A policy file that exists but cannot serve the requested env."""


def algo_class(algo: str) -> type[OffPolicyAlgorithm]:
    """The SB3 class of ``algo`` (``"sac"`` or ``"tqc"``).

    Raises:
        MissingExtraError: the ``rl`` extra (torch, stable-baselines3, sb3-contrib) is not
            installed.
        ValueError: another algo.
    """
    if algo == "sac":
        require("a SAC policy", "torch", "stable_baselines3")
        from stable_baselines3 import SAC

        return SAC
    if algo == "tqc":
        require("a TQC policy", "torch", "stable_baselines3", "sb3_contrib")
        from sb3_contrib import TQC

        return TQC
    raise ValueError(f"unknown algo {algo!r}; choose one of {', '.join(ALGOS)}")


def resolve_policy_path(path: str | Path) -> Path:
    """The policy zip at ``path``: the file itself, or ``model.zip`` / ``policy.zip`` in a
    directory.

    Raises:
        FileNotFoundError: nothing to load there (the message names the path).
    """
    p = Path(path)
    if p.is_dir():
        for name in POLICY_FILES:
            if (p / name).is_file():
                return p / name
        raise FileNotFoundError(
            f"policy directory {p} holds none of {', '.join(POLICY_FILES)} "
            "(written by agents.train_rl / agents.train_bc)"
        )
    if not p.is_file():
        raise FileNotFoundError(
            f"policy file not found: {p} (expected an SB3 model zip written by "
            "agents.train_rl or agents.train_bc)"
        )
    return p


def detect_algo(path: str | Path) -> str:
    """``"sac"`` or ``"tqc"``: the algorithm that saved the SB3 zip at ``path``.

    Read from the policy class recorded in the zip's ``data`` entry.

    Raises:
        PolicyLoadError: not an SB3 zip, or a policy class other than SAC's or TQC's.
    """
    p = Path(path)
    try:
        with zipfile.ZipFile(p) as archive:
            data = json.loads(archive.read("data"))
    except (zipfile.BadZipFile, KeyError, json.JSONDecodeError) as error:
        raise PolicyLoadError(f"{p} is not a Stable-Baselines3 model zip ({error})") from None
    module = str((data.get("policy_class") or {}).get("__module__", ""))
    if module in _POLICY_MODULES:
        return _POLICY_MODULES[module]
    raise PolicyLoadError(
        f"{p} holds a policy of {module or 'an unknown module'}; only SAC and TQC "
        "models are supported"
    )


def load_sb3_model(path: str | Path, device: str = "cpu") -> OffPolicyAlgorithm:
    """Load the SAC / TQC model zip at ``path`` (a file or a run directory) to act with.

    No env is attached and the replay buffer is a one-transition placeholder; to train
    on, load it with SB3 itself (see the module doc).

    Raises:
        FileNotFoundError: no such file (named in the message).
        PolicyLoadError: the file is not a SAC / TQC model zip.
        MissingExtraError: the ``rl`` extra is not installed.
    """
    p = resolve_policy_path(path)
    algo = detect_algo(p)
    cls = algo_class(algo)
    # For acting only: schedules are pickled closures (constants avoid unpickling them),
    # and a one-transition plain buffer replaces HER's, which would need the env.
    custom = {"learning_rate": 0.0, "lr_schedule": lambda _: 0.0}
    try:
        return cls.load(p, device=device, custom_objects=custom, buffer_size=1,
                        replay_buffer_class=None, replay_buffer_kwargs={})
    except (ValueError, KeyError, RuntimeError) as error:
        raise PolicyLoadError(f"cannot load {algo.upper()} model {p}: {error}") from error


def space_signature(space: gym.Space) -> Any:
    """Keys and shapes of a (Dict of) Box space: what a policy's network depends on."""
    if isinstance(space, spaces.Dict):
        return {key: space_signature(sub) for key, sub in sorted(space.spaces.items())}
    if isinstance(space, spaces.Box):
        return tuple(int(n) for n in space.shape)
    return repr(space)


def check_spaces(what: str, observation_space: gym.Space, action_space: gym.Space,
                 env: gym.Env, env_name: str | None = None) -> None:
    """Raise :class:`PolicyLoadError` unless ``env`` has the same keys and shapes.

    Bounds and dtypes may differ (highway-env's float64 Box(-inf, inf) and park_env's
    float32 boxes carry the same features).
    """
    name = env_name or (env.spec.id if env.spec is not None else type(env.unwrapped).__name__)
    for kind, ours, theirs in (("observation", observation_space, env.observation_space),
                               ("action", action_space, env.action_space)):
        if space_signature(ours) != space_signature(theirs):
            raise PolicyLoadError(
                f"{what} expects the {kind} space {space_signature(ours)} but env {name} "
                f"has {space_signature(theirs)}: it was trained for another env"
            )


class SB3Policy:
    """A loaded SB3 model as a :class:`~agents.policies.contract.ParkingPolicy`.

    Attributes:
        model: the SB3 model (SAC or TQC).
        path: the zip it was loaded from (``None``: a model in training, not loaded).
        algo: ``"sac"`` or ``"tqc"``.
        symmetrise: it acts on the lot's four images of each observation
            (:mod:`agents.policies.symmetric`; a plain model does not).

    A learned policy never declares itself finished (``done`` is always ``False``), plans
    nothing (``info`` is an empty :class:`~agents.policies.contract.PolicyInfo`, its
    compute time is measured by the rollout) and draws no path.
    """

    done = False
    info = PolicyInfo()
    planned_poses = None
    symmetrise = False

    def __init__(self, model: OffPolicyAlgorithm, path: Path | None, algo: str) -> None:
        self.model = model
        self.path = path
        self.algo = algo

    def reset(self) -> None:
        """Start of an episode: nothing to do (the policy is memoryless)."""

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """SB3's ``predict``: ``(action, state)``; deterministic (the mean action) by default."""
        return self.model.predict(observation, state=state, episode_start=episode_start,
                                  deterministic=deterministic)

    def __call__(self, observation: Any) -> np.ndarray:
        """The deterministic action for one observation."""
        action, _ = self.predict(observation, deterministic=True)
        return action

    def __repr__(self) -> str:
        return f"SB3Policy({self.algo.upper()}, {str(self.path) if self.path else None!r})"


def load_policy(path: str | Path, env: gym.Env | None = None, device: str = "cpu") -> SB3Policy:
    """Load a policy saved by :mod:`agents.learning.train_rl` or :mod:`agents.learning.train_bc`.

    Args:
        path: the model zip, or a run directory holding ``model.zip`` or ``policy.zip``.
        env: when given, the policy's observation and action spaces must have the same
            keys and shapes as this env's.
        device: torch device (``"cpu"``).

    Returns:
        An :class:`SB3Policy` (``predict(obs, deterministic=True) -> (action, state)``).

    Raises:
        FileNotFoundError: no policy at ``path`` (the message names it).
        PolicyLoadError: not a SAC / TQC zip, or made for an env with other spaces.
        MissingExtraError: the ``rl`` extra is not installed.
    """
    p = resolve_policy_path(path)
    model = load_sb3_model(p, device=device)
    if env is not None:
        check_spaces(f"policy {p}", model.observation_space, model.action_space, env)
        trained_on = read_run_record(p).get("env")
        if env.spec is not None and trained_on and trained_on != env.spec.id:
            log.warning("policy %s was trained on %s, running it on %s", p, trained_on,
                        env.spec.id)
    return SB3Policy(model, p, detect_algo(p))


class SpacesEnv(gym.Env):
    """An env that only has spaces: lets SB3 build a model without a simulator.

    Used to build the BC model from a dataset's spaces; it cannot be stepped.
    """

    def __init__(self, observation_space: gym.Space, action_space: gym.Space) -> None:
        super().__init__()
        self.observation_space = observation_space
        self.action_space = action_space

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        raise NotImplementedError("SpacesEnv has no dynamics; train with a real env")

    def step(self, action: Any) -> Any:
        raise NotImplementedError("SpacesEnv has no dynamics; train with a real env")


def layer_widths(net_arch: Sequence[int]) -> tuple[int, ...]:
    """``net_arch`` as a tuple of hidden layer widths (ints >= 1), for a settings record.

    Raises:
        ValueError: no layers, or a width below 1.
    """
    widths = tuple(int(n) for n in net_arch)
    if not widths or any(n < 1 for n in widths):
        raise ValueError(f"net_arch must be positive layer widths, got {widths}")
    return widths


def make_offline_model(observation_space: gym.Space, action_space: gym.Space, algo: str = "sac",
                       net_arch: Sequence[int] = (256, 256), seed: int = 0,
                       device: str = "cpu", extractor: dict[str, Any] | None = None,
                       policy_class: type | None = None,
                       policy_kwargs: dict[str, Any] | None = None,
                       **kwargs: Any) -> OffPolicyAlgorithm:
    """A fresh SAC / TQC model with ``MultiInputPolicy`` (or ``policy_class``) for these
    spaces and no env.

    ``extractor`` (``features_extractor_class`` / ``features_extractor_kwargs``, see
    :func:`extractor_kwargs`) and ``policy_kwargs`` (the policy class's own, e.g.
    :class:`~agents.policies.gear.GearSACPolicy`'s) go into the policy kwargs, saved with
    the model; ``kwargs`` go to the algorithm
    (e.g. ``gamma``); the replay buffer is kept to one transition since the model is not
    trained online here.
    """
    cls = algo_class(algo)
    policy_kwargs = {"net_arch": list(net_arch), **(extractor or {}), **(policy_kwargs or {})}
    policy: str | type = policy_class or (
        "MultiInputPolicy" if isinstance(observation_space, spaces.Dict) else "MlpPolicy")
    kwargs.setdefault("buffer_size", 1)
    return cls(policy, SpacesEnv(observation_space, action_space), policy_kwargs=policy_kwargs,
               seed=seed, device=device, verbose=0, **kwargs)


def extractor_kwargs(model: OffPolicyAlgorithm) -> dict[str, Any]:
    """The policy kwargs that choose ``model``'s features extractor (empty: SB3's default),
    so a model made to receive its actor (``copy_actor``) gets the same extractor."""
    keys = ("features_extractor_class", "features_extractor_kwargs")
    return {k: model.policy_kwargs[k] for k in keys if k in model.policy_kwargs}


def copy_actor(source: OffPolicyAlgorithm, target: OffPolicyAlgorithm,
               name: str = "source") -> None:
    """Copy the actor weights of ``source`` into ``target`` (same spaces and network).

    Raises:
        PolicyLoadError: the two actors have different parts or shapes.
    """
    src, dst = source.actor.state_dict(), target.actor.state_dict()
    if set(src) != set(dst):
        parts = ", ".join(sorted(set(src) ^ set(dst)))
        raise PolicyLoadError(f"the actor of {name} does not fit: other parts ({parts}); a "
                              "two-mode gear-head actor cannot be fine-tuned by SAC")
    shapes_src = {k: tuple(v.shape) for k, v in src.items()}
    shapes_dst = {k: tuple(v.shape) for k, v in dst.items()}
    if shapes_src != shapes_dst:
        raise PolicyLoadError(
            f"the actor of {name} does not fit: its layers {_layer_shapes(shapes_src)} vs "
            f"{_layer_shapes(shapes_dst)} (pass the same --net)"
        )
    target.actor.load_state_dict(src)


def _layer_shapes(shapes: dict[str, tuple[int, ...]]) -> list[tuple[int, ...]]:
    return [s for k, s in shapes.items() if k.endswith("weight")]
