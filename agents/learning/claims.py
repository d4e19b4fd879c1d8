"""Claims on dataset ids: one writer per id, its staging folder, and leftovers of dead runs.

A run that writes the dataset ``ID`` under a datasets root first *claims* it, and holds
the claim until the dataset is in place or abandoned. In the root (hidden entries, which
Minari's listings skip)::

    .collect-<ID, %-quoted>.lock   the claim: the owner holds an exclusive flock(2) on it;
                                   it holds the owner's pid, host and id (JSON, for messages)
    .collect-<ID, %-quoted>/       the staging folder, made once the claim is held

Why ``flock``: the kernel drops the lock when its owner ends, however it ends (SIGKILL
included), so whether a claim or a staging folder is alive never rests on a pid (pids
are reused) or a clock. A second run for the same id finds the lock held and is refused
(:class:`DatasetBusyError`); a staging folder whose lock anyone can take belongs to a run
that died, and :func:`remove_stale_staging` (or the next claim of that id) removes it. A
live run's folder is never touched: its lock is held. A ``.collect-*`` folder without a
lock file (left by a version of this package before claims) counts as dead.

A lock file is removed by its holder while still locked; a run that opened the old file
just then finds, once it has the lock, that the path names another file (or none), and
opens it again, so two runs can never both hold a claim. :func:`move_into_place` never
replaces an existing dataset unless asked to.

POSIX only (``fcntl.flock``); the datasets root must be on a filesystem where flock
works between the processes involved (local disks; Linux NFS emulates it with fcntl
locks).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import logging
import os
import shutil
import socket
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from urllib.parse import quote

log = logging.getLogger(__name__)

#: Prefix of the claim files and staging folders in the datasets root.
STAGING_PREFIX = ".collect-"
#: Suffix of a stale staging folder renamed for removal (never in use: removed by anyone).
REMOVING_SUFFIX = ".removing"
#: A claim found held is tried again this many times, :data:`BUSY_RETRY_S` apart, so that
#: a run that holds it only to remove a dead run's leftovers (a rename) is waited for.
BUSY_RETRIES = 5
BUSY_RETRY_S = 0.02


class DatasetBusyError(RuntimeError):
    """Another live run holds the claim on this dataset id."""


@dataclass(frozen=True)
class Owner:
    """Who holds (or held) a claim, as its lock file records it (for messages only)."""

    pid: int | None = None
    host: str | None = None
    dataset_id: str | None = None

    @classmethod
    def read(cls, lock: Path) -> Owner:
        """The record in ``lock`` (an empty :class:`Owner` if missing or unreadable)."""
        try:
            data = json.loads(lock.read_text())
            return cls(int(data["pid"]), str(data.get("host")), str(data.get("dataset_id")))
        except (OSError, ValueError, TypeError, KeyError):
            return cls()

    def describe(self) -> str:
        if self.pid is None:
            return "an unknown run"
        return f"pid {self.pid}" + (f" on {self.host}" if self.host else "")


def staging_name(dataset_id: str) -> str:
    """The name of ``dataset_id``'s staging folder (its lock file adds ``.lock``)."""
    return STAGING_PREFIX + quote(dataset_id, safe="")


def _try_lock(path: Path) -> int | None:
    """An fd holding an exclusive flock on ``path`` (made if missing), or None if another
    open file holds it."""
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return None
        except BaseException:
            os.close(fd)
            raise
        try:
            here, there = os.fstat(fd), os.stat(path)
            if (here.st_dev, here.st_ino) == (there.st_dev, there.st_ino):
                return fd
        except FileNotFoundError:
            pass
        os.close(fd)  # its holder removed the file as we opened it: open the new one


def _unlock(path: Path, fd: int) -> None:
    """Remove the lock file (still holding it), then let go."""
    try:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)
    finally:
        os.close(fd)


def _remove_dead(staging: Path, owner: Owner) -> None:
    """Remove a dead run's staging folder (its claim held by the caller): renamed first,
    so that the claim is soon free again and a removal cut short is finished by anyone."""
    trash = staging.with_name(f"{STAGING_PREFIX}{uuid.uuid4().hex}{REMOVING_SUFFIX}")
    os.rename(staging, trash)
    log.warning("removed the staging folder %s left by a run that ended without cleaning "
                "up (%s, dataset %s)", staging, owner.describe(), owner.dataset_id or "?")
    shutil.rmtree(trash, ignore_errors=True)


