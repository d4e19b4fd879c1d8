"""The benchmark's scenes: highway-env's ``parking-v0`` (empty and with parked cars) and
park_env's paper reverse and parallel scenes, bay and kerb-side parallel gap."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class Scene:
    """One benchmark scene: an env id with its config.

    Attributes:
        name: short name (table rows, file names, ``--scenes``).
        label: what the table and plots call it.
        env_id: Gymnasium id.
        config: env config (highway-env ``config`` / park_env keywords).
        bc_run: the folder under ``--bc`` whose policy runs on this scene.
        learned_run: the folder under ``--dagger``, ``--bc-lidar`` and ``--sb3-lidar``
            whose policy runs on this scene (``""``: the scene's name).
        skipped: methods not run on this scene unless ``--methods`` names them, with why.
    """

    name: str
    label: str
    env_id: str
    config: dict[str, Any] = field(default_factory=dict)
    bc_run: str = ""
    learned_run: str = ""
    skipped: dict[str, str] = field(default_factory=dict)

    @property
    def bc_folder(self) -> str:
        return self.bc_run or self.name

    @property
    def learned_folder(self) -> str:
        return self.learned_run or self.name


#: Why the lidar learners do not run on the paper's scenes.
_NO_LIDAR_POLICY = ("not in the default run: no lidar policy is trained for the paper's "
                    "scenes (the targets are parking-v0, Bay-v0 and Parallel-v0)")
#: Why the lidar learners do not run on a target scene yet.
_LIDAR_NOT_COMMITTED = ("not in the default run: no lidar policy for this scene is committed "
                        "in benchmarks/baselines yet")
#: The learners that see the lidar observation.
LIDAR_METHODS = ("bc_lidar", "dagger", "sb3_lidar", "dagger_vote")
#: Why BC and SB3 with the lidar do not run on park_env's target scenes: there DAgger
#: returns its round 0, which is BC with the lidar on the expert's own episodes.
_DAGGER_IS_BC = ("not in the default run: DAgger's policy here is its round 0, BC with the "
                 "lidar on the expert's 50,000 labels (no other lidar policy is trained for "
                 "this scene)")
#: Why the fits' vote runs on the 10-car scene only.
_VOTE_CARS_ONLY = ("not in the default run: fits voting are committed for the 10-car scene "
                   "only, where one fit missed the target")
_NO_LIDAR_CONTRAST = {**dict.fromkeys(("bc_lidar", "sb3_lidar"), _LIDAR_NOT_COMMITTED),
                      "dagger_vote": _VOTE_CARS_ONLY}
_DAGGER_ONLY = {**dict.fromkeys(("bc_lidar", "sb3_lidar"), _DAGGER_IS_BC),
                "dagger_vote": _VOTE_CARS_ONLY}
_NO_LIDAR_TRAINED = dict.fromkeys(LIDAR_METHODS, _NO_LIDAR_POLICY)


SCENES = (
    Scene("parking", "parking-v0 (walls)", "parking-v0", skipped=_NO_LIDAR_CONTRAST),
    Scene("parking_cars", "parking-v0, 10 parked cars", "parking-v0", {"vehicles_count": 10},
          bc_run="parking"),
    Scene("paper_reverse", "paper reverse", "ParkEnv/PaperReverse-v0",
          skipped=_NO_LIDAR_TRAINED),
    Scene("paper_parallel", "paper parallel", "ParkEnv/PaperParallel-v0",
          skipped=_NO_LIDAR_TRAINED),
    Scene("bay", "bay between cars", "ParkEnv/Bay-v0", skipped=_DAGGER_ONLY),
    Scene("parallel", "parallel gap at a kerb", "ParkEnv/Parallel-v0",
          skipped={**_DAGGER_ONLY,
                   "scvx_linear": "not in the default run: from a straight line through the "
                                  "parked cars the expert plans 1-33 s an episode (16 s mean "
                                  "over 50 measured episodes)"}),
)
SCENE_BY_NAME = {s.name: s for s in SCENES}
