"""Drive a scripted car through a few scenes and save a picture of each.

Run ``python -m park_env.demo [--out DIR] [--seed N] [--scenes ...]``. The paper's two
scenes and a realistic bay are built (default instances); an open-loop script of
straight and constant-curvature segments, worked out by hand for each scene, drives the
car with a trapezoidal speed profile; a PNG per scene (footprints once a second,
travelled trace, goal) is written to DIR (default ``out/park_env_demo``, apart from the
main job's ``out/demo``). Scenes without a
script get a generic reverse-then-forward drive. The scripts are not a planner (no
feedback); they show the environment, the kinematics and the renderer working
together. A summary table is printed.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import numpy as np

from park_env.checks import unknown_names
from park_env.envs.parking import ParkingEnv
from park_env.envs.rendering import render_scenario, save_png
from park_env.scenes import SCENES

DEMO_SCENES = ("paper_reverse", "paper_parallel", "bay")
#: Where the pictures go by default (the main job, ``agents.demo``, writes ``out/demo``).
DEFAULT_OUT = Path("out/park_env_demo")


#: Open-loop scripts: (signed arc length in m, steering as a fraction of max_steer) per
#: segment, worked out by hand for each scene's default instance (Reeds-Shepp-like).
SCRIPTS: Mapping[str, tuple[tuple[float, float], ...]] = MappingProxyType({
    # forward past the gap, reverse a quarter circle of radius 1 m, reverse straight in.
    "paper_reverse": ((4.0, 0.0), (-math.pi / 2, -1.0), (-2.0, 0.0)),
    # reverse, then an S of two 60-degree arcs (R = 1 m) joined by a straight.
    "paper_parallel": (
        (-1.402, 0.0), (-math.pi / 3, -1.0), (-1.732, 0.0), (-math.pi / 3, 1.0),
    ),
    # forward along the aisle, reverse a quarter circle of radius 3.6 m, reverse straight.
    "bay": ((7.6, 0.0), (-3.6 * math.pi / 2, -0.944), (-4.05, 0.0)),
})


@dataclass(frozen=True)
class DemoResult:
    """Outcome of one scripted drive."""

    scene: str
    steps: int
    position_error_m: float
    heading_error_deg: float
    crashed: bool
    is_success: bool
    is_parked: bool
    picture: Path


class SegmentDriver:
    """Drive a list of (signed length m, steering fraction) segments open loop.

    The speed follows a trapezoid per segment: at most ``cruise`` x the top speed, and
    slow enough to stop at the segment's end with ``brake`` x the top acceleration.
    Travelled length is measured from the pose, so no model of the car is needed.
    """

    def __init__(
        self, segments: Sequence[tuple[float, float]], cruise: float = 0.6, brake: float = 0.5
    ) -> None:
        self.segments = list(segments)
        self.cruise, self.brake = cruise, brake
        self.index, self.done_length = 0, 0.0
        self._last_xy: np.ndarray | None = None

    @property
    def finished(self) -> bool:
        return self.index >= len(self.segments)

    def action(self, env: ParkingEnv) -> np.ndarray:
        xy = env.pose[:2]
        if self._last_xy is not None:
            self.done_length += float(np.hypot(*(xy - self._last_xy)))
        self._last_xy = xy
        vehicle, dt = env.vehicle, env.config.policy_dt
        while not self.finished:
            length, steer = self.segments[self.index]
            remaining = abs(length) - self.done_length
            if remaining > 0.01 or abs(env.speed) > 0.05:
                break
            self.index, self.done_length = self.index + 1, 0.0
        if self.finished:
            target, steer = 0.0, 0.0
        else:
            direction = math.copysign(1.0, length)
            reachable = math.sqrt(2 * self.brake * vehicle.max_acceleration * max(remaining, 0.0))
            target = direction * min(self.cruise * vehicle.max_speed, reachable)
        accel = (target - env.speed) / (vehicle.max_acceleration * dt)
        return np.array([max(-1.0, min(1.0, accel)), steer], dtype=np.float32)


def _fallback_script(env: ParkingEnv, time_s: float, phase_s: float) -> np.ndarray:
    """Reverse steering left for ``phase_s`` s, forward steering right, then brake."""
    vehicle = env.vehicle
    if time_s < phase_s:
        target, steer = -0.5 * vehicle.max_speed, 0.8
    elif time_s < 2 * phase_s:
        target, steer = 0.5 * vehicle.max_speed, -0.8
    else:
        target, steer = 0.0, 0.0
    accel = (target - env.speed) / (vehicle.max_acceleration * env.config.policy_dt)
    return np.array([max(-1.0, min(1.0, accel)), steer], dtype=np.float32)


def run_scene(scene: str, out_dir: Path, seed: int = 0, duration_s: float = 40.0) -> DemoResult:
    """Drive the scene's script (default instance) and save a PNG of the drive."""
    env = ParkingEnv(scene=scene, randomize=False, success_termination="is_parked")
    env.reset(seed=seed)
    dt = env.config.policy_dt
    driver = SegmentDriver(SCRIPTS[scene]) if scene in SCRIPTS else None
    every = max(1, round(1.0 / dt))  # one footprint a second
    poses = [env.pose]
    info: dict = {}
    steps = 0
    while steps < round(duration_s / dt):
        if driver is not None:
            action = driver.action(env)
        else:
            action = _fallback_script(env, steps * dt, 4.0)
        _, _, terminated, truncated, info = env.step(action)
        steps += 1
        if steps % every == 0:
            poses.append(env.pose)
        if terminated or truncated or (driver is not None and driver.finished):
            break
    poses.append(env.pose)
    frame = render_scenario(env.scenario, poses=np.array(poses), trace=env.trace,
                            size=(800, 500))
    picture = save_png(frame, out_dir / f"{scene}.png")
    env.close()
    return DemoResult(
        scene=scene,
        steps=steps,
        position_error_m=float(info.get("position_error_m", math.nan)),
        heading_error_deg=math.degrees(float(info.get("heading_error_rad", math.nan))),
        crashed=bool(info.get("crashed", False)),
        is_success=bool(info.get("is_success", False)),
        is_parked=bool(info.get("is_parked", False)),
        picture=picture,
    )


def scene_name(text: str) -> str:
    """An argparse type: a name of :data:`park_env.scenes.SCENES` (else a one-line error
    with the closest name)."""
    message = unknown_names([text], SCENES, "scene")
    if message:
        raise argparse.ArgumentTypeError(message)
    return text


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m park_env.demo", description=__doc__.split("\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder")
    parser.add_argument("--seed", type=int, default=0, help="reset seed")
    parser.add_argument("--scenes", nargs="+", type=scene_name, default=list(DEMO_SCENES),
                        metavar="SCENE", help=f"scene names, of {', '.join(SCENES)}")
    args = parser.parse_args(argv)
    results = [run_scene(scene, args.out, seed=args.seed) for scene in args.scenes]
    header = (f"{'scene':<16} {'steps':>5} {'pos err (m)':>11} {'head err (deg)':>14} "
              f"{'crashed':>7} {'success':>7} {'parked':>6}  picture")
    print(header)
    print("-" * len(header))
    for r in results:
        print(f"{r.scene:<16} {r.steps:>5} {r.position_error_m:>11.3f} "
              f"{r.heading_error_deg:>14.2f} {r.crashed!s:>7} {r.is_success!s:>7} "
              f"{r.is_parked!s:>6}  {r.picture}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
