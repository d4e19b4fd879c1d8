"""Record episodes as small GIF or MP4 files (``python -m agents.evaluate --video OUT``).

Frames come from the env's own ``render_mode="rgb_array"`` rendering: park_env's pygame
renderer (the expert draws its planned path with ``env.unwrapped.set_path_overlay``) or
highway-env's viewer, on which :func:`render_frame` draws the planned path itself (the
path of the car's centre, which is what highway-env draws the car around).

Files stay small: at most :attr:`VideoSettings.max_frames` frames in the whole file,
evenly spaced in time (:class:`FrameRecorder` doubles its stride whenever its buffer
fills, so memory stays bounded whatever the episode length), scaled down to at most
:attr:`VideoSettings.max_width` pixels wide. GIFs are written with imageio (pillow);
MP4 needs the ``imageio-ffmpeg`` package (the ``video`` extra), which ships its own
ffmpeg binary.

Headless rendering: :func:`prepare_headless` sets ``SDL_VIDEODRIVER=offscreen`` when it
is unset, and replaces ``dummy`` (with which highway-env renders black frames).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import imageio.v2 as imageio
import numpy as np
import pygame
from PIL import Image

from park_env.checks import check_count, check_non_negative, check_positive
from park_env.kinematics import body_to_world

log = logging.getLogger(__name__)

#: File suffixes :func:`write_video` can write.
VIDEO_SUFFIXES = (".gif", ".mp4")
#: Colour (RGB) of the planned path drawn on highway-env frames (park_env's path colour).
PATH_COLOUR = (240, 115, 20)


class VideoError(ValueError):
    """A video cannot be written (unknown suffix, missing encoder, no frames)."""


@dataclass(frozen=True)
class VideoSettings:
    """How episodes are turned into a video file."""

    episodes: int = 1
    """How many of the first episodes are recorded, one after another, into the one file
    (``0`` or fewer: every episode)."""
    max_frames: int = 150
    """Most frames in the whole file (the final hold included)."""
    max_width: int = 480
    """Frames wider than this (px) are scaled down, keeping the aspect ratio."""
    fps: float = 10.0
    """Playback frames per second. Frames are subsampled from the 5 Hz policy steps, so
    playback is usually faster than real time."""
    hold_s: float = 1.0
    """How long the last frame of each episode is shown (s of playback)."""

    def __post_init__(self) -> None:
        check_count(self, ("max_frames",), minimum=2)
        check_count(self, ("max_width",), minimum=16)  # px
        check_positive(self, ("fps",))
        check_non_negative(self, ("hold_s",))

    def recorded_episodes(self, total: int) -> int:
        """How many of ``total`` episodes go into the file."""
        return total if self.episodes <= 0 else min(self.episodes, total)

    def hold_frames(self) -> int:
        """Copies of the last frame appended to each episode."""
        return int(round(self.hold_s * self.fps))

    def frames_per_episode(self, episodes: int) -> int:
        """Capacity of one episode's :class:`FrameRecorder` (hold excluded, >= 2)."""
        share = self.max_frames // max(1, episodes)
        return max(2, share - self.hold_frames())


def check_video_path(path: str | os.PathLike[str]) -> Path:
    """``path`` as a Path, after checking that its suffix can be written.

    Raises:
        VideoError: the suffix is not ``.gif`` / ``.mp4``, or ``.mp4`` without
            imageio-ffmpeg installed.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise VideoError(f"--video {path}: unknown video format {suffix or '(no suffix)'!r}; "
                         f"use {' or '.join(VIDEO_SUFFIXES)}")
    if suffix == ".mp4":
        try:
            import imageio_ffmpeg

            imageio_ffmpeg.get_ffmpeg_exe()
        except (ImportError, RuntimeError) as error:
            raise VideoError(
                f"--video {path}: MP4 needs imageio-ffmpeg ({error}); install it with "
                "pip install 'scvx-parking[video]' (or pip install imageio-ffmpeg), or "
                "write a .gif instead"
            ) from None
    return path


def prepare_headless() -> None:
    """Make pygame render without a display: ``SDL_VIDEODRIVER=offscreen`` if unset.

    ``dummy`` is replaced too (with a warning): highway-env turns its viewer off under
    it and every frame comes out black.
    """
    driver = os.environ.get("SDL_VIDEODRIVER")
    if driver is None:
        os.environ["SDL_VIDEODRIVER"] = "offscreen"
    elif driver == "dummy":
        log.warning("SDL_VIDEODRIVER=dummy renders black frames in highway-env; "
                    "using 'offscreen' for the video")
        os.environ["SDL_VIDEODRIVER"] = "offscreen"


def _resize(frame: np.ndarray, max_width: int) -> np.ndarray:
    """``frame`` (H, W, 3 uint8) scaled down to at most ``max_width`` px wide."""
    height, width = frame.shape[:2]
    if width <= max_width:
        return frame
    new_height = max(1, round(height * max_width / width))
    image = Image.fromarray(frame).resize((max_width, new_height), Image.Resampling.LANCZOS)
    return np.asarray(image)


class FrameRecorder:
    """At most ``capacity`` evenly spaced frames of one episode, plus its last frame.

    Call :meth:`wants` with the step index before rendering (so skipped steps cost no
    rendering), :meth:`add` with the frame, and :meth:`finish` with the episode's last
    frame. When the buffer overflows every other frame is dropped and the stride doubles.

    Args:
        capacity: most frames kept before the last one (>= 2).
        max_width: frames are scaled down to at most this width (px) as they come in.
    """

    def __init__(self, capacity: int, max_width: int = 480) -> None:
        if capacity < 2:
            raise ValueError(f"capacity must be >= 2, got {capacity}")
        self.capacity = int(capacity)
        self.max_width = int(max_width)
        self.stride = 1
        self._frames: list[tuple[int, np.ndarray]] = []
        self._last: tuple[int, np.ndarray] | None = None

    def wants(self, step: int) -> bool:
        """Whether the frame after ``step`` actions would be kept."""
        return step % self.stride == 0

    def add(self, step: int, frame: np.ndarray) -> None:
        """Keep ``frame`` (the picture after ``step`` actions) if :meth:`wants` it."""
        if not self.wants(step):
            return
        self._frames.append((step, _resize(np.asarray(frame, dtype=np.uint8), self.max_width)))
        if len(self._frames) > self.capacity:
            self.stride *= 2
            self._frames = [(s, f) for s, f in self._frames if s % self.stride == 0]

    def finish(self, step: int, frame: np.ndarray) -> None:
        """The episode's last frame (always shown, whatever the stride)."""
        self._last = (step, _resize(np.asarray(frame, dtype=np.uint8), self.max_width))

    @property
    def frames(self) -> list[np.ndarray]:
        """The kept frames in time order, the last frame included once."""
        frames = list(self._frames)
        if self._last is not None and (not frames or frames[-1][0] != self._last[0]):
            frames.append(self._last)
        return [f for _, f in frames]


