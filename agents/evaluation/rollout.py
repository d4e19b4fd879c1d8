"""One seeded episode of a policy in an env (summaries: :mod:`agents.evaluation.summary`).

Episode ``i`` is ``env.reset(seed=S + i)``. Per episode :class:`EpisodeResult` holds:

* ``success`` — the env's own ``info["is_success"]`` was true at some step before any
  crash (highway-env's loose test; in highway-env it ends the episode).
* ``parked`` — the strict test (:mod:`park_env.goal`): within 0.1 m and 3 deg of the
  goal (rear axle) and stopped (|v| <= 0.05 m/s): park_env's ``info["is_parked"]``, the
  same test computed from the car's state in highway-env.
* ``crashed`` — ``info["crashed"]`` at any step.
* ``episode_return`` — the sum of the env's rewards over the episode's steps.
* driven path length of the rear axle (m), cusps driven (gear changes between
  stretches of at least :data:`~park_env.kinematics.CUSP_MIN_TRAVEL_M`, the definition
  the planner's ``Plan.cusps`` uses too), time to park (s), the first plan's length and
  cusps, planning time (s) and planner calls, and the failure class: ``"planner"`` (the
  policy gave up: no plan), ``"tracking"`` (stopped off the goal), ``"timeout"``
  (truncated while driving), ``"crash"``, or ``""`` when parked (or, with
  ``stop_at_success``, when the episode ended at the env's success).

So that the strict test can be measured, an episode does not end at the env's success
termination: it runs until the car is parked and the policy is done, a crash, the time
limit, or the policy stops for good. ``stop_at_success`` ends episodes at the env's own
termination instead (then ``parked`` is usually false in highway-env, whose success
fires metres before the goal).

park_env refuses ``step()`` after ``terminated=True``, so a park_env episode always
ends at its termination; to drive on past the loose success make the env with
``success_termination="none"``, as :func:`agents.common.envs.rollout_config` does for
``agents.evaluate`` and the benchmark (the rollout's numbers are the same: that setting
changes only the ``terminated`` flag). highway-env keeps simulating after its own
termination, and the rollout drives on there as before.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import gymnasium as gym

from agents.evaluation.video import FrameRecorder, render_frame
from agents.expert.adapters import EnvAdapter, make_adapter
from agents.policies.contract import ParkingPolicy
from park_env.envs.parking import ParkingEnv
from park_env.goal import STRICT_PARKING, heading_error
from park_env.kinematics import count_cusps

#: Moves shorter than this in one step (m) are standing still (no gear, no length).
STANDING_STEP_M = 1e-4


@dataclass(frozen=True)
class EpisodeResult:
    """One evaluated episode (lengths in m, times in s, angles in deg; see the module doc).

    ``planning_time_s`` is the planning time the policy reports (``PolicyInfo``; 0 for
    learned policies); ``policy_time_s`` is the wall time of every ``policy(obs)`` call,
    measured here for every policy.
    """

    seed: int
    success: bool
    parked: bool
    crashed: bool
    steps: int
    episode_return: float
    time_to_park_s: float
    time_to_success_s: float
    path_length_m: float
    cusps: int
    final_position_error_m: float
    final_heading_error_deg: float
    plan_status: str
    plan_path_length_m: float
    plan_cusps: int
    planning_time_s: float
    first_planning_time_s: float
    planner_calls: int
    policy_time_s: float
    replans: int
    corrections: int
    gave_up: bool
    failure: str
    reason: str


_FLOAT_FIELDS = {f.name for f in fields(EpisodeResult) if f.type in ("float", float)}


def episode_from_record(row: Mapping[str, Any]) -> EpisodeResult:
    """The :class:`EpisodeResult` of a record of one: a report's ``per_episode`` dict or
    an ``episodes.csv`` row (other keys, such as its scene and method, left out; JSON's
    ``null`` back to NaN)."""
    return EpisodeResult(**{f.name: (math.nan if f.name in _FLOAT_FIELDS and row[f.name] is None
                                     else row[f.name]) for f in fields(EpisodeResult)})


def run_episode(env: gym.Env, policy: ParkingPolicy, seed: int, stop_at_success: bool = False,
                adapter: EnvAdapter | None = None,
                recorder: FrameRecorder | None = None,
                trace: list[tuple[float, float, float]] | None = None) -> EpisodeResult:
    """Roll out one seeded episode (see the module doc for when it ends).

    ``adapter`` reads the car's state (default: :func:`~agents.expert.adapters.make_adapter`
    of ``env``). With a ``recorder`` (the env made with ``render_mode="rgb_array"``) the
    frames it wants are rendered after the reset and after each action, and the last one
    always. With a ``trace`` list, the rear-axle pose ``(x, y, heading)`` (m, m, rad)
    after the reset and after every step is appended to it.
    """
    obs, info = env.reset(seed=seed)
    policy.reset()
    ends_at_termination = isinstance(env.unwrapped, ParkingEnv)  # no step() after the end
    adapter = adapter or make_adapter(env)
    if recorder is not None:
        adapter.show_path(None)  # park_env keeps the last episode's path over a reset
        recorder.add(0, render_frame(env, policy.planned_poses))
    dt = adapter.dt
    state = adapter.state()
    if trace is not None:
        trace.append((state.x, state.y, state.heading))
    success = crashed = parked = ended_by_env = False
    t_park = t_success = math.nan
    length = 0.0
    gears: list[int] = []  # per step: +1 forward, -1 reverse, 0 standing
    travel: list[float] = []  # per step: distance moved (m)
    steps = 0
    episode_return = 0.0
    policy_time = 0.0
    while True:
        t_call = time.perf_counter()
        action = policy(obs)
        policy_time += time.perf_counter() - t_call
        obs, reward, terminated, truncated, info = env.step(action)
        steps += 1
        episode_return += float(reward)
        new = adapter.state()
        if trace is not None:
            trace.append((new.x, new.y, new.heading))
        dx, dy = new.x - state.x, new.y - state.y
        moved = math.hypot(dx, dy)
        if moved > STANDING_STEP_M:
            length += moved
            gears.append(1 if dx * math.cos(state.heading) + dy * math.sin(state.heading) >= 0
                         else -1)
            travel.append(moved)
        state = new
        if recorder is not None and recorder.wants(steps):
            recorder.add(steps, render_frame(env, policy.planned_poses))
        crashed = crashed or bool(info.get("crashed", False))
        if not crashed and bool(info.get("is_success", False)) and not success:
            success, t_success = True, steps * dt
        parked_now = bool(info["is_parked"]) if "is_parked" in info else adapter.is_parked()
        parked_now = parked_now and not crashed
        if parked_now and math.isnan(t_park):
            t_park = steps * dt
        parked = parked_now
        if crashed or truncated:
            break
        if terminated and (stop_at_success or ends_at_termination):
            ended_by_env = True
            break
        if policy.done and abs(state.speed) <= STRICT_PARKING.speed:
            break  # parked and holding, or given up and stopped: nothing more happens
    if recorder is not None:
        recorder.finish(steps, render_frame(env, policy.planned_poses))
    if not parked:
        t_park = math.nan
    report = policy.info
    first = report.first_plan
    goal = adapter.goal()
    if parked:
        failure = ""
    elif crashed:
        failure = "crash"
    elif stop_at_success and success:
        failure = ""  # ended at the env's own success, as asked
    elif ended_by_env and success:
        failure = ""  # park_env's episode ended at its success termination
    elif report.gave_up:
        failure = "planner"
    elif truncated and not policy.done:
        failure = "timeout"
    else:
        failure = "tracking"
    reason = report.gave_up_reason
    if failure == "planner" and not reason and report.plans:
        reason = report.plans[-1].reason
    return EpisodeResult(
        seed=seed, success=success, parked=parked, crashed=crashed, steps=steps,
        episode_return=episode_return,
        time_to_park_s=t_park, time_to_success_s=t_success,
        path_length_m=length, cusps=count_cusps(gears, travel),
        final_position_error_m=math.hypot(state.x - goal[0], state.y - goal[1]),
        final_heading_error_deg=math.degrees(heading_error(state.heading, goal[2])),
        plan_status=first.status if first else "",
        plan_path_length_m=float(first.path_length_m) if first else math.nan,
        plan_cusps=first.cusps if first else 0,
        planning_time_s=report.planning_time_s,
        first_planning_time_s=first.time_s if first else 0.0,
        planner_calls=report.planner_calls,
        policy_time_s=policy_time,
        replans=report.replans,
        corrections=report.corrections,
        gave_up=report.gave_up, failure=failure, reason=reason,
    )
