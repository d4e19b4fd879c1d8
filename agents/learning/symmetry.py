"""The mirror symmetries of highway-env's parking lot, as more labels for a fit.

``parking-v0``'s lot is symmetric about both of its axes: its two rows of spots lie at
``y = +-10 ... +-18`` m, their centres at ``x = -26, -22, ..., 26`` m, the walls likewise,
and the car starts at the origin with any heading; parked cars and goals fill random
spots. The mirror image of an episode about the ``y`` axis (``x -> -x``, heading ``h ->
pi - h``), about the ``x`` axis (``y -> -y``, ``h -> -h``) or both (a half turn) is
therefore an episode of the same env, and the image of the expert's label does in the
mirrored episode what the label did in its own: the acceleration unchanged, the steering
negated by a mirror (not by the half turn). (The expert planning the mirrored scene
afresh might pick another, equally good manoeuvre.) :func:`lot_images` adds those three
images of every labelled state: four times the fit's data from the same expert labels.

In the ``lidar`` observation (:mod:`agents.common.observations`) the kinematic rows
``[x, y, vx, vy, cos_h, sin_h]`` of ``observation``, ``achieved_goal`` and
``desired_goal`` change sign column by column; the beams, in the car's frame from
straight ahead counter-clockwise, swap left and right under a mirror (beam ``j`` becomes
beam ``-j mod n``) and stay under the half turn; ``gear`` (the direction the car last
moved in) stays. The parked ``neighbours``, in the car's frame too, keep their order (by
distance) and change the sign of ``left`` and ``sin 2a`` under a mirror.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from agents.common.observations import GEAR_KEY, NEIGHBOUR_FEATURES, NEIGHBOURS_KEY, RANGES_KEY

#: The env whose lot has these symmetries.
SYMMETRIC_ENV = "parking-v0"
#: The goal dict's kinematic keys, rows ``[x, y, vx, vy, cos_h, sin_h]``.
KINEMATIC_KEYS = ("observation", "achieved_goal", "desired_goal")
#: (sign of x, sign of y) of the three images: mirror about the y axis, about the x
#: axis, and both (a half turn about the origin).
IMAGES = ((-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0))
#: A mirror's factors of the ``neighbours`` columns: across the car and the doubled
#: relative heading's sine change sign.
NEIGHBOUR_MIRROR = np.array([-1.0 if f in ("left", "sin_2a") else 1.0
                             for f in NEIGHBOUR_FEATURES], dtype=np.float32)


def mirrored(observations: Mapping[str, np.ndarray], labels: np.ndarray, sx: float,
             sy: float) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The labelled states ``(observations, labels)`` (N rows each) seen in the lot
    turned by ``x -> sx x``, ``y -> sy y`` (signs +-1).

    Raises:
        ValueError: an observation key this module does not know how to turn.
    """
    unknown = set(observations) - {*KINEMATIC_KEYS, RANGES_KEY, GEAR_KEY, NEIGHBOURS_KEY}
    if unknown:
        raise ValueError(f"cannot mirror the observation keys {sorted(unknown)}")
    signs = np.array([sx, sy, sx, sy, sx, sy], dtype=np.float32)
    reflection = sx * sy < 0
    out: dict[str, np.ndarray] = {}
    for key, values in observations.items():
        values = np.asarray(values)
        if key in KINEMATIC_KEYS:
            out[key] = values * signs.astype(values.dtype)
        elif key == RANGES_KEY and reflection:
            beams = values.shape[1]
            out[key] = values[:, (-np.arange(beams)) % beams]
        elif key == NEIGHBOURS_KEY and reflection:
            out[key] = values * NEIGHBOUR_MIRROR.astype(values.dtype)
        else:
            out[key] = values.copy()
    actions = np.array(labels, copy=True)
    if reflection:
        actions[:, 1] = -actions[:, 1]  # [acceleration, steering]: a mirror steers the other way
    return out, actions


def lot_images(observations: Mapping[str, np.ndarray], labels: np.ndarray
               ) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """``(observations, labels)`` followed by their three mirror images (4 N rows)."""
    images = [(dict(observations), np.asarray(labels))]
    images += [mirrored(observations, labels, sx, sy) for sx, sy in IMAGES]
    return ({key: np.concatenate([obs[key] for obs, _ in images]) for key in observations},
            np.concatenate([act for _, act in images]))
