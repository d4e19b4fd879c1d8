"""Run a policy on seeded episodes and report how well it parks.

    python -m agents.evaluate --policy expert --env ParkEnv/Bay-v0 --episodes 20 --seed 0
    python -m agents.evaluate --policy expert --env parking-v0 --config '{"vehicles_count": 10}' \\
        --episodes 20 --seed 0 --json out/eval_parking.json
    python -m agents.evaluate --env ParkEnv/PaperReverse-v0 --episodes 1 --video out/reverse.gif

Episode ``i`` is ``env.reset(seed=S + i)``. ``ParkEnv/...`` ids are made with
``gymnasium.make(id, **config)``; any other id (highway-env's ``parking-v0``) with
``gymnasium.make(id, config=config)`` after ``import highway_env``.

Per episode the report holds:

* ``success`` — the env's own ``info["is_success"]`` was true at some step before any
  crash (highway-env's loose test; in highway-env it ends the episode).
* ``parked`` — the strict test: within 0.1 m and 3 deg of the goal (rear axle) and
  stopped (|v| <= 0.05 m/s): park_env's ``info["is_parked"]``, the same test computed from
  the car's state in highway-env.
* ``crashed`` — ``info["crashed"]`` at any step.
* driven path length of the rear axle (m), cusps driven (gear changes between
  stretches of at least 5 cm), time to park (s), the first plan's length and cusps,
  planning time (s) and planner calls, and the failure class:
  ``"planner"`` (the policy gave up: no plan), ``"tracking"`` (stopped off the goal),
  ``"timeout"`` (truncated while driving), ``"crash"``, or ``""`` when parked (or, with
  ``--stop-at-success``, when the episode ended at the env's success).

So that the strict test can be measured, an episode does not end at the env's success
termination: it runs until the car is parked and the policy is done, a crash, the time
limit, or the policy stops for good. ``--stop-at-success`` ends episodes at the env's own
termination instead (then ``parked`` is usually false in highway-env, whose success
fires metres before the goal).

``--video OUT.gif|OUT.mp4`` renders the first episode (``--video-episodes K``: the first
K, ``0``: all, one after another in one file) with the env's ``rgb_array`` rendering and
the planned path drawn on top (see :mod:`agents.video`); frames are subsampled to at
most ``--video-max-frames`` (150) and scaled to at most 480 px wide. Rendering changes
neither the env nor the policy's actions (only the wall time).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.adapters import EnvAdapter, make_adapter
from agents.video import (
    FrameRecorder,
    VideoError,
    VideoSettings,
    check_video_path,
    prepare_headless,
    render_frame,
    write_video,
)

log = logging.getLogger(__name__)

#: Driven cusps count gear changes between stretches of at least this travel (m), so the
#: centimetre creep that settles the car on the goal is not counted as a manoeuvre.
CUSP_MIN_TRAVEL_M = 0.05


@dataclass(frozen=True)
class EpisodeResult:
    """One evaluated episode (lengths in m, times in s, angles in deg)."""

    seed: int
    success: bool
    parked: bool
    crashed: bool
    steps: int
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


class EnvIdError(ValueError):
    """An env id that Gymnasium cannot make (the message names it)."""


def make_env(env_id: str, config: dict[str, Any] | None = None, **kwargs: Any) -> gym.Env:
    """``gymnasium.make`` for park_env ids (config as keywords) and highway-env ids
    (``config=``).

    Raises:
        EnvIdError: the id is not registered (or Gymnasium refuses it otherwise).
    """
    config = dict(config or {})
    if env_id.startswith("ParkEnv/"):
        import park_env  # noqa: F401  (registers the ids)

        make_kwargs = {**config, **kwargs}
    else:
        try:
            import highway_env  # noqa: F401  (registers parking-v0 and friends)
        except ImportError:  # pragma: no cover - highway-env is a dependency
            log.warning("highway_env is not importable; trying gymnasium.make(%r) as is", env_id)
        make_kwargs = {"config": config, **kwargs} if config else dict(kwargs)
    try:
        return gym.make(env_id, **make_kwargs)
    except gym.error.Error as error:
        raise EnvIdError(f"cannot make env {env_id!r}: {error}") from error


def make_policy(name: str, env: gym.Env, planner: dict[str, Any] | None = None,
                tracker: dict[str, Any] | None = None,
                expert: dict[str, Any] | None = None) -> Any:
    """``"expert"`` (settings as plain dicts), or the path of a model zip or run folder
    written by ``agents.train_rl`` / ``agents.train_bc`` (loaded with SB3)."""
    if name != "expert":
        from agents.bc_policy import load_policy

        return load_policy(name, env)
    from agents.expert import ExpertPolicy, ExpertSettings
    from agents.tracking import TrackerSettings
    from planner import PlannerSettings

    return ExpertPolicy(
        env,
        planner_settings=PlannerSettings(**(planner or {})),
        tracker_settings=TrackerSettings(**(tracker or {})),
        settings=ExpertSettings(**(expert or {})),
    )


def _heading_error(state, goal) -> float:
    return abs(math.remainder(state.heading - goal[2], 2 * math.pi))


def run_episode(env: gym.Env, policy: Any, seed: int, stop_at_success: bool = False,
                adapter: EnvAdapter | None = None,
                recorder: FrameRecorder | None = None,
                trace: list[tuple[float, float, float]] | None = None) -> EpisodeResult:
    """Roll out one seeded episode (see the module doc for when it ends).

    With a ``recorder`` (the env made with ``render_mode="rgb_array"``) the frames it
    wants are rendered after the reset and after each action, and the last one always.
    With a ``trace`` list, the rear-axle pose ``(x, y, heading)`` (m, m, rad) after the
    reset and after every step is appended to it.
    """
    obs, info = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset()
    if recorder is not None:
        clear_overlay = getattr(env.unwrapped, "set_path_overlay", None)
        if clear_overlay is not None:
            clear_overlay(None)  # park_env keeps the last episode's path over a reset
        recorder.add(0, render_frame(env, policy))
    adapter = adapter or getattr(policy, "adapter", None) or make_adapter(env)
    dt = adapter.dt
    state = adapter.state()
    if trace is not None:
        trace.append((state.x, state.y, state.heading))
    success = crashed = parked = False
    t_park = t_success = math.nan
    length = 0.0
    runs: list[list[float]] = []  # [gear, travel m] of consecutive motion in one gear
    steps = 0
    policy_time = 0.0
    while True:
        t_call = time.perf_counter()
        action = policy(obs)
        policy_time += time.perf_counter() - t_call
        obs, _, terminated, truncated, info = env.step(action)
        steps += 1
        new = adapter.state()
        if trace is not None:
            trace.append((new.x, new.y, new.heading))
        dx, dy = new.x - state.x, new.y - state.y
        moved = math.hypot(dx, dy)
        if moved > 1e-4:
            length += moved
            g = 1 if dx * math.cos(state.heading) + dy * math.sin(state.heading) >= 0 else -1
            if runs and runs[-1][0] == g:
                runs[-1][1] += moved
            else:
                runs.append([g, moved])
        state = new
        if recorder is not None and recorder.wants(steps):
            recorder.add(steps, render_frame(env, policy))
        crashed = crashed or bool(info.get("crashed", False))
        if not crashed and bool(info.get("is_success", False)) and not success:
            success, t_success = True, steps * dt
        parked_now = bool(info["is_parked"]) if "is_parked" in info else adapter.is_parked()
        parked_now = parked_now and not crashed
        if parked_now and math.isnan(t_park):
            t_park = steps * dt
        parked = parked_now
        policy_done = bool(getattr(policy, "done", False))
        if crashed or truncated:
            break
        if terminated and stop_at_success:
            break
        if policy_done and abs(state.speed) <= 0.05:
            break  # parked and holding, or given up and stopped: nothing more happens
    if recorder is not None:
        recorder.finish(steps, render_frame(env, policy))
    if not parked:
        t_park = math.nan
    gears = [g for g, travel in runs if travel >= CUSP_MIN_TRAVEL_M]
    cusps = sum(a != b for a, b in zip(gears, gears[1:], strict=False))
    info_p: dict[str, Any] = dict(getattr(policy, "last_info", {}) or {})
    plans = info_p.get("plans") or []
    goal = adapter.goal()
    gave_up = bool(info_p.get("gave_up", False))
    if parked:
        failure = ""
    elif crashed:
        failure = "crash"
    elif stop_at_success and success:
        failure = ""  # ended at the env's own success, as asked
    elif gave_up:
        failure = "planner"
    elif truncated and not bool(getattr(policy, "done", False)):
        failure = "timeout"
    else:
        failure = "tracking"
    reason = info_p.get("gave_up_reason") or ""
    if failure == "planner" and not reason and plans:
        reason = str(plans[-1].get("reason", ""))
    return EpisodeResult(
        seed=seed, success=success, parked=parked, crashed=crashed, steps=steps,
        time_to_park_s=t_park, time_to_success_s=t_success,
        path_length_m=length, cusps=cusps,
        final_position_error_m=math.hypot(state.x - goal[0], state.y - goal[1]),
        final_heading_error_deg=math.degrees(_heading_error(state, goal)),
        plan_status=str(plans[0]["status"]) if plans else "",
        plan_path_length_m=float(plans[0]["path_length_m"]) if plans else math.nan,
        plan_cusps=int(plans[0]["cusps"]) if plans else 0,
        planning_time_s=float(info_p.get("planning_time_total_s", 0.0)),
        first_planning_time_s=float(plans[0]["time_s"]) if plans else 0.0,
        planner_calls=int(info_p.get("planner_calls", 0)),
        policy_time_s=policy_time,
        replans=int(info_p.get("replans", 0)),
        corrections=int(info_p.get("corrections", 0)),
        gave_up=gave_up, failure=failure, reason=reason,
    )


def _mean(values: Sequence[float]) -> float | None:
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.mean(finite)) if finite else None


def summarise(results: Sequence[EpisodeResult]) -> dict[str, Any]:
    """Rates and means over episodes (means of times over the episodes that have them)."""
    n = len(results)
    if n == 0:
        raise ValueError("no episodes to summarise")
    planning = [r.planning_time_s for r in results]
    first = [r.first_planning_time_s for r in results if r.planner_calls]
    parked = [r for r in results if r.parked]
    return {
        "episodes": n,
        "success_rate": sum(r.success for r in results) / n,
        "parked_rate": len(parked) / n,
        "crash_rate": sum(r.crashed for r in results) / n,
        "mean_path_length_m": _mean([r.path_length_m for r in results]),
        "mean_plan_path_length_m": _mean([r.plan_path_length_m for r in results]),
        "mean_time_to_park_s": _mean([r.time_to_park_s for r in parked]),
        "mean_time_to_success_s": _mean([r.time_to_success_s for r in results]),
        "mean_cusps": _mean([float(r.cusps) for r in results]),
        "mean_plan_cusps": _mean([float(r.plan_cusps) for r in results]),
        "mean_planning_time_s": _mean(planning),
        "max_planning_time_s": float(max(planning)),
        "mean_first_planning_time_s": _mean(first),
        "mean_final_position_error_m": _mean([r.final_position_error_m for r in results]),
        "max_final_position_error_m": float(max(r.final_position_error_m for r in results)),
        "mean_final_heading_error_deg": _mean([r.final_heading_error_deg for r in results]),
        "max_final_heading_error_deg": float(max(r.final_heading_error_deg for r in results)),
        "planner_failure_rate": sum(r.failure == "planner" for r in results) / n,
        "replan_rate": sum(r.replans > 0 for r in results) / n,
        "correction_rate": sum(r.corrections > 0 for r in results) / n,
        "failures": dict(Counter(r.failure for r in results if r.failure)),
    }


def evaluate(env_id: str, episodes: int, seed: int = 0, config: dict[str, Any] | None = None,
             policy: str = "expert", planner: dict[str, Any] | None = None,
             tracker: dict[str, Any] | None = None, expert: dict[str, Any] | None = None,
             stop_at_success: bool = False, progress: bool = True,
             on_episode: Callable[[EpisodeResult], None] | None = None,
             video: str | Path | None = None,
             video_settings: VideoSettings | None = None) -> dict[str, Any]:
    """Evaluate ``policy`` on ``episodes`` seeded episodes of ``env_id``; see the module doc.

    With ``video`` (a ``.gif`` or ``.mp4`` path) the first episodes, as
    ``video_settings`` says, are recorded into that file (written as soon as they are
    done); the env is then made with ``render_mode="rgb_array"``.

    Returns the report: the summary of :func:`summarise` plus ``env``, ``config``,
    ``seed``, ``policy``, the settings, ``wall_time_s`` and ``per_episode`` (dicts), and
    ``video`` / ``video_frames`` when a video was written.

    Raises:
        VideoError: ``video`` has a suffix that cannot be written (checked before any
            episode runs).
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    from tqdm import tqdm

    video_path = check_video_path(video) if video is not None else None
    vs = video_settings or VideoSettings()
    recorded = vs.recorded_episodes(episodes) if video_path is not None else 0
    frames: list[np.ndarray] = []
    if video_path is not None:
        prepare_headless()
        env = make_env(env_id, config, render_mode="rgb_array")
    else:
        env = make_env(env_id, config)
    try:
        env.reset(seed=seed)  # highway-env builds its road on reset
        pol = make_policy(policy, env, planner, tracker, expert)
        results: list[EpisodeResult] = []
        t0 = time.perf_counter()
        bar = tqdm(range(episodes), desc=f"{policy} on {env_id}", unit="ep",
                   disable=not progress, file=sys.stderr)
        for i in bar:
            recorder = FrameRecorder(vs.frames_per_episode(recorded), vs.max_width) \
                if i < recorded else None
            result = run_episode(env, pol, seed + i, stop_at_success, recorder=recorder)
            results.append(result)
            if recorder is not None:
                episode_frames = recorder.frames
                frames += episode_frames + [episode_frames[-1]] * vs.hold_frames()
                if i + 1 == recorded:
                    assert video_path is not None
                    write_video(frames, video_path, vs.fps)
            if on_episode is not None:
                on_episode(result)
            k = len(results)
            bar.set_postfix(success=f"{sum(r.success for r in results) / k:.0%}",
                            parked=f"{sum(r.parked for r in results) / k:.0%}",
                            crash=f"{sum(r.crashed for r in results) / k:.0%}")
        wall = time.perf_counter() - t0
    finally:
        env.close()
    report: dict[str, Any] = summarise(results)
    report.update({
        "env": env_id, "config": dict(config or {}), "seed": seed, "policy": policy,
        "planner_settings": dict(planner or {}), "tracker_settings": dict(tracker or {}),
        "expert_settings": dict(expert or {}), "stop_at_success": stop_at_success,
        "wall_time_s": wall, "steps_per_s": sum(r.steps for r in results) / max(wall, 1e-9),
        "per_episode": [_jsonable(asdict(r)) for r in results],
    })
    if video_path is not None:
        report.update({"video": str(video_path), "video_frames": len(frames),
                       "video_episodes": recorded})
    return report


