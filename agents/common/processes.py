"""Run a function over items in spawned worker processes, yielding results as they finish.

Shared by :mod:`agents.learning.collect` and :mod:`agents.benchmark.run`. Workers are *spawned* (not
forked: torch and the solvers hold threads), ignore Ctrl-C (the parent handles it), and
are terminated at once when the consumer stops early or a task fails, so an interrupted
run never waits for the tasks still running.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import signal
from collections.abc import Callable, Generator, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar

T = TypeVar("T")
R = TypeVar("R")


def init_worker(level: int, setup: Callable[..., None] | None = None, *args: Any) -> None:
    """Worker start: ignore SIGINT, log at ``level``, then ``setup(*args)``."""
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
    """
    pool = ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"),
                               initializer=init_worker,
                               initargs=(logging.getLogger().level, setup, *setup_args))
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
            for process in list(getattr(pool, "_processes", {}).values()):
                process.terminate()
        pool.shutdown(wait=finished, cancel_futures=True)
