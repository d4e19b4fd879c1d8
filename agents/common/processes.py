"""Run a function over items in spawned worker processes, yielding results as they finish.

Shared by :mod:`agents.learning.collect` and :mod:`agents.benchmark.run`. Workers are *spawned* (not
forked: torch and the solvers hold threads), ignore Ctrl-C (the parent handles it), and
are terminated at once when the consumer stops early or a task fails, so an interrupted
run never waits for the tasks still running.

Workers die with their parent, however it dies (SIGKILL included; see
:func:`die_with_parent`), and with the last of them goes multiprocessing's resource
tracker (it ends when every holder of its pipe, the parent and the workers, is gone).
"""

from __future__ import annotations

import ctypes
import logging
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Generator, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar

T = TypeVar("T")
R = TypeVar("R")

#: ``prctl`` option: the signal this process gets when its parent exits (linux/prctl.h).
PR_SET_PDEATHSIG = 1
#: How often the watchdog thread (systems without ``prctl``) looks at the parent pid (s).
WATCHDOG_PERIOD_S = 0.5


def _watch_parent(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(WATCHDOG_PERIOD_S)
    os._exit(1)


def die_with_parent(parent_pid: int) -> None:
    """End this process when its parent ``parent_pid`` ends (SIGKILL of the parent too).

    Linux: ``prctl(PR_SET_PDEATHSIG, SIGKILL)``: the kernel kills this process the moment
    its parent exits; nothing runs in the worker and nothing polls. (Strictly, "parent" is
    the thread that started the process: the pools here start their workers from the
    thread that consumes the results, which outlives them.) Elsewhere a daemon thread
    checks ``os.getppid()`` every :data:`WATCHDOG_PERIOD_S` and ends the process when it
    changes. Either way a parent that died before this call is caught here, by comparing
    ``os.getppid()`` with ``parent_pid``.
    """
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(PR_SET_PDEATHSIG, ctypes.c_ulong(signal.SIGKILL), ctypes.c_ulong(0),
                      ctypes.c_ulong(0), ctypes.c_ulong(0)) != 0:
            error = ctypes.get_errno()
            raise OSError(error, f"prctl(PR_SET_PDEATHSIG) failed: {os.strerror(error)}")
    else:
        threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True,
                         name="parent-watchdog").start()
    if os.getppid() != parent_pid:  # the parent is already gone
        os._exit(1)


def init_worker(parent_pid: int, level: int, setup: Callable[..., None] | None = None,
                *args: Any) -> None:
    """Worker start: die with ``parent_pid``, ignore SIGINT, log at ``level``, then
    ``setup(*args)``."""
    die_with_parent(parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s[%(process)d]: %(message)s")
    if setup is not None:
        setup(*args)


def results_as_completed(fn: Callable[[T], R], items: Iterable[T], workers: int,
                         error: type[Exception] = RuntimeError,
                         setup: Callable[..., None] | None = None,
                         setup_args: tuple[Any, ...] = ()) -> Generator[R, None, None]:
    """``fn(item)`` for every item in ``workers`` spawned processes, in finishing order.

    ``setup(*setup_args)`` runs once in each worker (module-level callables only: they
    are pickled). A failed task or a dead worker raises ``error`` naming the cause.
    Stopped early, the pool's workers are terminated: the multiprocessing children of
    this process started since the pool was made (so do not start other pools from
    other threads meanwhile).
    """
    before = set(mp.active_children())
    pool = ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"),
                               initializer=init_worker,
                               initargs=(os.getpid(), logging.getLogger().level, setup,
                                         *setup_args))
    finished = False
    try:
        pending = {pool.submit(fn, item) for item in items}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                try:
                    yield future.result()
                except BrokenProcessPool as exc:
                    raise error(f"a worker process died: {exc}") from exc
                except Exception as exc:
                    raise error(f"a worker failed: {type(exc).__name__}: {exc}") from exc
        finished = True
    finally:
        if not finished:  # stop now: do not wait for the tasks still running
            for process in set(mp.active_children()) - before:
                process.terminate()
        pool.shutdown(wait=finished, cancel_futures=True)
