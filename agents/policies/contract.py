"""The one contract every parking policy meets, and what it reports about an episode.

The rollout (:func:`agents.evaluation.rollout.run_episode`), the dataset collector and
the benchmark drive every policy (the planner-based expert, the SB3 and BC models)
through :class:`ParkingPolicy` alone, and read :class:`PolicyInfo` for what the policy
did: nothing is probed with ``getattr`` / ``hasattr``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class PlanRecord:
    """One planning call of a planner-based policy.

    Attributes:
        why: what asked for the plan (``"episode start"``, ``"replan"``, ``"correct"``).
        fallback: index of the fallback settings used (0: the settings as given).
        changes: the settings changes of that fallback.
        status: the plan's status (``"converged"``, ...).
        reason: the planner's reason for the status.
        time_s: wall time of the call (s).
        path_length_m: the plan's path length (m; NaN without a trajectory).
        cusps: the plan's cusps (see :func:`park_env.kinematics.count_cusps`).
    """

    why: str
    fallback: int
    changes: dict[str, Any]
    status: str
    reason: str
    time_s: float
    path_length_m: float = math.nan
    cusps: int = 0


@dataclass(frozen=True)
class PolicyInfo:
    """What a policy did in the current episode (since its last :meth:`ParkingPolicy.reset`).

    Learned policies do not plan: they report the defaults (no planning, never gave up).

    Attributes:
        planning_time_s: wall time spent planning this episode (s).
        planner_calls: planning calls this episode.
        replans: replans after a tracking error.
        corrections: corrective plans after stopping off the goal.
        gave_up: the policy gave up (no plan) and holds the car still.
        gave_up_reason: why it gave up (``""`` when it did not).
        plans: every planning call of the episode, in order.
    """

    planning_time_s: float = 0.0
    planner_calls: int = 0
    replans: int = 0
    corrections: int = 0
    gave_up: bool = False
    gave_up_reason: str = ""
    plans: tuple[PlanRecord, ...] = field(default_factory=tuple)

    @property
    def first_plan(self) -> PlanRecord | None:
        """The episode's first planning call, if any."""
        return self.plans[0] if self.plans else None


@runtime_checkable
class ParkingPolicy(Protocol):
    """A policy the rollout can drive.

    ``reset()`` is called after each ``env.reset``; ``policy(obs)`` returns the env
    action; ``done`` says the policy has finished the episode (parked or given up) and
    holds the car still (learned policies never say so); ``info`` is the episode's
    :class:`PolicyInfo`; ``planned_poses`` are the rear-axle poses (N, 3) (m, m, rad) of
    the path being followed, drawn on renders, or ``None``.
    """

    def reset(self) -> None: ...

    def __call__(self, observation: Any) -> np.ndarray: ...

    @property
    def done(self) -> bool: ...

    @property
    def info(self) -> PolicyInfo: ...

    @property
    def planned_poses(self) -> np.ndarray | None: ...
