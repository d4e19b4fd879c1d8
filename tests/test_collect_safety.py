"""Nothing is lost when collecting (agents.collect, agents.learning.claims): a dataset id
is claimed atomically, Ctrl-C is honoured at every phase, dead runs' staging folders are
cleaned, and workers die with their parent.

The process tests run ``python -m agents collect`` in subprocesses, stopped at a known
phase by the collect's test hook (``PARK_COLLECT_PAUSE_AT`` / ``PARK_COLLECT_PAUSE_FILE``),
so nothing depends on timing; every wait has a timeout.
"""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

minari = pytest.importorskip("minari")
pytest.importorskip("h5py")

from agents.learning import claims  # noqa: E402
from agents.learning import collect as collect_mod  # noqa: E402
from agents.learning.claims import (  # noqa: E402
    DatasetBusyError,
    DatasetClaim,
    move_into_place,
    remove_stale_staging,
    staging_name,
)
from agents.learning.collect import CollectSettings, collect  # noqa: E402

ENV_ID = "ParkEnv/PaperReverse-v0"
TIMEOUT_S = 90.0  # the longest any subprocess step may take (a loaded 2-core machine)


def hidden(root: Path) -> list[str]:
    """The hidden entries of the root (claims, staging folders)."""
    return sorted(p.name for p in root.iterdir() if p.name.startswith(".")) \
        if root.exists() else []


def seeds_of(dataset_id: str) -> list[int]:
    dataset = minari.load_dataset(dataset_id)
    return [int(m["seed"]) for m in
            dataset.storage.get_episode_metadata(range(dataset.total_episodes))]


