"""The summary of seeded episodes: the one place where rates and means over
:class:`~agents.evaluation.rollout.EpisodeResult` records are taken.

``agents.evaluate``'s report, the benchmark's table rows and ``agents.train_rl``'s
evaluations all read an :class:`EpisodeSummary`, so a rate or a mean means the same in
each. Means skip values that are not finite (an episode that never parked has no time
to park), so each mean is over the episodes that have the value; the ``success_...``
means are over the successful episodes only (the benchmark's columns, which compare
methods on what they achieved), the plain ones over every episode.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from agents.evaluation.rollout import EpisodeResult


def finite_mean(values: Iterable[float | None]) -> float:
    """The mean of the finite values (NaN when there are none)."""
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.mean(finite)) if finite else math.nan


@dataclass(frozen=True)
class EpisodeSummary:
    """Rates (in [0, 1]) and means over a set of episodes; NaN where no episode has a value.

    Lengths in m, times in s, angles in deg. ``failures`` counts the failure classes
    (``{"crash": 2, ...}``; parked episodes are not counted).
    """

    episodes: int
    success_rate: float
    parked_rate: float
    crash_rate: float
    mean_path_length_m: float
    mean_success_path_length_m: float
    mean_plan_path_length_m: float
    mean_time_to_park_s: float
    mean_time_to_success_s: float
    mean_cusps: float
    mean_success_cusps: float
    mean_plan_cusps: float
    mean_planning_time_s: float
    max_planning_time_s: float
    mean_first_planning_time_s: float
    mean_final_position_error_m: float
    max_final_position_error_m: float
    mean_final_heading_error_deg: float
    max_final_heading_error_deg: float
    planner_failure_rate: float
    replan_rate: float
    correction_rate: float
    policy_ms_per_step: float
    mean_return: float
    mean_episode_steps: float
    failures: dict[str, int]

    def to_report(self) -> dict[str, Any]:
        """The summary as a JSON-ready dict: the field names, ``None`` for NaN."""
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in asdict(self).items()}


def summarise(results: Sequence[EpisodeResult]) -> EpisodeSummary:
    """The :class:`EpisodeSummary` of ``results`` (see the module doc for which episodes
    each mean is over).

    Raises:
        ValueError: ``results`` is empty.
    """
    n = len(results)
    if n == 0:
        raise ValueError("no episodes to summarise")
    succeeded = [r for r in results if r.success]
    parked = [r for r in results if r.parked]
    planning = [r.planning_time_s for r in results]
    steps = sum(r.steps for r in results)
    return EpisodeSummary(
        episodes=n,
        success_rate=len(succeeded) / n,
        parked_rate=len(parked) / n,
        crash_rate=sum(r.crashed for r in results) / n,
        mean_path_length_m=finite_mean(r.path_length_m for r in results),
        mean_success_path_length_m=finite_mean(r.path_length_m for r in succeeded),
        mean_plan_path_length_m=finite_mean(r.plan_path_length_m for r in results),
        mean_time_to_park_s=finite_mean(r.time_to_park_s for r in parked),
        mean_time_to_success_s=finite_mean(r.time_to_success_s for r in succeeded),
        mean_cusps=finite_mean(float(r.cusps) for r in results),
        mean_success_cusps=finite_mean(float(r.cusps) for r in succeeded),
        mean_plan_cusps=finite_mean(float(r.plan_cusps) for r in results),
        mean_planning_time_s=finite_mean(planning),
        max_planning_time_s=float(max(planning)),
        mean_first_planning_time_s=finite_mean(r.first_planning_time_s for r in results
                                               if r.planner_calls),
        mean_final_position_error_m=finite_mean(r.final_position_error_m for r in results),
        max_final_position_error_m=float(max(r.final_position_error_m for r in results)),
        mean_final_heading_error_deg=finite_mean(r.final_heading_error_deg for r in results),
        max_final_heading_error_deg=float(max(r.final_heading_error_deg for r in results)),
        planner_failure_rate=sum(r.failure == "planner" for r in results) / n,
        replan_rate=sum(r.replans > 0 for r in results) / n,
        correction_rate=sum(r.corrections > 0 for r in results) / n,
        policy_ms_per_step=1e3 * sum(r.policy_time_s for r in results) / max(steps, 1),
        mean_return=finite_mean(r.episode_return for r in results),
        mean_episode_steps=steps / n,
        failures=dict(Counter(r.failure for r in results if r.failure)),
    )
