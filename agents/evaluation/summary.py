"""The summary of seeded episodes: the one place where rates and means over
:class:`~agents.evaluation.rollout.EpisodeResult` records are taken.

``agents.evaluate``'s report, the benchmark's table rows and ``agents.train_rl``'s
evaluations all read an :class:`EpisodeSummary`, so a rate or a mean means the same in
each. Means skip values that are not finite (an episode that never parked has no time
to park), so each mean is over the episodes that have the value; the ``success_...``
means are over the successful episodes only (the benchmark's columns, which compare
methods on what they achieved), the plain ones over every episode. Success and crash
rates come with their 95 % Wilson score interval (:func:`rate_interval`): from 200
episodes a measured 97 % says the rate lies in 93.6-98.6 %, and two policies' rates are
told apart only where their intervals do not overlap.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from agents.evaluation.rollout import EpisodeResult

#: Confidence of the intervals on rates.
CONFIDENCE = 0.95


def rate_interval(count: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The Wilson score interval (scipy's ``binomtest``) of a rate of ``count`` in ``n``
    independent episodes: where the true rate lies with ``confidence``. Unlike the normal
    approximation it stays inside [0, 1] and is not empty at 0 or ``n`` successes.

    Raises:
        ValueError: ``n`` < 1 or ``count`` outside [0, n].
    """
    from scipy.stats import binomtest  # scipy.stats takes 0.3 s to import: only when asked

    if n < 1 or not 0 <= count <= n:
        raise ValueError(f"a rate needs 0 <= count <= n and n >= 1, got {count} of {n}")
    ci = binomtest(count, n).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)


def finite_mean(values: Iterable[float | None]) -> float:
    """The mean of the finite values (NaN when there are none)."""
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.mean(finite)) if finite else math.nan


@dataclass(frozen=True)
class EpisodeSummary:
    """Rates (in [0, 1]) and means over a set of episodes; NaN where no episode has a value.

    Lengths in m, times in s, angles in deg. ``failures`` counts the failure classes
    (``{"crash": 2, ...}``; parked episodes are not counted). ``success_interval`` and
    ``crash_interval`` are the rates' :data:`CONFIDENCE` intervals (:func:`rate_interval`).
    """

    episodes: int
    success_rate: float
    parked_rate: float
    crash_rate: float
    success_interval: tuple[float, float]
    crash_interval: tuple[float, float]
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


def rate_text(report: dict[str, Any], name: str) -> str:
    """``"97.0 % (93.6-98.6)"``: the rate ``{name}_rate`` of a report or summary dict with
    its interval (computed from the rate and ``episodes`` for a report written before
    reports held intervals)."""
    rate, n = report[f"{name}_rate"], int(report["episodes"])
    low, high = report.get(f"{name}_interval") or rate_interval(round(rate * n), n)
    return f"{100 * rate:.1f} % ({100 * low:.1f}\u2013{100 * high:.1f})"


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
    crashes = sum(r.crashed for r in results)
    return EpisodeSummary(
        episodes=n,
        success_rate=len(succeeded) / n,
        parked_rate=len(parked) / n,
        crash_rate=crashes / n,
        success_interval=rate_interval(len(succeeded), n),
        crash_interval=rate_interval(crashes, n),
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
