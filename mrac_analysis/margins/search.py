"""Bisection on simulations: the boundary between a passing and a failing value.

Each search starts from a value that passes (the nominal loop), steps away from it
geometrically (doubling the delay or the gain, halving the gain or the bandwidth) until a run
fails or the range ends, then bisects between the last pass and the first failure. The margin
reported is the passing side (:attr:`Boundary.passed`): that run was simulated and met the
criterion, and the failing one (:attr:`Boundary.failed`) lies one resolution step beyond it. A
loop may fail at isolated values below the boundary found (the search assumes, as the margins'
definitions do, one transition); the tests check both sides of every boundary.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

__all__ = ["Boundary", "search_ratio", "search_steps"]


@dataclass(frozen=True)
class Boundary:
    """The boundary a search located.

    Attributes
    ----------
    passed : float or None
        The farthest value from the nominal that passed: the margin (None when the first value
        tried beyond the nominal already failed and no passing value was found).
    failed : float or None
        The nearest value beyond it that failed (None: nothing failed within the range, and
        ``passed`` is the range's end).
    runs : int
        Simulations the search ran.
    """

    passed: float | None
    failed: float | None
    runs: int

    @property
    def bounded(self) -> bool:
        """Whether a failure was found (else the margin is at least the range's end)."""
        return self.failed is not None


def search_steps(passes: Callable[[int], bool], *, limit: int) -> Boundary:
    """The largest whole ``k`` in ``[0, limit]`` that passes with ``k + 1`` failing, for a
    monotone-looking ``passes`` with ``passes(0)`` true: doubling from 1, then bisection."""
    runs = 0
    good, k = 0, 1
    bad: int | None = None
    while k <= limit:
        runs += 1
        if passes(k):
            good = k
            k *= 2
        else:
            bad = k
            break
    if bad is None:
        if good < limit:
            runs += 1
            if passes(limit):
                return Boundary(float(limit), None, runs)
            bad = limit
        else:
            return Boundary(float(good), None, runs)
    while bad - good > 1:
        mid = (good + bad) // 2
        runs += 1
        if passes(mid):
            good = mid
        else:
            bad = mid
    return Boundary(float(good), float(bad), runs)


def search_ratio(
    passes: Callable[[float], bool], *, start: float, end: float, ratio: float
) -> Boundary:
    """The boundary between ``start`` (assumed to pass) and ``end`` (above or below it),
    stepping by factors of 2 towards ``end`` and bisecting geometrically until the failing
    value is within ``ratio`` of the passing one."""
    runs = 0
    up = end > start
    good, value = start, start * (2.0 if up else 0.5)
    bad: float | None = None
    while (value <= end) if up else (value >= end):
        runs += 1
        if passes(value):
            good = value
            value = value * 2.0 if up else value * 0.5
        else:
            bad = value
            break
    if bad is None:
        if good != end:
            runs += 1
            if passes(end):
                return Boundary(end, None, runs)
            bad = end
        else:
            return Boundary(good, None, runs)
    while max(good, bad) / min(good, bad) > ratio:
        mid = math.sqrt(good * bad)
        runs += 1
        if passes(mid):
            good = mid
        else:
            bad = mid
    return Boundary(good, bad, runs)
