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
        skipped: methods not run on this scene unless ``--methods`` names them, with why.
    """

    name: str
    label: str
    env_id: str
    config: dict[str, Any] = field(default_factory=dict)
    bc_run: str = ""
    skipped: dict[str, str] = field(default_factory=dict)

    @property
    def bc_folder(self) -> str:
        return self.bc_run or self.name


SCENES = (
    Scene("parking", "parking-v0 (walls)", "parking-v0"),
    Scene("parking_cars", "parking-v0, 10 parked cars", "parking-v0", {"vehicles_count": 10},
          bc_run="parking"),
    Scene("paper_reverse", "paper reverse", "ParkEnv/PaperReverse-v0"),
    Scene("paper_parallel", "paper parallel", "ParkEnv/PaperParallel-v0"),
    Scene("bay", "bay between cars", "ParkEnv/Bay-v0"),
    Scene("parallel", "parallel gap at a kerb", "ParkEnv/Parallel-v0",
          skipped={"scvx_linear": "not in the default run: from a straight line through the "
                                  "parked cars the expert plans 1-33 s an episode (16 s mean "
                                  "over 50 measured episodes)"}),
)
SCENE_BY_NAME = {s.name: s for s in SCENES}
