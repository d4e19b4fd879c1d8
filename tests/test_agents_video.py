"""Tests of episode videos (agents.video and ``python -m agents.evaluate --video``)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from agents.evaluation.evaluate import main
from agents.evaluation.video import (
    PATH_COLOUR,
    FrameRecorder,
    VideoError,
    VideoSettings,
    check_video_path,
    prepare_headless,
    write_video,
)

iio = pytest.importorskip("imageio.v3")


def frames_of(path: Path) -> np.ndarray:
    return np.asarray(iio.imread(path, index=None))


def has_colour(frames: np.ndarray, colour: tuple[int, int, int], tolerance: int = 30) -> bool:
    diff = np.abs(frames[..., :3].astype(int) - np.array(colour)).max(axis=-1)
    return bool((diff <= tolerance).any())


# ---------------------------------------------------------------------------- units
def test_frame_recorder_keeps_evenly_spaced_frames_and_the_last() -> None:
    recorder = FrameRecorder(capacity=10, max_width=480)
    steps_rendered = []
    for step in range(101):
        if recorder.wants(step):
            steps_rendered.append(step)
            recorder.add(step, np.full((4, 6, 3), step, dtype=np.uint8))
    recorder.finish(103, np.full((4, 6, 3), 103, dtype=np.uint8))
    values = [int(f[0, 0, 0]) for f in recorder.frames]
    assert len(values) <= 11 and values[0] == 0 and values[-1] == 103
    gaps = np.diff(values[:-1])
    assert len(set(gaps)) == 1  # evenly spaced
    assert len(steps_rendered) < 40  # skipped steps were not rendered


def test_frame_recorder_scales_wide_frames_down() -> None:
    recorder = FrameRecorder(capacity=4, max_width=100)
    recorder.add(0, np.zeros((150, 400, 3), dtype=np.uint8))
    assert recorder.frames[0].shape == (38, 100, 3)
    with pytest.raises(ValueError, match="capacity"):
        FrameRecorder(capacity=1)


def test_video_settings_share_frames_between_episodes() -> None:
    vs = VideoSettings(max_frames=150, fps=10.0, hold_s=1.0)
    assert vs.hold_frames() == 10 and vs.frames_per_episode(1) == 140
    assert vs.frames_per_episode(3) == 40
    assert VideoSettings(episodes=0).recorded_episodes(7) == 7
    assert VideoSettings(episodes=2).recorded_episodes(1) == 1
    with pytest.raises(ValueError, match="fps"):
        VideoSettings(fps=0.0)


def test_check_video_path(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    assert check_video_path(tmp_path / "a.gif") == tmp_path / "a.gif"
    with pytest.raises(VideoError, match="unknown video format '.avi'"):
        check_video_path(tmp_path / "a.avi")
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # as if not installed
    with pytest.raises(VideoError, match="MP4 needs imageio-ffmpeg"):
        check_video_path(tmp_path / "a.mp4")


@pytest.mark.parametrize("before, after", [(None, "offscreen"), ("dummy", "offscreen"),
                                           ("offscreen", "offscreen"), ("x11", "x11")])
def test_prepare_headless(monkeypatch: pytest.MonkeyPatch, before, after) -> None:
    if before is None:
        monkeypatch.delenv("SDL_VIDEODRIVER", raising=False)
    else:
        monkeypatch.setenv("SDL_VIDEODRIVER", before)
    prepare_headless()
    import os

    assert os.environ["SDL_VIDEODRIVER"] == after


def test_write_video_rejects_mixed_sizes(tmp_path: Path) -> None:
    with pytest.raises(VideoError, match="no frames"):
        write_video([], tmp_path / "x.gif")
    with pytest.raises(VideoError, match="different sizes"):
        write_video([np.zeros((4, 4, 3), np.uint8), np.zeros((4, 6, 3), np.uint8)],
                    tmp_path / "x.gif")


def test_write_mp4(tmp_path: Path) -> None:
    pytest.importorskip("imageio_ffmpeg")
    frames = [np.full((31, 45, 3), 20 * k, dtype=np.uint8) for k in range(6)]
    path = write_video(frames, tmp_path / "clip.mp4", fps=5)
    assert path.stat().st_size > 0


# ---------------------------------------------------------------------------- the command
def test_evaluate_video_writes_a_small_gif_with_the_path(tmp_path: Path, capsys) -> None:
    out, report = tmp_path / "reverse.gif", tmp_path / "report.json"
    argv = ["--env", "ParkEnv/PaperReverse-v0", "--episodes", "2", "--seed", "3",
            "--video", str(out), "--json", str(report), "--quiet"]
    assert main(argv) == 0
    assert out.stat().st_size > 0
    frames = frames_of(out)
    assert 5 <= len(frames) <= 150 and frames.shape[2] <= 480
    assert frames.reshape(len(frames), -1).std(axis=1).max() > 10  # not blank
    assert has_colour(frames, PATH_COLOUR)  # the planned path is drawn
    data = json.loads(report.read_text())
    assert data["video"] == str(out) and data["video_episodes"] == 1
    assert data["parked_rate"] == 1.0
    assert f"wrote {out}" in capsys.readouterr().out


def test_evaluate_video_rejects_an_unknown_format(tmp_path: Path) -> None:
    with pytest.raises(SystemExit):
        main(["--env", "ParkEnv/PaperReverse-v0", "--episodes", "1",
              "--video", str(tmp_path / "x.webm")])
    assert not (tmp_path / "x.webm").exists()


def test_evaluate_video_in_highway_env(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("SDL_VIDEODRIVER", raising=False)
    out = tmp_path / "parking.gif"
    assert main(["--env", "parking-v0", "--episodes", "1", "--seed", "1000",
                 "--video", str(out), "--quiet"]) == 0
    frames = frames_of(out)
    assert frames.shape[2] <= 480 and frames.reshape(len(frames), -1).std(axis=1).min() > 10
    assert has_colour(frames, PATH_COLOUR)