def _jsonable(data: dict[str, Any]) -> dict[str, Any]:
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in data.items()}


def json_object(text: str | None, name: str) -> dict[str, Any]:
    """Parse a JSON object given on the command line (``SystemExit`` naming ``--name``)."""
    if not text:
        return {}
    try:
        value = json.loads(text)
    except json.JSONDecodeError as error:
        raise SystemExit(f"--{name}: not valid JSON ({error})") from None
    if not isinstance(value, dict):
        raise SystemExit(f"--{name}: expected a JSON object, got {type(value).__name__}")
    return value


def format_report(report: dict[str, Any]) -> str:
    """A few lines of plain text for the terminal."""
    def num(key: str, fmt: str = ".2f", unit: str = "") -> str:
        value = report.get(key)
        return "n/a" if value is None else f"{value:{fmt}}{unit}"

    last_seed = report["seed"] + report["episodes"] - 1
    lines = [
        f"{report['policy']} on {report['env']} config={json.dumps(report['config'])} "
        f"episodes={report['episodes']} seeds={report['seed']}..{last_seed}",
        f"  success (env's is_success) {report['success_rate']:.1%}   strict parked "
        f"{report['parked_rate']:.1%}   crashes {report['crash_rate']:.1%}",
        f"  path length {num('mean_path_length_m', '.1f', ' m')} (plan "
        f"{num('mean_plan_path_length_m', '.1f', ' m')})   cusps {num('mean_cusps')} (plan "
        f"{num('mean_plan_cusps')})   time to park {num('mean_time_to_park_s', '.1f', ' s')}",
        f"  planning {num('mean_planning_time_s', '.2f', ' s')} mean / "
        f"{num('max_planning_time_s', '.2f', ' s')} max per episode   planner failures "
        f"{report['planner_failure_rate']:.1%}   replans {report['replan_rate']:.1%}   "
        f"goal corrections {report['correction_rate']:.1%}",
        f"  final error {num('mean_final_position_error_m', '.3f', ' m')} mean / "
        f"{num('max_final_position_error_m', '.3f', ' m')} max, "
        f"{num('mean_final_heading_error_deg', '.2f', ' deg')} / "
        f"{num('max_final_heading_error_deg', '.2f', ' deg')}",
        f"  failures {report['failures'] or 'none'}   wall {report['wall_time_s']:.0f} s "
        f"({report['steps_per_s']:.0f} steps/s)",
    ]
    failed = [e for e in report["per_episode"] if e["failure"]]
    for e in failed[:10]:
        lines.append(f"    seed {e['seed']}: {e['failure']} (plan {e['plan_status']}) "
                     f"{e['reason'][:80]}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m agents.evaluate", description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--policy", default="expert",
                        help="expert, or PATH: a model zip or run folder written by "
                             "agents.train_rl / agents.train_bc")
    parser.add_argument("--env", required=True, help="env id, e.g. ParkEnv/Bay-v0 or parking-v0")
    parser.add_argument("--config", help="JSON object: env config (park_env: keywords)")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0, help="episode i uses seed S + i")
    parser.add_argument("--json", type=Path, help="write the report here")
    parser.add_argument("--planner", help="JSON object: PlannerSettings fields")
    parser.add_argument("--tracker", help="JSON object: TrackerSettings fields")
    parser.add_argument("--expert", help="JSON object: ExpertSettings fields")
    parser.add_argument("--stop-at-success", action="store_true",
                        help="end episodes at the env's own termination")
    parser.add_argument("--video", type=Path, metavar="OUT.gif|OUT.mp4",
                        help="record the first episode(s) into this file (MP4 needs "
                             "imageio-ffmpeg: the 'video' extra)")
    parser.add_argument("--video-episodes", type=int, default=1, metavar="K",
                        help="episodes recorded into the video, one after another "
                             "(0: all; default 1)")
    parser.add_argument("--video-max-frames", type=int, default=150,
                        help="most frames in the video file (default 150)")
    parser.add_argument("--video-fps", type=float, default=10.0,
                        help="playback frames per second (default 10)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--log-level", default="WARNING")
    args = parser.parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), format="%(levelname)s %(name)s: %(message)s")
    if args.episodes < 1:
        parser.error("--episodes must be >= 1")
    video_settings = None
    if args.video is not None:
        try:
            check_video_path(args.video)
            video_settings = VideoSettings(episodes=args.video_episodes,
                                           max_frames=args.video_max_frames,
                                           fps=args.video_fps)
        except (VideoError, ValueError) as error:
            parser.error(str(error))
    from agents.bc_policy import PolicyLoadError

    try:
        report = evaluate(
            args.env, args.episodes, args.seed, json_object(args.config, "config"), args.policy,
            json_object(args.planner, "planner"), json_object(args.tracker, "tracker"),
            # a learned policy never says it is done: end its episodes at the env's own
            # termination, as training and highway-env do
            json_object(args.expert, "expert"), args.stop_at_success or args.policy != "expert",
            progress=not args.quiet,
            video=args.video, video_settings=video_settings,
        )
    except (FileNotFoundError, PolicyLoadError) as error:
        parser.error(str(error))
    except EnvIdError as error:
        parser.error(str(error))
    if args.json is not None:  # written first: a closed stdout must not lose it
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    print(format_report(report))
    if args.video is not None:
        print(f"wrote {args.video} ({report['video_frames']} frames, "
              f"{report['video_episodes']} episode(s))")
    if args.json is not None:
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