def remove_stale_staging(root: Path) -> list[Path]:
    """Remove the staging folders in ``root`` whose runs are dead (each logged as a
    warning); live runs' folders are left alone. Returns the folders removed."""
    if not root.is_dir():
        return []
    names: set[str] = set()
    for entry in root.iterdir():
        if not entry.name.startswith(STAGING_PREFIX):
            continue
        if entry.name.endswith(REMOVING_SUFFIX):  # a removal cut short
            shutil.rmtree(entry, ignore_errors=True)
        elif entry.name.endswith(".lock"):
            names.add(entry.name[:-len(".lock")])
        elif entry.is_dir():
            names.add(entry.name)
    removed: list[Path] = []
    for name in sorted(names):
        lock, staging = root / f"{name}.lock", root / name
        fd = _try_lock(lock)
        if fd is None:
            log.debug("staging folder %s is in use (%s)", staging, Owner.read(lock).describe())
            continue
        try:
            if staging.is_dir():
                _remove_dead(staging, Owner.read(lock))
                removed.append(staging)
        finally:
            _unlock(lock, fd)
    return removed


class DatasetClaim:
    """The exclusive claim on ``dataset_id`` in ``root`` (see the module doc), with its
    empty staging folder :attr:`staging`; a context manager that releases it.

    Use :meth:`acquire` to make one.
    """

    def __init__(self, root: Path, dataset_id: str, fd: int) -> None:
        self.root = root
        self.dataset_id = dataset_id
        self.lock_path = root / f"{staging_name(dataset_id)}.lock"
        self.staging = root / staging_name(dataset_id)
        self._fd: int | None = fd

    @classmethod
    def acquire(cls, root: Path, dataset_id: str) -> DatasetClaim:
        """Claim ``dataset_id`` in ``root`` (made if missing) and make its staging folder.

        Raises:
            DatasetBusyError: another live run holds the claim.
        """
        root.mkdir(parents=True, exist_ok=True)
        lock = root / f"{staging_name(dataset_id)}.lock"
        fd = _try_lock(lock)
        for _ in range(BUSY_RETRIES):
            if fd is not None:
                break
            time.sleep(BUSY_RETRY_S)
            fd = _try_lock(lock)
        if fd is None:
            raise DatasetBusyError(
                f"dataset {dataset_id!r} is being written by another run "
                f"({Owner.read(lock).describe()}); wait for it, or choose another --out")
        claim = cls(root, dataset_id, fd)
        try:
            previous = Owner.read(lock)
            record = {"pid": os.getpid(), "host": socket.gethostname(),
                      "dataset_id": dataset_id}
            os.ftruncate(fd, 0)
            os.pwrite(fd, json.dumps(record).encode(), 0)
            if claim.staging.exists():  # its owner died: we hold the lock
                _remove_dead(claim.staging, previous)
            claim.staging.mkdir()
        except BaseException:
            claim.release()
            raise
        return claim

    @property
    def held(self) -> bool:
        return self._fd is not None

    def release(self) -> None:
        """Remove the staging folder (and whatever is left in it) and give up the claim."""
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        try:
            shutil.rmtree(self.staging, ignore_errors=True)
        finally:
            _unlock(self.lock_path, fd)

    def __enter__(self) -> DatasetClaim:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.release()


def move_into_place(staged: Path, final: Path, overwrite: bool = False) -> None:
    """Rename the folder ``staged`` to ``final``; an existing ``final`` is refused
    (:class:`FileExistsError`) unless ``overwrite``, and then replaced only once the new
    one is in place (the old one is moved beside it, to ``.NAME.old-PID``, meanwhile)."""
    final.parent.mkdir(parents=True, exist_ok=True)
    if not (overwrite and final.exists()):
        _rename_no_replace(staged, final)
        return
    old = final.with_name(f".{final.name}.old-{os.getpid()}")
    os.rename(final, old)
    try:
        _rename_no_replace(staged, final)
    except BaseException:
        os.rename(old, final)  # put the previous dataset back
        raise
    shutil.rmtree(old, ignore_errors=True)


def _rename_no_replace(source: Path, target: Path) -> None:
    """``rename(2)`` that never replaces ``target``: refused if it exists, and rename(2)
    itself fails on a non-empty target folder (so a dataset that appears in between is
    not replaced either)."""
    if target.exists() or target.is_symlink():
        raise FileExistsError(errno.EEXIST, "already exists", str(target))
    try:
        os.rename(source, target)
    except OSError as error:
        if error.errno in (errno.ENOTEMPTY, errno.EEXIST):
            raise FileExistsError(errno.EEXIST, "already exists", str(target)) from error
        raise
