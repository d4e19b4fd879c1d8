"""A learned policy made exactly symmetric in ``parking-v0``'s lot: it acts on the four
images of what it sees and takes their middle action.

The lot is symmetric about both of its axes (:mod:`agents.learning.symmetry`): the
mirror image of an episode is an episode of the same env, and the right action there is
the image of the right action here. A network fitted on labels and their images
(``--mirror-labels``) is only nearly so: the four images of one state get four slightly
different actions, and now and then one of them is wrong (a corner cut into a parked
car). :class:`SymmetrisedPolicy` asks the network once for all four images (one batch),
maps each action back (a mirror negates the steering) and returns, per action entry,
the mean of the middle two of the four: a trimmed mean, which no single image can drag
far. The four actions form one orbit of the lot's symmetry group whatever the state is,
so the policy is equivariant by construction: the action in a mirrored state is the
mirrored action.

:func:`agents.policies.factory.make_policy` wraps a model in it when asked
(``symmetrise=True``, ``agents.evaluate --symmetrise``) or when the ``run.json`` beside
the model says ``"symmetrise": true`` (``agents.dagger --symmetrise`` writes it).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from agents.learning.symmetry import IMAGES, SYMMETRIC_ENV, mirrored
from agents.policies.sb3 import PolicyLoadError, SB3Policy

if TYPE_CHECKING:
    import gymnasium as gym

#: Whether each of the four images (the identity first, then :data:`IMAGES`) is a
#: mirror, which negates the steering.
_REFLECTS = np.array([False] + [sx * sy < 0 for sx, sy in IMAGES])


def symmetrised(policy: SB3Policy, env: gym.Env | None = None) -> SymmetrisedPolicy:
    """``policy`` acting on the lot's four images of each observation.

    Raises:
        PolicyLoadError: ``env`` is given and is not ``parking-v0``, whose lot is symmetric.
    """
    check_symmetric_lot(env)
    return SymmetrisedPolicy(policy.model, policy.path, policy.algo)


def check_symmetric_lot(env: gym.Env | None) -> None:
    """Raise :class:`PolicyLoadError` unless ``env`` is ``None`` or ``parking-v0``, whose
    lot is symmetric."""
    env_id = env.spec.id if env is not None and env.spec is not None else None
    if env is not None and env_id != SYMMETRIC_ENV:
        raise PolicyLoadError(f"a symmetrised policy needs {SYMMETRIC_ENV}'s symmetric lot, "
                              f"not {env_id!r}")


def as_batch(observation: Any) -> tuple[dict[str, np.ndarray], bool]:
    """One observation dict or a batch of them as a batch, and whether it was one."""
    single = np.ndim(observation["observation"]) == 1
    return ({key: np.asarray(value)[None] if single else np.asarray(value)
             for key, value in observation.items()}, single)


def lot_images_of(batch: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The batch (R rows) followed by its three images in the lot (4 R rows)."""
    rows = len(batch["observation"])
    no_labels = np.zeros((rows, 2), dtype=np.float32)
    images = [batch] + [mirrored(batch, no_labels, sx, sy)[0] for sx, sy in IMAGES]
    return {key: np.concatenate([image[key] for image in images]) for key in batch}


def symmetric_action(image_actions: np.ndarray, rows: int) -> np.ndarray:
    """The actions (4 R, 2) taken on :func:`lot_images_of` a batch, mapped back into this
    lot (a mirror negates the steering) and reduced to the mean of the middle two of each
    row's four (R, 2, float32)."""
    actions = np.asarray(image_actions, dtype=np.float64).reshape(len(_REFLECTS), rows, -1)
    actions[_REFLECTS, :, 1] *= -1.0  # [acceleration, steering] back in this lot
    return np.median(actions, axis=0).astype(np.float32)  # the middle two's mean


class SymmetrisedPolicy(SB3Policy):
    """An :class:`SB3Policy` acting on the four images of each observation (module doc)."""

    symmetrise = True

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """SB3's ``predict`` for one observation dict or a batch of them."""
        batch, single = as_batch(observation)
        actions, _ = self.model.predict(lot_images_of(batch), deterministic=deterministic)
        action = symmetric_action(np.asarray(actions), len(batch["observation"]))
        return (action[0] if single else action), state

    def __repr__(self) -> str:
        return f"SymmetrisedPolicy({self.algo.upper()}, {str(self.path) if self.path else None!r})"
