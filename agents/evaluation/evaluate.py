"""Run a policy on seeded episodes and report how well it parks.

    python -m agents.evaluate --policy expert --env ParkEnv/Bay-v0 --episodes 20 --seed 0
    python -m agents.evaluate --policy expert --env parking-v0 --config '{"vehicles_count": 10}' \\
        --episodes 20 --seed 0 --json out/eval_parking.json
    python -m agents.evaluate --env ParkEnv/PaperReverse-v0 --episodes 1 --video out/reverse.gif

Episode ``i`` is ``env.reset(seed=S + i)``. ``ParkEnv/...`` ids are made with
``gymnasium.make(id, **config)``; any other id (highway-env's ``parking-v0``) with
``gymnasium.make(id, config=config)`` after ``import highway_env``.

The report holds, per episode and summarised, what
:mod:`agents.evaluation.rollout` measures (success, strict parking, crashes, path,
cusps, planning, failure class); learned policies' episodes end at the env's own
termination (``--stop-at-success``), since they never say they are done.

A noisy world: ``--action-noise``, ``--obs-noise``, ``--obs-delay``, ``--steer-bias``,
``--steer-lag``, ``--wheelbase-error``, ``--speed-lag`` (see
:mod:`agents.common.perturbations`), seeded by each episode's seed and recorded in the
report (``perturbations``).

``--video OUT.gif|OUT.mp4`` renders the first episode (``--video-episodes K``: the first
K, ``0``: all, one after another in one file) with the env's ``rgb_array`` rendering and
the planned path drawn on top (see :mod:`agents.evaluation.video`); frames are subsampled to at
most ``--video-max-frames`` (150) and scaled to at most 480 px wide. Rendering changes
neither the env nor the policy's actions (only the wall time).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from agents.common.cli import (
    add_episode_flags,
    add_logging_flags,
    add_settings_flags,
    command_parser,
    json_object,
    parse_command_line,
)
from agents.common.envs import EnvIdError, rollout_config
from agents.common.extras import MissingExtraError
from agents.common.observations import OBSERVATIONS, Observation, policy_observation
from agents.common.perturbations import (
    Perturbations,
    add_perturbation_flags,
    make_perturbed_env,
    perturbations_from_args,
)
from agents.common.provenance import file_sha256
from agents.evaluation import video as video_files
from agents.evaluation.rollout import EpisodeResult, run_episode
from agents.evaluation.summary import rate_text, summarise
from agents.evaluation.video import FrameRecorder, VideoError, VideoSettings
from agents.policies.factory import EXPERT, make_policy
from agents.policies.sb3 import PolicyLoadError, SB3Policy


def evaluate(env_id: str, episodes: int, seed: int = 0, config: dict[str, Any] | None = None,
             policy: str = "expert", planner: dict[str, Any] | None = None,
             tracker: dict[str, Any] | None = None, expert: dict[str, Any] | None = None,
             stop_at_success: bool = False, progress: bool = True,
             on_episode: Callable[[EpisodeResult], None] | None = None,
             video: str | Path | None = None,
             video_settings: VideoSettings | None = None,
             observation: Observation | None = None,
             perturbations: Perturbations | None = None,
             symmetrise: bool | None = None) -> dict[str, Any]:
    """Evaluate ``policy`` on ``episodes`` seeded episodes of ``env_id``; see the module doc.

    ``observation`` is what the policy observes (:mod:`agents.common.observations`;
    ``None``: for a model path the option its ``run.json`` names, else ``"goal"``).

    With ``video`` (a ``.gif`` or ``.mp4`` path) the first episodes, as
    ``video_settings`` says, are recorded into that file (written as soon as they are
    done); the env is then made with ``render_mode="rgb_array"``. ``perturbations``
    (:mod:`agents.common.perturbations`) make a noisy world, seeded by each episode's seed.
    ``symmetrise``: a learned policy acts on the lot's four images of each observation
    (:mod:`agents.policies.symmetric`; ``None``: as its ``run.json`` says).

    Returns the report: the summary of :func:`summarise` plus ``env``, ``config``,
    ``seed``, ``policy``, ``policy_sha256`` (the model file's, None for the expert),
    ``perturbations`` (every field), the expert's settings (for the
    expert only), ``wall_time_s`` and ``per_episode`` (dicts), and ``video`` /
    ``video_frames`` when a video was written.

    Raises:
        VideoError: ``video`` has a suffix that cannot be written (checked before any
            episode runs).
        PerturbationError: a perturbation the env cannot simulate.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")

    video_path = video_files.check_video_path(video) if video is not None else None
    vs = video_settings or VideoSettings()
    recorded = vs.recorded_episodes(episodes) if video_path is not None else 0
    frames: list[np.ndarray] = []
    env_config = rollout_config(env_id, config, stop_at_success)
    if observation is None:
        observation = policy_observation(policy) if policy != EXPERT else Observation()
    perturbations = perturbations or Perturbations()
    if video_path is not None:
        video_files.prepare_headless()
        env = make_perturbed_env(env_id, env_config, perturbations, observation,
                                 render_mode="rgb_array")
    else:
        env = make_perturbed_env(env_id, env_config, perturbations, observation)
    try:
        env.reset(seed=seed)  # highway-env builds its road on reset
        pol = make_policy(policy, env, planner, tracker, expert, symmetrise)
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
                    video_files.write_video(frames, video_path, vs.fps)
            if on_episode is not None:
                on_episode(result)
            k = len(results)
            bar.set_postfix(success=f"{sum(r.success for r in results) / k:.0%}",
                            parked=f"{sum(r.parked for r in results) / k:.0%}",
                            crash=f"{sum(r.crashed for r in results) / k:.0%}")
        wall = time.perf_counter() - t0
    finally:
        env.close()
    report: dict[str, Any] = summarise(results).to_report()
    model_path = getattr(pol, "path", None)
    report.update({
        "env": env_id, "config": dict(config or {}), "seed": seed, "policy": policy,
        "policy_sha256": file_sha256(model_path) if model_path is not None else None,
        "observation": observation.record(),
        "symmetrised": isinstance(pol, SB3Policy) and pol.symmetrise,
        "perturbations": perturbations.to_dict(), "stop_at_success": stop_at_success,
    })
    if policy == EXPERT:
        report.update({"planner_settings": dict(planner or {}),
                       "tracker_settings": dict(tracker or {}),
                       "expert_settings": dict(expert or {})})
    report.update({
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


def format_report(report: dict[str, Any]) -> str:
    """A few lines of plain text for the terminal (planner lines for the expert only)."""
    def num(key: str, fmt: str = ".2f", unit: str = "") -> str:
        value = report.get(key)
        return "n/a" if value is None else f"{value:{fmt}}{unit}"

    expert = report["policy"] == EXPERT
    last_seed = report["seed"] + report["episodes"] - 1
    lines = [
        f"{report['policy']} on {report['env']} config={json.dumps(report['config'])} "
        f"episodes={report['episodes']} seeds={report['seed']}..{last_seed}",
    ]
    perturbed = {k: v for k, v in report.get("perturbations", {}).items()
                 if v != getattr(Perturbations(), k)}
    if report.get("symmetrised"):
        lines.append("  symmetrised: the policy acts on the lot's four images of each "
                     "observation (agents.policies.symmetric)")
    if perturbed:
        lines.append(f"  perturbations {json.dumps(perturbed)}")
    if not expert and report.get("stop_at_success"):
        lines.append("  episodes end at the env's own termination (a learned policy never "
                     "says it is done)")
    lines += [
        f"  success (env's is_success) {rate_text(report, 'success')}   strict parked "
        f"{report['parked_rate']:.1%}   crashes {rate_text(report, 'crash')}",
    ]
    if expert:
        lines += [
            f"  path length {num('mean_path_length_m', '.1f', ' m')} (plan "
            f"{num('mean_plan_path_length_m', '.1f', ' m')})   cusps {num('mean_cusps')} "
            f"(plan {num('mean_plan_cusps')})   time to park "
            f"{num('mean_time_to_park_s', '.1f', ' s')}",
            f"  planning {num('mean_planning_time_s', '.2f', ' s')} mean / "
            f"{num('max_planning_time_s', '.2f', ' s')} max per episode   planner failures "
            f"{report['planner_failure_rate']:.1%}   replans {report['replan_rate']:.1%}   "
            f"goal corrections {report['correction_rate']:.1%}",
        ]
    else:
        lines.append(
            f"  path length {num('mean_path_length_m', '.1f', ' m')}   cusps "
            f"{num('mean_cusps')}   time to success {num('mean_time_to_success_s', '.1f', ' s')}"
            f"   time to park {num('mean_time_to_park_s', '.1f', ' s')}")
    lines += [
        f"  final error {num('mean_final_position_error_m', '.3f', ' m')} mean / "
        f"{num('max_final_position_error_m', '.3f', ' m')} max, "
        f"{num('mean_final_heading_error_deg', '.2f', ' deg')} / "
        f"{num('max_final_heading_error_deg', '.2f', ' deg')}",
        f"  failures {report['failures'] or 'none'}   wall {report['wall_time_s']:.0f} s "
        f"({report['steps_per_s']:.0f} steps/s)",
    ]
    failed = [e for e in report["per_episode"] if e["failure"]]
    for e in failed[:10]:
        plan = f" (plan {e['plan_status']}) {e['reason'][:80]}" if expert else ""
        lines.append(f"    seed {e['seed']}: {e['failure']}{plan}")
    return "\n".join(lines)


def _observation(name: str | None, policy: str) -> Observation | None:
    """``--observation``: ``None`` keeps the policy's own; a name equal to the policy's
    keeps its beams."""
    if name is None:
        return None
    own = policy_observation(policy) if policy != EXPERT else Observation()
    return own if own.name == name else Observation(name)


def main(argv: Sequence[str] | None = None) -> int:
    parser = command_parser("agents.evaluate", __doc__)
    parser.add_argument("--policy", default=EXPERT,
                        help="expert, or PATH: a model zip or run folder written by "
                             "agents.train_rl / agents.train_bc")
    add_episode_flags(parser, episodes=20)
    parser.add_argument("--json", type=Path, help="write the report here (None: only printed)")
    parser.add_argument("--threads", type=int,
                        help="torch CPU threads of a learned policy (None: torch's default, "
                             "which on a shared machine can cost more than the network)")
    parser.add_argument("--observation", choices=OBSERVATIONS,
                        help="what the policy observes (agents.common.observations; None: "
                             "the option its run.json names, 'goal' for the expert)")
    parser.add_argument("--symmetrise", action=argparse.BooleanOptionalAction,
                        help="a learned policy acts on the four images of each observation "
                             "in parking-v0's symmetric lot and takes their middle action "
                             "(agents.policies.symmetric; None: as its run.json says)")
    add_settings_flags(parser)
    parser.add_argument("--stop-at-success", action="store_true",
                        help="end the expert's episodes at the env's own termination "
                             "(learned policies' episodes always end there)")
    add_perturbation_flags(parser)
    parser.add_argument("--video", type=Path, metavar="OUT.gif|OUT.mp4",
                        help="record the first episode(s) into this file (MP4 needs "
                             "imageio-ffmpeg: the 'video' extra; None: no video)")
    parser.add_argument("--video-episodes", type=int, default=VideoSettings.episodes,
                        metavar="K", help="episodes recorded into the video, one after "
                        "another (0: all)")
    parser.add_argument("--video-max-frames", type=int, default=VideoSettings.max_frames,
                        help="most frames in the video file")
    parser.add_argument("--video-fps", type=float, default=VideoSettings.fps,
                        help="playback frames per second")
    add_logging_flags(parser)
    args = parse_command_line(parser, argv)
    video_settings = None
    if args.video is not None:
        try:
            video_files.check_video_path(args.video)
            video_settings = VideoSettings(episodes=args.video_episodes,
                                           max_frames=args.video_max_frames,
                                           fps=args.video_fps)
        except (VideoError, ValueError) as error:
            parser.error(str(error))
    try:
        perturbations = perturbations_from_args(args)
    except ValueError as error:
        parser.error(str(error))
    if args.threads is not None:
        if args.threads < 1:
            parser.error(f"--threads must be >= 1, got {args.threads}")
        if args.policy != EXPERT:
            try:
                import torch
            except ImportError:
                parser.error("a learned policy needs torch: pip install -e '.[rl]'")
            torch.set_num_threads(args.threads)
    try:
        report = evaluate(
            args.env, args.episodes, args.seed, json_object(args.config, "config"), args.policy,
            json_object(args.planner, "planner"), json_object(args.tracker, "tracker"),
            # a learned policy never says it is done: end its episodes at the env's own
            # termination, as training and highway-env do
            json_object(args.expert, "expert"), args.stop_at_success or args.policy != EXPERT,
            progress=not args.quiet,
            video=args.video, video_settings=video_settings, perturbations=perturbations,
            observation=_observation(args.observation, args.policy),
            symmetrise=args.symmetrise,
        )
    except (FileNotFoundError, PolicyLoadError, EnvIdError, MissingExtraError,
            ValueError) as error:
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
