"""Tests of agents.common.interrupts: a SIGINT is raised, deferred, or remembered, never lost."""

from __future__ import annotations

import os
import signal

import pytest

from agents.common.interrupts import Interrupts


def test_sigint_raises_outside_deferred_and_is_remembered_inside() -> None:
    with Interrupts() as interrupts:
        with interrupts.deferred():
            os.kill(os.getpid(), signal.SIGINT)  # nothing raised here ...
            assert interrupts.received
        with pytest.raises(KeyboardInterrupt):
            interrupts.check()  # ... but it is acted on here
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
            pytest.fail("not raised")  # the handler runs before this line
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_an_ignored_sigint_stays_ignored() -> None:
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with Interrupts() as interrupts:
            os.kill(os.getpid(), signal.SIGINT)
            interrupts.check()
            assert not interrupts.received
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, previous)
