"""Smoke tests of the commands and the example that README.md gives.

They keep README honest: the first screen gives the two commands and the main job
(``python -m agents.demo``) runs headless end to end, the scripted env demo runs
headless and writes its pictures, the test command is the CI script, the Python example
runs, and the speed benchmark's command line works (on a handful of steps; speed itself
is measured by running the benchmark, never asserted here).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"


def _env_without_display() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("SDL_VIDEODRIVER", "DISPLAY")}
    env["MPLBACKEND"] = "Agg"
    return env


def _run(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        args, cwd=cwd, env=_env_without_display(), capture_output=True, text=True,
        timeout=300, stdin=subprocess.DEVNULL, check=False,
    )


def _first_screen_commands() -> list[str]:
    """The commands in the fenced bash blocks of README's first 25 lines."""
    head = "\n".join(README.read_text(encoding="utf-8").splitlines()[:25])
    blocks = re.findall(r"```bash\n(.*?)```", head, flags=re.S)
    return [line.strip() for block in blocks for line in block.splitlines() if line.strip()]


def test_readme_first_screen_gives_two_commands() -> None:
    commands = _first_screen_commands()
    assert len(commands) == 2, commands
    main_job, tests = commands
    assert "python -m agents.demo" in main_job
    assert "pip install -e ." in main_job
    assert tests == "bash .ci/run"
    assert (ROOT / ".ci" / "run").is_file()


def test_demo_runs_headless_and_writes_pictures(tmp_path: Path) -> None:
    from park_env.demo import DEMO_SCENES

    out = tmp_path / "demo"
    result = _run([sys.executable, "-m", "park_env.demo", "--out", str(out)], cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0].split()[:2] == ["scene", "steps"], result.stdout
    import pygame

    for scene in DEMO_SCENES:
        row = next(line for line in lines if line.startswith(scene + " ")).split()
        # scene, steps, pos err, head err, crashed, success, parked, picture
        assert row[4] == "False" and row[5] == "True", row
        picture = out / f"{scene}.png"
        assert picture.is_file()
        frame = pygame.surfarray.array3d(pygame.image.load(str(picture)))
        assert frame.shape[:2] == (800, 500)
        assert len(np.unique(frame.reshape(-1, 3), axis=0)) >= 5  # not a blank frame


def _readme_python_example() -> str:
    text = README.read_text(encoding="utf-8")
    section = text.split("### Example", 1)[1]
    match = re.search(r"```python\n(.*?)```", section, flags=re.S)
    assert match, "README has no python block under '### Example'"
    return match.group(1)


def test_readme_python_example_runs(tmp_path: Path) -> None:
    script = tmp_path / "example.py"
    script.write_text(_readme_python_example(), encoding="utf-8")
    result = _run([sys.executable, str(script)], cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "parallel_3.json").is_file()
    assert "parallel" in result.stdout


@pytest.mark.parametrize("env_id", ["ParkEnv/Bay-v0", "ParkEnv/Scenario-v0"])
def test_env_speed_benchmark_command_line(tmp_path: Path, env_id: str) -> None:
    out = tmp_path / "speed.json"
    result = _run(
        [sys.executable, str(ROOT / "benchmarks" / "env_speed.py"), "--steps", "20",
         "--repeats", "1", "--no-highway", "--ids", env_id, "--json", str(out)],
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr
    assert env_id in result.stdout
    assert out.is_file()


def test_main_job_runs_headless_end_to_end(tmp_path: Path) -> None:
    """README's main job: planner figures plus the expert's GIFs, all successful."""
    import json

    result = _run([sys.executable, "-m", "agents.demo", str(tmp_path / "demo")], cwd=tmp_path)
    assert result.returncode == 0, result.stdout + result.stderr
    figures = json.loads((tmp_path / "demo" / "figures" / "figures.json").read_text())
    assert all(s["status"] == "converged" for s in figures.values())
    assert len(list((tmp_path / "demo" / "figures").glob("*.png"))) == 8  # 3 with controls
    for name in ("paper_reverse", "paper_parallel", "parking_v0"):
        report = json.loads((tmp_path / "demo" / "expert" / f"{name}.json").read_text())
        assert report["success_rate"] == 1.0 and report["crash_rate"] == 0.0
        assert (tmp_path / "demo" / "expert" / f"{name}.gif").stat().st_size > 10_000
