"""A hang guard for tests (a case that never ends fails instead of stalling the suite), and the
refusal check built on it.

It is a guard, not a timing: nothing here asserts how long a block took (the machines that run
the suite are shared and may be several times slower under coverage and load). Speed claims
live in ``benchmarks/``.
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator
from typing import Any

import pytest

from mrac_analysis import load_scenario
from mrac_analysis.exceptions import ScenarioError

HANG_SECONDS = 120.0
"""Far above any case's duration on a loaded machine, far below "never ends"."""


class Hang(BaseException):
    """Raised by the guard; a BaseException so that no ``except Exception`` swallows it."""


@contextlib.contextmanager
def hang_guard(seconds: float = HANG_SECONDS) -> Iterator[None]:
    """Interrupt the block after ``seconds`` (SIGALRM where available) with :class:`Hang`."""

    def interrupt(signum: int, frame: object) -> None:
        raise Hang(f"still running after {seconds} s")

    armed = hasattr(signal, "setitimer")
    if armed:
        previous = signal.signal(signal.SIGALRM, interrupt)
        signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        if armed:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)


def assert_refused(source: Any, *fragments: str) -> str:
    """``load_scenario(source)`` raises ScenarioError (under the hang guard) naming every
    fragment; returns the message."""
    with hang_guard(), pytest.raises(ScenarioError) as info:
        load_scenario(source)
    message = str(info.value)
    for fragment in fragments:
        assert fragment in message, message
    return message