def _draw_highway_path(env: Any, frame: np.ndarray, path_xy: np.ndarray) -> np.ndarray:
    """``frame`` with ``path_xy`` (N, 2 world m) drawn through highway-env's viewer."""
    viewer = getattr(getattr(env, "unwrapped", env), "viewer", None)
    surface = getattr(viewer, "sim_surface", None)
    if surface is None or not hasattr(surface, "pos2pix") or len(path_xy) < 2:
        return frame
    pixels = [surface.pos2pix(float(x), float(y)) for x, y in path_xy[:, :2]]
    canvas = pygame.surfarray.make_surface(np.ascontiguousarray(np.swapaxes(frame, 0, 1)))
    pygame.draw.lines(canvas, PATH_COLOUR, False, pixels, width=2)
    return np.moveaxis(pygame.surfarray.array3d(canvas), 0, 1)


def render_frame(env: Any, planned_poses: np.ndarray | None = None) -> np.ndarray:
    """One ``rgb_array`` frame of ``env``, with the planned path (rear-axle poses (N, 3))
    drawn on highway-env's.

    park_env draws the path itself (the expert sets ``set_path_overlay``). highway-env
    is drawn by its viewer; the path of the car's centre is then drawn on the frame.
    highway-env's automatic rendering of every simulation substep, which ``render()``
    switches on, is switched off again (those frames would only be thrown away).

    Raises:
        VideoError: the env returns no frame (it was not made with
            ``render_mode="rgb_array"``).
    """
    frame = env.render()
    if frame is None:
        raise VideoError("env.render() returned no frame: make the env with "
                         "render_mode='rgb_array'")
    frame = np.asarray(frame, dtype=np.uint8)
    u = getattr(env, "unwrapped", env)
    if hasattr(u, "enable_auto_render"):
        u.enable_auto_render = False
    if hasattr(u, "road") and planned_poses is not None:  # highway-env
        ego = getattr(u, "vehicle", None)
        if ego is not None and hasattr(ego, "LENGTH"):
            poses = np.asarray(planned_poses, dtype=float)
            half = 0.5 * float(ego.LENGTH)  # rear axle -> centre (the drawn car's reference)
            centre = body_to_world(poses, np.array([[half, 0.0]]))[:, 0]
            frame = _draw_highway_path(env, frame, centre)
    return frame


def write_video(frames: Sequence[np.ndarray], path: str | os.PathLike[str],
                fps: float = 10.0) -> Path:
    """Write ``frames`` (each H, W, 3 uint8, all the same size) to a GIF or MP4 file.

    GIFs loop forever. MP4 frames are cropped to even sizes (H.264 with yuv420p needs
    them). Returns the path written.

    Raises:
        VideoError: no frames, frames of different sizes, or an unsupported suffix.
    """
    path = check_video_path(path)
    if not frames:
        raise VideoError(f"no frames to write to {path}")
    shape = frames[0].shape
    if any(f.shape != shape for f in frames):
        raise VideoError(f"frames of different sizes cannot go into one video ({path})")
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".gif":
        imageio.mimsave(path, [np.asarray(f, dtype=np.uint8) for f in frames],
                        duration=1000.0 / fps, loop=0)
    else:
        height, width = (shape[0] // 2) * 2, (shape[1] // 2) * 2
        with imageio.get_writer(path, fps=fps, codec="libx264", macro_block_size=2,
                                pixelformat="yuv420p", quality=7) as writer:
            for frame in frames:
                writer.append_data(np.ascontiguousarray(frame[:height, :width]))
    log.info("wrote %d frames to %s (%d bytes)", len(frames), path, path.stat().st_size)
    return path
