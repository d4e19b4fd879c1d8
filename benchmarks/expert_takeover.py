"""Where a learned policy's crashes become unavoidable: the latest step from which the
expert, taking the wheel, still parks.

Usage::

    python benchmarks/expert_takeover.py RECORD.json [RECORD.json ...] [--back 10]
        [--label '{"rest_speed": 0.1, "keep_gear_speed": 0.3}'] [--json OUT.json]

Each record is an ``agents evaluate`` JSON of highway-env's ``parking-v0`` with its
``per_episode`` list, made without perturbations. Every crashed episode is replayed from
its seed: the record's policy drives (it and the env are deterministic, so the replay
crashes at the recorded step), its actions are kept, and then the episode is replayed
again with the expert taking over at step ``k``, for ``k`` = the crash step, one step
earlier, and so on, until the expert parks or ``--back`` steps have been tried. The
expert is DAgger's labeller (:class:`agents.expert.labeller.ExpertLabeller`, with the
``--label`` settings): its actions are the labels a DAgger round trains on.

The table gives per crash the crash step, how many steps before it the expert could
still park (0: even from the state the crashing action was taken in), the car's speed
and the lidar's nearest return there, and the policy's and the expert's actions at the
crash step: whether the crashes are lost long before (the policy drove into a trap) or
only in the last actions (a local error of the policy near an obstacle).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Takeover:
    """One crash replayed: the step it crashed at (0-based), the steps before it from
    which the expert still parks (``None``: not within the steps tried), the car's speed
    (m/s) and the nearest lidar return (m) at the crash step, and the policy's and the
    expert's actions there."""

    seed: int
    crash_step: int
    rescue_steps_before: int | None
    speed_mps: float
    nearest_m: float
    policy_action: tuple[float, ...]
    expert_action: tuple[float, ...]


def drive(env: Any, seed: int, actions: Sequence[np.ndarray], policy: Any, labeller: Any,
          takeover: int | None, limit: int) -> tuple[str, int, list[np.ndarray], list[Any]]:
    """One episode of seed ``seed``: ``actions`` replayed, then ``policy`` drives, or from
    step ``takeover`` on the ``labeller``'s expert. Returns the outcome (``"crash"``,
    ``"success"``, ``"end"`` or ``"limit"``), its last step, the actions taken and the
    observation each was taken in."""
    obs, _ = env.reset(seed=seed)
    labeller.reset()
    policy.reset()
    taken: list[np.ndarray] = []
    seen: list[Any] = []
    for step in range(limit):
        if takeover is not None and step >= takeover:
            action = labeller.label(obs, learner_drove=step == takeover).action
        elif step < len(actions):
            action = actions[step]
        else:
            action = np.asarray(policy(obs), dtype=np.float32).reshape(env.action_space.shape)
        taken.append(np.asarray(action, dtype=np.float32))
        seen.append(obs)
        obs, _, terminated, truncated, info = env.step(action)
        if info.get("crashed"):
            return "crash", step, taken, seen
        if terminated or truncated:
            return ("success" if info.get("is_success") else "end"), step, taken, seen
    return "limit", limit - 1, taken, seen


def replay_crash(env: Any, seed: int, policy: Any, labeller: Any, back: int, limit: int,
                 range_m: float) -> Takeover | None:
    """The :class:`Takeover` of seed ``seed``'s crash (``None``: the replay does not
    crash, so the record was not made by this policy and env)."""
    outcome, crash_step, actions, seen = drive(env, seed, [], policy, labeller, None, limit)
    if outcome != "crash":
        return None
    env.reset(seed=seed)  # the state of the crash step, for the expert's action and speed
    labeller.reset()
    for action in actions[:crash_step]:
        env.step(action)
    speed = float(abs(env.unwrapped.vehicle.speed))
    expert = labeller.label(seen[crash_step], learner_drove=True).action
    rescue = None
    for before in range(min(back, crash_step) + 1):
        result, *_ = drive(env, seed, actions, policy, labeller, crash_step - before, limit)
        if result == "success":
            rescue = before
            break
    return Takeover(seed, crash_step, rescue, speed,
                    float(np.min(seen[crash_step]["ranges"]) * range_m),
                    tuple(float(a) for a in actions[crash_step]),
                    tuple(float(a) for a in expert))


def table(takeovers: Sequence[Takeover], back: int) -> str:
    """Markdown rows, one per crash, and a last row counting them by rescue."""
    lines = ["| seed | crash step | expert parks from (steps before the crash) | speed m/s "
             "| nearest return m | policy action | expert action |",
             "|---|---|---|---|---|---|---|"]
    for t in takeovers:
        rescue = f"> {back}" if t.rescue_steps_before is None else str(t.rescue_steps_before)
        lines.append(f"| {t.seed} | {t.crash_step} | {rescue} | {t.speed_mps:.2f} | "
                     f"{t.nearest_m:.2f} | {np.round(t.policy_action, 2).tolist()} | "
                     f"{np.round(t.expert_action, 2).tolist()} |")
    within = [t.rescue_steps_before for t in takeovers if t.rescue_steps_before is not None]
    counts = ", ".join(f"{within.count(k)} from {k}" for k in sorted(set(within)))
    lines.append(f"\n{len(takeovers)} crashes; the expert parks {counts or 'none'}; "
                 f"{len(takeovers) - len(within)} not within {back} steps")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    from agents.common.observations import policy_observation
    from agents.expert.labeller import ExpertLabeller, LabelSettings
    from agents.policies.factory import make_policy

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("records", nargs="+", help="agents evaluate JSON with per_episode")
    parser.add_argument("--back", type=int, default=10,
                        help="most steps before a crash at which the expert takes over")
    parser.add_argument("--label", type=json.loads, default={},
                        help="JSON object: LabelSettings fields of the expert")
    parser.add_argument("--max-steps", type=int, default=100, help="episode step limit")
    parser.add_argument("--json", type=Path, help="write the takeovers here")
    args = parser.parse_args(argv)
    if args.back < 0 or args.max_steps < 1:
        parser.error("--back must be >= 0 and --max-steps >= 1")
    takeovers: list[Takeover] = []
    for path in args.records:
        record = json.loads(Path(path).read_text())
        if record.get("env") != "parking-v0" or "per_episode" not in record:
            parser.error(f"{path}: not a parking-v0 evaluation with per_episode")
        if any(record.get("perturbations", {}).values()):
            parser.error(f"{path}: made with perturbations, which a replay cannot repeat")
        observation = policy_observation(record["policy"])
        env = observation.make_env("parking-v0", record.get("config") or {})
        env.reset(seed=0)  # highway-env builds its road on reset
        policy = make_policy(record["policy"], env, symmetrise=record.get("symmetrised"))
        labeller = ExpertLabeller(env, settings=LabelSettings(**args.label))
        for episode in record["per_episode"]:
            if not episode["crashed"]:
                continue
            takeover = replay_crash(env, int(episode["seed"]), policy, labeller, args.back,
                                    args.max_steps, observation.highway_range_m)
            if takeover is None:
                parser.error(f"{path}: seed {episode['seed']} does not crash on replay")
            takeovers.append(takeover)
            print(f"seed {takeover.seed}: crash at step {takeover.crash_step}, expert parks "
                  f"from {takeover.rescue_steps_before} step(s) before", flush=True)
    print(table(takeovers, args.back))
    if args.json:
        args.json.write_text(json.dumps([asdict(t) for t in takeovers], indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
