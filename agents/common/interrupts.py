"""Ctrl-C (SIGINT) that is never lost: remembered, raised, or held back over a critical step.

Python's own SIGINT handler raises :class:`KeyboardInterrupt` at whatever bytecode runs
next, and that can be a finaliser or a weakref callback (h5py runs many of them while it
writes), where the exception is printed as ``Exception ignored in ...`` and dropped: the
program goes on as if no Ctrl-C had come. :class:`Interrupts` replaces the handler for a
``with`` block and *remembers* every SIGINT, so a swallowed one is still seen at the next
:meth:`Interrupts.check`; inside :meth:`Interrupts.deferred` it only remembers (no
exception in the middle of a rename or a clean-up), and the code decides where to stop.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType, TracebackType
from typing import Any


class Interrupts:
    """SIGINT for the duration of a ``with`` block (main thread only; elsewhere the
    handler cannot be set, and only :meth:`check` of a flag never set is left). A SIGINT
    that is ignored (``SIG_IGN``, e.g. a background job of a script) stays ignored.

    Outside :meth:`deferred` a SIGINT raises :class:`KeyboardInterrupt` at once, as
    Python's default handler does; in every case :attr:`received` turns true.
    """

    def __init__(self) -> None:
        self.received = False
        self._deferring = 0
        self._previous: Any = None
        self._installed = False

    def __enter__(self) -> Interrupts:
        if (threading.current_thread() is threading.main_thread()
                and signal.getsignal(signal.SIGINT) is not signal.SIG_IGN):
            self._previous = signal.signal(signal.SIGINT, self._handle)
            self._installed = True
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 traceback: TracebackType | None) -> None:
        if self._installed:
            signal.signal(signal.SIGINT,
                          signal.SIG_DFL if self._previous is None else self._previous)
            self._installed = False

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.received = True
        if not self._deferring:
            raise KeyboardInterrupt

    @contextlib.contextmanager
    def deferred(self) -> Iterator[None]:
        """A block a SIGINT does not break into; it is only remembered (see :meth:`check`)."""
        self._deferring += 1
        try:
            yield
        finally:
            self._deferring -= 1

    def check(self) -> None:
        """Raise :class:`KeyboardInterrupt` if a SIGINT has come (even one swallowed)."""
        if self.received:
            raise KeyboardInterrupt
