"""The every-start check of persistent excitation: ``lambda_min(W(t_k))`` bounded below for every
sample start ``t_k`` (from evaluated windows and their overlaps), the sustained-excitation
comparison of the first and last windows, and the automatic window length."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from .gram import AUTO_WINDOW_HORIZON, MAX_WINDOWS, SCAN_STARTS, _GramSums, _strided

__all__ = [
    "ABSOLUTE_THRESHOLD",
    "AUTO_WINDOW_FRACTION",
    "RELATIVE_THRESHOLD",
]

RELATIVE_THRESHOLD = 1e-6
"""Default threshold relative to ``max_k lambda_max(W(t_k))``: the weakest direction must carry at
least this fraction of the strongest one's excitation."""

ABSOLUTE_THRESHOLD = 1e-12
"""Default absolute floor, per unit window length (threshold ``>= 1e-12 * T``)."""

AUTO_WINDOW_FRACTION = 0.9
"""Automatic window: the shortest ``T`` whose ``alpha(T)/T`` is within this fraction of the best."""


def _auto_window(scan: list[tuple[float, float]]) -> float:
    levels = [alpha / length for length, alpha in scan]
    best = max(levels)
    if best <= 0:
        return max(length for length, _ in scan)
    return min(
        length
        for (length, _), level in zip(scan, levels, strict=True)
        if level >= AUTO_WINDOW_FRACTION * best
    )


@dataclass
class _Check:
    """Outcome of :func:`_check_every_start` for one window length."""

    evaluated: np.ndarray  # sorted start indices evaluated exactly
    low: np.ndarray
    high: np.ndarray
    vectors: np.ndarray
    lower_bound: float  # over every sample start; meaningful when ``unresolved == 0``
    unresolved: int  # intervals between evaluated starts the bound could not close
    last: int  # index of the last admissible start
    threshold: float


def _default_threshold(strongest: float, window: float) -> float:
    return max(RELATIVE_THRESHOLD * strongest, ABSOLUTE_THRESHOLD * window)


def _check_every_start(
    sums: _GramSums, window: float, threshold: float | None, *, max_evaluations: int
) -> _Check:
    """``lambda_min(W(t_k))`` against the threshold for every sample start ``t_k``.

    Windows are evaluated exactly at evenly spread starts; between two neighbours ``t_a < t_b``
    every window ``[t, t + T]`` with ``t_a <= t <= t_b`` contains ``[t_b, t_a + T]``, so its Gram
    matrix is at least the overlap's (``phi phi^T`` is positive semidefinite) and
    ``lambda_min`` of the overlap bounds all of them from below. An interval whose bound does not
    clear the threshold is split at an evaluated midpoint until the bound clears, an evaluated
    window fails, or no start is left between the two (then every start in it was evaluated).
    The default threshold (``threshold=None``) is computed from the first evaluated windows.
    """
    t = sums.t
    last = sums.last_start(window)
    # Neighbours about a quarter window apart at most, so that overlaps carry most of a window.
    gap = max(1, int(np.searchsorted(t, t[0] + 0.25 * window, side="right")) - 1)
    count = min(max(MAX_WINDOWS, math.ceil((last + 1) / gap) + 1), max_evaluations)
    first = _strided(last, count)
    known: dict[int, tuple[float, float, np.ndarray]] = {}

    def evaluate(idx: np.ndarray) -> None:
        low, high, vecs = sums.eigen(idx, t[idx] + window)
        for k, i in enumerate(idx.tolist()):
            known[i] = (float(low[k]), float(high[k]), vecs[k])

    evaluate(first)
    level = (
        _default_threshold(max(v[1] for v in known.values()), window)
        if threshold is None
        else threshold
    )
    pending = [(int(a), int(b)) for a, b in itertools.pairwise(first.tolist()) if b > a + 1]
    bound = math.inf
    unresolved = 0
    while pending and min(v[0] for v in known.values()) > level:
        a_idx = np.array([a for a, _ in pending])
        b_idx = np.array([b for _, b in pending])
        reach = t[a_idx] + window
        overlap = np.full(len(pending), -math.inf)
        inside = t[b_idx] <= reach
        if np.any(inside):
            overlap[inside], _, _ = sums.eigen(b_idx[inside], reach[inside])
        split = []
        for (a, b), value in zip(pending, overlap.tolist(), strict=True):
            if value > level:
                bound = min(bound, value)
            else:
                split.append((a, b))
        if len(split) > max_evaluations - len(known):
            unresolved = len(split)  # past the work limit: the verdict is "not shown"
            break
        mids = [(a + b) // 2 for a, b in split]
        if mids:
            evaluate(np.array(mids))
        pending = [
            pair
            for (a, b), m in zip(split, mids, strict=True)
            for pair in ((a, m), (m, b))
            if pair[1] > pair[0] + 1
        ]
    evaluated = np.array(sorted(known))
    return _Check(
        evaluated=evaluated,
        low=np.array([known[i][0] for i in evaluated.tolist()]),
        high=np.array([known[i][1] for i in evaluated.tolist()]),
        vectors=np.array([known[i][2] for i in evaluated.tolist()]),
        lower_bound=min(bound, min(v[0] for v in known.values())),
        unresolved=unresolved,
        last=last,
        threshold=level,
    )


def _decay(sums: _GramSums, length: float) -> tuple[float, float, float]:
    """``(early, late, d)``: min ``lambda_min`` of windows of length ``d = min(T, H/4)`` starting
    in the first ``d`` of the horizon and in the last ``d`` before the last start."""
    t = sums.t
    d = min(length, AUTO_WINDOW_HORIZON * float(t[-1] - t[0]))
    last = sums.last_start(d)
    early_end = int(np.searchsorted(t, t[0] + d + sums.slack, side="right")) - 1
    late_begin = int(np.searchsorted(t, t[last] - d - sums.slack, side="left"))
    early = np.unique(np.linspace(0, min(early_end, last), SCAN_STARTS).astype(int))
    late = np.unique(np.linspace(late_begin, last, SCAN_STARTS).astype(int))
    low_early, _, _ = sums.eigen(early, t[early] + d)
    low_late, _, _ = sums.eigen(late, t[late] + d)
    return float(np.min(low_early)), float(np.min(low_late)), d