def start(root: Path, out: str, seed: int = 0, episodes: int = 1, workers: int = 1,
          pause: str | None = None, marker: Path | None = None) -> subprocess.Popen:
    env = {**os.environ, "MINARI_DATASETS_PATH": str(root)}
    env.pop(collect_mod.PAUSE_AT_ENV, None)
    if pause is not None:
        assert marker is not None
        env[collect_mod.PAUSE_AT_ENV] = pause
        env[collect_mod.PAUSE_FILE_ENV] = str(marker)
    return subprocess.Popen(
        [sys.executable, "-m", "agents", "collect", "--env", ENV_ID, "--episodes",
         str(episodes), "--seed", str(seed), "--out", out, "--workers", str(workers),
         "--quiet"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finish(proc: subprocess.Popen) -> tuple[int, str, str]:
    try:
        out, err = proc.communicate(timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        raise
    return proc.returncode, out, err


def wait_for_pause(proc: subprocess.Popen, marker: Path) -> None:
    """Until the process has reached its pause phase (it wrote ``marker``)."""
    deadline = time.monotonic() + TIMEOUT_S
    while not marker.exists():
        if proc.poll() is not None:
            out, err = proc.communicate()
            pytest.fail(f"the collect ended (rc {proc.returncode}) before its pause: {err}")
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail("the collect did not reach its pause in time")
        time.sleep(0.02)


# ---------------------------------------------------------------------------- the claim
def test_two_concurrent_collects_one_wins_the_other_refuses(datasets_root: Path) -> None:
    """Started together (either may win): one dataset, whole, and one clear refusal."""
    procs = {seed: start(datasets_root, "race-v0", seed=seed, episodes=2) for seed in (1, 7)}
    results = {seed: finish(p) for seed, p in procs.items()}
    winners = [seed for seed, (rc, _, _) in results.items() if rc == 0]
    assert len(winners) == 1, results
    (loser,) = set(results) - set(winners)
    rc, out, err = results[loser]
    assert rc == 2 and out == ""
    assert len(err.strip().splitlines()) == 1, err
    assert "race-v0" in err and ("already exists" in err or "being written" in err)
    assert seeds_of("race-v0") == [winners[0], winners[0] + 1]
    assert hidden(datasets_root) == []


def test_the_loser_never_touches_the_winners_dataset(datasets_root: Path, tmp_path: Path) -> None:
    """The winner holds its claim up to its rename; a run started meanwhile is refused at
    once, and the winner's staged dataset, then its final one, are as the winner made them."""
    marker = tmp_path / "pause"
    winner = start(datasets_root, "held-v0", seed=3, pause="move", marker=marker)
    wait_for_pause(winner, marker)
    staged = datasets_root / staging_name("held-v0") / "held-v0"
    before = sorted((p.relative_to(staged), p.stat().st_mtime_ns, p.stat().st_size)
                    for p in staged.rglob("*"))
    rc, out, err = finish(start(datasets_root, "held-v0", seed=9))
    assert rc == 2 and out == ""
    assert err.strip() == (f"error: dataset 'held-v0' is being written by another run "
                           f"(pid {winner.pid} on {os.uname().nodename}); wait for it, or "
                           "choose another --out; no dataset written")
    after = sorted((p.relative_to(staged), p.stat().st_mtime_ns, p.stat().st_size)
                   for p in staged.rglob("*"))
    assert after == before and not (datasets_root / "held-v0").exists()
    marker.unlink()  # let the winner go on
    rc, out, err = finish(winner)
    assert rc == 0 and "wrote Minari dataset held-v0" in out
    assert seeds_of("held-v0") == [3]
    rc, _, err = finish(start(datasets_root, "held-v0", seed=9))  # and after it: the dataset exists
    assert rc == 2 and "already exists" in err
    assert seeds_of("held-v0") == [3] and hidden(datasets_root) == []


def test_claim_is_exclusive_and_released(tmp_path: Path) -> None:
    with DatasetClaim.acquire(tmp_path, "ns/a-v0") as claim:
        assert claim.held and claim.staging.is_dir() and claim.lock_path.exists()
        with pytest.raises(DatasetBusyError, match=rf"'ns/a-v0'.*pid {os.getpid()}"):
            DatasetClaim.acquire(tmp_path, "ns/a-v0")
        DatasetClaim.acquire(tmp_path, "ns/b-v0").release()  # other ids are free
    assert not claim.held and list(tmp_path.iterdir()) == []
    DatasetClaim.acquire(tmp_path, "ns/a-v0").release()  # free again


def test_move_into_place_never_replaces_a_dataset(tmp_path: Path) -> None:
    staged, final = tmp_path / "staged", tmp_path / "final"
    for folder, text in ((staged, "new"), (final, "old")):
        folder.mkdir()
        (folder / "data").write_text(text)
    with pytest.raises(FileExistsError):
        move_into_place(staged, final)
    assert (final / "data").read_text() == "old" and (staged / "data").read_text() == "new"
    move_into_place(staged, final, overwrite=True)
    assert (final / "data").read_text() == "new" and sorted(tmp_path.iterdir()) == [final]


def test_a_dataset_appearing_during_the_run_is_kept(datasets_root: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """Something that does not claim ids (another tool) writes the dataset meanwhile: the
    rename refuses, the other dataset stays, the staging folder goes."""
    real = collect_mod._write_staged

    def others_meanwhile(staging, dataset_id, *args, **kwargs):
        real(staging, dataset_id, *args, **kwargs)
        (datasets_root / dataset_id / "data").mkdir(parents=True)
        (datasets_root / dataset_id / "data" / "theirs").write_text("theirs")

    monkeypatch.setattr(collect_mod, "_write_staged", others_meanwhile)
    with pytest.raises(collect_mod.DatasetExistsError, match="appeared"):
        collect(CollectSettings(ENV_ID, episodes=1), "late-v0", workers=1, progress=False)
    assert (datasets_root / "late-v0" / "data" / "theirs").read_text() == "theirs"
    assert hidden(datasets_root) == []


def test_a_dataset_written_in_chunks_equals_one_written_at_once(
        datasets_root: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Chunks (between which a Ctrl-C is acted on) change nothing in the dataset."""
    settings = CollectSettings(ENV_ID, episodes=3, seed=3)
    collect(settings, "whole-v0", workers=1, progress=False)
    monkeypatch.setattr(collect_mod, "WRITE_CHUNK_EPISODES", 1)
    collect(settings, "chunks-v0", workers=1, progress=False)
    whole, chunks = minari.load_dataset("whole-v0"), minari.load_dataset("chunks-v0")
    assert (chunks.total_episodes, chunks.total_steps) == (whole.total_episodes,
                                                          whole.total_steps)
    assert seeds_of("chunks-v0") == seeds_of("whole-v0") == [3, 4, 5]
    for a, b in zip(whole.iterate_episodes(), chunks.iterate_episodes(), strict=True):
        assert a.id == b.id
        np.testing.assert_array_equal(a.actions, b.actions)
        np.testing.assert_array_equal(a.observations["observation"],
                                      b.observations["observation"])
    meta_a, meta_b = whole.storage.metadata, chunks.storage.metadata
    assert {k: v for k, v in meta_a.items() if k != "dataset_id"} == \
        {k: v for k, v in meta_b.items() if k != "dataset_id"}


# ---------------------------------------------------------------------------- Ctrl-C
@pytest.mark.parametrize(("phase", "workers"), [
    ("claimed", 1), ("results", 1), ("results", 2), ("write", 1), ("move", 1)])
def test_ctrl_c_at_every_phase_leaves_nothing(datasets_root: Path, tmp_path: Path, phase: str,
                                              workers: int) -> None:
    marker = tmp_path / "pause"
    proc = start(datasets_root, "ns/int-v0", episodes=2, workers=workers, pause=phase,
                 marker=marker)
    wait_for_pause(proc, marker)
    if phase in ("write", "move"):  # part of, or all of, the dataset is staged
        assert (datasets_root / staging_name("ns/int-v0") / "ns" / "int-v0" / "data").is_dir()
    proc.send_signal(signal.SIGINT)
    rc, out, err = finish(proc)
    assert (rc, out, err) == (130, "", "interrupted: no dataset written\n")
    assert not (datasets_root / "ns" / "int-v0").exists()
    assert hidden(datasets_root) == []  # claim and staging folder gone


def test_ctrl_c_after_the_rename_says_the_dataset_is_kept(datasets_root: Path,
                                                          tmp_path: Path) -> None:
    marker = tmp_path / "pause"
    proc = start(datasets_root, "done-v0", seed=4, pause="moved", marker=marker)
    wait_for_pause(proc, marker)
    proc.send_signal(signal.SIGINT)
    rc, out, err = finish(proc)
    assert rc == 130 and out == ""
    assert err == (f"interrupted after the dataset was complete: done-v0 kept at "
                   f"{datasets_root / 'done-v0'}\n")
    assert seeds_of("done-v0") == [4] and hidden(datasets_root) == []


class _RaisesCtrlCWhenCollected:
    """Sends SIGINT from its finaliser: the KeyboardInterrupt is raised there, where Python
    prints and drops it (as in h5py's weakref callbacks while a dataset is written)."""

    def __del__(self) -> None:
        os.kill(os.getpid(), signal.SIGINT)


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_a_swallowed_keyboard_interrupt_still_stops_the_run(
        datasets_root: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    real = collect_mod.Worker.run
    swallowed: list[BaseException | None] = []
    monkeypatch.setattr(sys, "unraisablehook", lambda u: swallowed.append(u.exc_value))

    def run(self, index: int):
        _RaisesCtrlCWhenCollected()  # collected at once: its KeyboardInterrupt is dropped
        return real(self, index)

    monkeypatch.setattr(collect_mod.Worker, "run", run)
    with pytest.raises(KeyboardInterrupt):
        collect(CollectSettings(ENV_ID, episodes=2), "swallow-v0", workers=1, progress=False)
    assert [type(e) for e in swallowed] == [KeyboardInterrupt]  # Python dropped it ...
    # ... collect did not
    assert not (datasets_root / "swallow-v0").exists() and hidden(datasets_root) == []
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored


def test_ctrl_c_during_the_write_stops_it_before_the_rename(
        datasets_root: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The write is deferred: the SIGINT raises nothing inside h5py, and is acted on
    before the rename."""
    real = collect_mod._write_staged

    def interrupted(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGINT)
        real(*args, **kwargs)

    monkeypatch.setattr(collect_mod, "_write_staged", interrupted)
    with pytest.raises(KeyboardInterrupt):
        collect(CollectSettings(ENV_ID, episodes=1), "late-int-v0", workers=1,
                progress=False)
    assert not (datasets_root / "late-int-v0").exists() and hidden(datasets_root) == []


# ---------------------------------------------------------------------------- leftovers
def test_only_dead_runs_staging_folders_are_removed(datasets_root: Path, tmp_path: Path,
                                                    caplog: pytest.LogCaptureFixture) -> None:
    datasets_root.mkdir(parents=True)
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True, timeout=TIMEOUT_S)
    stale = datasets_root / staging_name("old/stale-v0")
    (stale / "old" / "stale-v0" / "data").mkdir(parents=True)
    (stale.parent / f"{stale.name}.lock").write_text(
        f'{{"pid": {dead.stdout.strip()}, "host": "h", "dataset_id": "old/stale-v0"}}')
    # an earlier version's staging folder: no lock file
    legacy = datasets_root / ".collect-k2j4x9a1"
    (legacy / "x-v0").mkdir(parents=True)
    live = DatasetClaim.acquire(datasets_root, "live-v0")  # a live run (this process, pid recorded)
    (live.staging / "live-v0").mkdir()
    try:
        with caplog.at_level(logging.WARNING, logger=claims.__name__):
            collect(CollectSettings(ENV_ID, episodes=1), "next-v0", workers=1, progress=False)
        assert not stale.exists() and not legacy.exists()
        assert (live.staging / "live-v0").is_dir() and live.lock_path.exists()
        assert hidden(datasets_root) == sorted([live.staging.name, live.lock_path.name])
        messages = [r.getMessage() for r in caplog.records if r.name == claims.__name__]
        assert len(messages) == 2
        assert any(str(stale) in m and f"pid {dead.stdout.strip()}" in m
                   and "old/stale-v0" in m for m in messages)
        assert any(str(legacy) in m and "unknown run" in m for m in messages)
    finally:
        live.release()
    assert remove_stale_staging(datasets_root) == [] and hidden(datasets_root) == []


def test_a_killed_run_leaves_staging_that_the_next_run_removes(datasets_root: Path,
                                                              tmp_path: Path) -> None:
    marker = tmp_path / "pause"
    proc = start(datasets_root, "ns/killed-v0", pause="write", marker=marker)
    wait_for_pause(proc, marker)
    proc.kill()
    finish(proc)
    name = staging_name("ns/killed-v0")
    assert hidden(datasets_root) == [name, f"{name}.lock"]  # what SIGKILL leaves
    rc, out, err = finish(start(datasets_root, "ns/killed-v0", seed=5))  # the same id again
    assert rc == 0, err
    assert f"removed the staging folder {datasets_root / name}" in err
    assert f"pid {proc.pid}" in err
    assert seeds_of("ns/killed-v0") == [5] and hidden(datasets_root) == []


# ---------------------------------------------------------------------------- workers
def _children(pid: int) -> set[int]:
    """Live processes whose parent is ``pid`` (Linux /proc)."""
    found = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            stat = _stat(int(entry.name))
            if stat is not None and int(stat[1]) == pid:
                found.add(int(entry.name))
    return found


def _stat(pid: int) -> list[str] | None:
    """``state, ppid, ...`` of a process, or None if it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return text.rpartition(")")[2].split()


def _alive(pid: int) -> bool:
    stat = _stat(pid)
    return stat is not None and stat[0] not in ("Z", "X")  # a zombie is dead


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")
def test_workers_and_resource_tracker_die_with_a_killed_parent(datasets_root: Path,
                                                               tmp_path: Path) -> None:
    marker = tmp_path / "pause"
    proc = start(datasets_root, "orphan-v0", episodes=6, workers=2, pause="results", marker=marker)
    wait_for_pause(proc, marker)  # one episode back: both workers are up
    children = _children(proc.pid)
    commands = {pid: Path(f"/proc/{pid}/cmdline").read_bytes() for pid in children}
    assert sum(b"spawn_main" in c for c in commands.values()) == 2, commands
    assert sum(b"resource_tracker" in c for c in commands.values()) == 1, commands
    proc.kill()
    finish(proc)
    deadline = time.monotonic() + 10.0
    while any(_alive(pid) for pid in children) and time.monotonic() < deadline:
        time.sleep(0.05)
    left = [pid for pid in children if _alive(pid)]
    for pid in left:  # do not leave them behind even when the test fails
        os.kill(pid, signal.SIGKILL)
    assert left == []


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")
def test_the_watchdog_fallback_ends_a_process_whose_parent_died() -> None:
    """Where prctl is missing, a thread watches the parent pid (run here on Linux too)."""
    grandchild = ("import os, threading, time\n"
                  "from agents.common.processes import _watch_parent\n"
                  "threading.Thread(target=_watch_parent, args=(os.getppid(),),"
                  " daemon=True).start()\n"
                  "print(os.getpid(), flush=True)\n"
                  "time.sleep(60)\n")
    middle = subprocess.Popen(
        [sys.executable, "-c", "import subprocess, sys, time\n"
         f"subprocess.Popen([sys.executable, '-c', {grandchild!r}])\ntime.sleep(60)\n"],
        stdout=subprocess.PIPE, text=True)
    try:
        assert middle.stdout is not None
        pid = int(middle.stdout.readline())
        assert _alive(pid)
    finally:
        middle.kill()
        middle.communicate(timeout=TIMEOUT_S)
    deadline = time.monotonic() + 10.0
    while _alive(pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    if _alive(pid):  # pragma: no cover - do not leave it behind
        os.kill(pid, signal.SIGKILL)
        pytest.fail("the watchdog did not end the orphan")
