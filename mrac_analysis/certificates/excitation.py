"""Persistent-excitation certificate of a recorded regressor (lesson section 6, problem 5).

The regressor ``phi`` is persistently exciting (PE) if some ``T > 0`` and ``alpha > 0`` give
``int_t^{t+T} phi phi^T dtau >= alpha I`` for all ``t``. On recorded data this is a finite check:
the Gram matrix of every window of length ``T`` whose start is a sample time (evaluated, or
bounded below by the overlap of its evaluated neighbours), over the recorded horizon only, and
an excitation that does not die out across that horizon. When the first fails, the eigenvector of
the smallest eigenvalue of the worst window is the parameter combination ``v^T theta`` the data
cannot identify: the tracking proof forces only ``thetatilde^T phi -> 0``, which leaves
``thetatilde`` free along ``v``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._typing import ArrayLike, Float1D, Float2D
from ..exceptions import SolverError
from ..limits import Limits, check_excitation
from ._samples import time_grid
from ._solvers import import_cvxpy, select_solver, solve
from .base import Certificate

__all__ = ["ExcitationCertificate", "excitation_certificate", "gram_windows", "scan_windows"]

MAX_WINDOWS = 2000
"""Windows evaluated first, evenly spread over the starts (more where the bound needs them)."""

MAX_EVALUATIONS = 20_000
"""Most windows evaluated exactly by one certificate; past it the verdict is "not shown"."""

SCAN_STARTS = 500
"""Window starts per length when :func:`scan_windows` estimates ``alpha(T)`` to choose ``T``."""

RELATIVE_THRESHOLD = 1e-6
"""Default threshold relative to ``max_k lambda_max(W(t_k))``: the weakest direction must carry at
least this fraction of the strongest one's excitation."""

ABSOLUTE_THRESHOLD = 1e-12
"""Default absolute floor, per unit window length (threshold ``>= 1e-12 * T``)."""

CVXPY_WINDOWS = 32
"""Number of least-excited windows handed to cvxpy (fewer for many parameters, see
:data:`CVXPY_ENTRIES`)."""

CVXPY_ENTRIES = 8192
"""Most matrix entries (windows x p^2) of the cvxpy cross-check: its compile time grows fast
with the size (about 3 s for 32 windows of 20 x 20)."""

CVXPY_AGREEMENT = 1e-6
"""Relative tolerance (of ``max lambda_max``) for cvxpy's alpha to agree with numpy's."""

SCAN_POINTS = 24
"""Number of window lengths in the default geometric grid of :func:`scan_windows`."""

AUTO_WINDOW_FRACTION = 0.9
"""Automatic window: the shortest ``T`` whose ``alpha(T)/T`` is within this fraction of the best."""

AUTO_WINDOW_HORIZON = 0.25
"""Longest automatic window, as a fraction of the horizon: four disjoint windows fit, so the
first and the last windows see different parts of the run."""

DECAY_RATIO = 0.1
"""Sustained excitation: the windows starting in the last part of the horizon must carry at least
this fraction of the level of those starting in the first part (see :func:`excitation_certificate`).
The lesson's two-sine command keeps about 0.4 at the shortest windows; a constant command, whose
excitation is only the decaying transient, about 0.01 at 20 s."""

_BLOCK_BYTES = 32 * 1024**2
"""Memory of one batch of Gram matrices (windows are evaluated in batches of this size)."""


def _regressor(phi: ArrayLike, n_samples: int) -> Float2D:
    arr = np.asarray(phi, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[0] != n_samples or arr.shape[1] == 0:
        raise ValueError(
            f"phi must have shape (N, p) = ({n_samples}, p) matching t, got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(
            f"phi has non-finite entries (NaN or inf), first at phi[{bad[0]}, {bad[1]}]"
        )
    return arr


def _window_length(window: float, t: Float1D) -> float:
    value = float(window)
    horizon = float(t[-1] - t[0])
    if not (math.isfinite(value) and 0 < value <= horizon):
        raise ValueError(
            f"window must be a finite length in (0, {horizon:g}] (the recorded horizon), "
            f"got {window!r}"
        )
    return value


def _batch(p: int) -> int:
    return max(1, _BLOCK_BYTES // (8 * p * p * 6))


class _GramSums:
    """Integrals of ``phi phi^T`` from ``t[0]`` (forward) and to ``t[-1]`` (backward) at every
    sample: ``2 N p^2`` numbers, built in blocks so that no other ``(N, p, p)`` array exists.

    The integral over ``[t_a, end]`` is the difference of two of either, and the smaller pair has
    the smaller rounding, which keeps late windows of a decaying regressor (or early ones of a
    growing one) accurate relative to their size.
    """

    def __init__(self, t: Float1D, phi: Float2D) -> None:
        n, p = phi.shape
        self.t, self.phi, self.h = t, phi, np.diff(t)
        self.forward = np.zeros((n, p, p))
        self.backward = np.zeros((n, p, p))
        block = _batch(p)
        for lo in range(0, n - 1, block):
            hi = min(lo + block, n - 1)
            self.forward[lo + 1 : hi + 1] = self.forward[lo] + np.cumsum(self._pieces(lo, hi), 0)
        for hi in range(n - 1, 0, -block):
            lo = max(hi - block, 0)
            self.backward[lo:hi] = (
                self.backward[hi] + np.cumsum(self._pieces(lo, hi)[::-1], axis=0)[::-1]
            )
        self.slack = 1e-9 * float(np.min(self.h))

    def _outer(self, idx: Any) -> np.ndarray:
        rows = self.phi[idx]
        return rows[..., :, None] * rows[..., None, :]

    def _pieces(self, lo: int, hi: int) -> np.ndarray:
        """Trapezoid pieces ``0.5 h_i (phi_i phi_i^T + phi_{i+1} phi_{i+1}^T)``, i in [lo, hi)."""
        outer = self._outer(slice(lo, hi + 1))
        return 0.5 * self.h[lo:hi, None, None] * (outer[:-1] + outer[1:])

    def last_start(self, window: float) -> int:
        """Index of the last sample ``t_k`` with ``t_k + T <= t[-1]`` (up to rounding)."""
        t = self.t
        return int(np.searchsorted(t, t[-1] - window + self.slack, side="right")) - 1

    def integral(self, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """``int_{t[starts]}^{ends} phi phi^T`` (``ends >= t[starts]``), shape (K, p, p).

        The exact integral of the piecewise-linear interpolant of ``phi phi^T``: the trapezoid
        rule on the grid, extended consistently to an end between two samples.
        """
        t, h = self.t, self.h
        ends = np.minimum(ends, t[-1])
        j = np.clip(np.searchsorted(t, ends, side="right") - 1, 0, t.shape[0] - 2)
        j = np.maximum(j, starts)
        tau = (ends - t[j])[:, None, None]
        outer_j = self._outer(j)
        partial = tau * outer_j + 0.5 * tau**2 / h[j][:, None, None] * (
            self._outer(j + 1) - outer_j
        )
        forward, backward = self.forward, self.backward
        use_forward = np.trace(forward[j], axis1=1, axis2=2) <= np.trace(
            backward[starts], axis1=1, axis2=2
        )
        grid_part = np.where(
            use_forward[:, None, None],
            forward[j] - forward[starts],
            backward[starts] - backward[j],
        )
        return grid_part + partial

    def windows(self, starts: np.ndarray, window: float) -> np.ndarray:
        return self.integral(starts, self.t[starts] + window)

    def eigen(
        self, starts: np.ndarray, ends: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Smallest and largest eigenvalue and the smallest one's eigenvector, in batches."""
        p = self.phi.shape[1]
        low = np.empty(starts.shape[0])
        high = np.empty(starts.shape[0])
        vectors = np.empty((starts.shape[0], p))
        step = _batch(p)
        for lo in range(0, starts.shape[0], step):
            sl = slice(lo, lo + step)
            values, vecs = np.linalg.eigh(self.integral(starts[sl], ends[sl]))
            low[sl], high[sl], vectors[sl] = values[:, 0], values[:, -1], vecs[:, :, 0]
        return low, high, vectors


def _strided(last: int, count: int) -> np.ndarray:
    stride = max(1, math.ceil((last + 1) / count))
    starts = np.arange(0, last + 1, stride)
    return starts if starts[-1] == last else np.append(starts, last)


def _grams(t: Float1D, phi: Float2D, window: float, stride: int | None) -> tuple[Float1D, Any]:
    sums = _GramSums(t, phi)
    last = sums.last_start(window)
    if stride is None:
        starts = _strided(last, MAX_WINDOWS)
    else:
        starts = np.arange(0, last + 1, stride)
        if starts[-1] != last:
            starts = np.append(starts, last)
    return t[starts], sums.windows(starts, window)


def gram_windows(
    t: ArrayLike, phi: ArrayLike, window: float, *, stride: int | None = None
) -> tuple[Float1D, np.ndarray]:
    """Gram matrices ``W(t_k) = int_{t_k}^{t_k+T} phi phi^T dtau`` of sliding windows (section 6).

    The integral is the trapezoid rule on the grid, i.e. the exact integral of the piecewise-linear
    interpolant of ``phi phi^T``; a window end falling between two samples integrates that
    interpolant up to the end (so no end is rounded to a grid point). It is computed from
    cumulative sums, in ``O(N p^2)`` whatever the number of windows: each window is the difference
    of the two integrals from ``t[0]`` or of the two integrals to ``t[-1]``, whichever are smaller,
    so its rounding error is about ``N u`` times the smaller of ``||int_{t_0}^{t_k+T}||`` and
    ``||int_{t_k}^{t_N}||`` (``u`` the machine epsilon).

    Parameters
    ----------
    t : array_like, shape (N,)
        Strictly increasing sample times; the grid may be non-uniform.
    phi : array_like, shape (N, p) or (N,)
        Regressor samples, one row per sample time.
    window : float
        Window length ``T``, at most ``t[-1] - t[0]``.
    stride : int, optional
        Samples between consecutive window starts. Default: the smallest stride leaving at most
        about 2000 windows. The last admissible start is always included.

    Returns
    -------
    starts : ndarray, shape (K,)
        Window start times ``t_k``: sample times with ``t_k + T <= t[-1]``.
    W : ndarray, shape (K, p, p)
        Symmetric positive semidefinite Gram matrices.

    Raises
    ------
    ValueError
        If the shapes disagree, a value is non-finite, ``t`` is not increasing, or ``window`` is
        not in ``(0, t[-1] - t[0]]``.
    """
    grid = time_grid(t)
    reg = _regressor(phi, grid.shape[0])
    length = _window_length(window, grid)
    if stride is not None and (
        isinstance(stride, bool) or not isinstance(stride, (int, np.integer)) or stride < 1
    ):
        raise ValueError(f"stride must be a positive integer number of samples, got {stride!r}")
    return _grams(grid, reg, length, None if stride is None else int(stride))


def _default_windows(t: Float1D) -> list[float]:
    horizon = float(t[-1] - t[0])
    longest = AUTO_WINDOW_HORIZON * horizon
    shortest = min(10.0 * float(np.median(np.diff(t))), longest)
    return [float(w) for w in np.geomspace(shortest, longest, SCAN_POINTS)]


def _alpha(sums: _GramSums, window: float) -> float:
    starts = _strided(sums.last_start(window), SCAN_STARTS)
    low, _, _ = sums.eigen(starts, sums.t[starts] + window)
    return float(np.min(low))


def _scan(sums: _GramSums, windows: Sequence[float] | None) -> list[tuple[float, float]]:
    t = sums.t
    lengths = _default_windows(t) if windows is None else [_window_length(w, t) for w in windows]
    return [(w, _alpha(sums, w)) for w in lengths]


def scan_windows(
    t: ArrayLike, phi: ArrayLike, windows: Sequence[float] | None = None
) -> list[tuple[float, float]]:
    """Excitation level ``alpha(T) = min_k lambda_min(W(t_k))`` for several window lengths.

    An estimate for choosing ``T``: the minimum over at most 500 evenly spread starts
    (:data:`SCAN_STARTS`). :func:`excitation_certificate` then checks every start of the chosen
    ``T``.

    Parameters
    ----------
    t : array_like, shape (N,)
        Strictly increasing sample times.
    phi : array_like, shape (N, p) or (N,)
        Regressor samples.
    windows : sequence of float, optional
        Window lengths to try. Default: 24 lengths in geometric progression from 10 median sample
        steps to a quarter of the recorded horizon.

    Returns
    -------
    list of (float, float)
        ``(T, alpha(T))`` pairs, in the order of ``windows``.

    Notes
    -----
    :func:`excitation_certificate` with ``window=None`` uses the default grid and picks the
    shortest ``T`` whose per-unit-time level ``alpha(T)/T`` is at least 90 % of the best level
    (the longest ``T`` when no window is excited at all). Longer windows average more, so
    ``alpha(T)/T`` tends to creep up with ``T``; the shortest window that nearly reaches the best
    level is the strongest statement of uniform excitation in time. The grid stops at a quarter
    of the horizon so that the first and the last windows see different parts of the run (a
    window of half the horizon sees a decaying transient in every window).
    """
    grid = time_grid(t)
    return _scan(_GramSums(grid, _regressor(phi, grid.shape[0])), windows)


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


def _check_every_start(sums: _GramSums, window: float, threshold: float | None) -> _Check:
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
    count = min(max(MAX_WINDOWS, math.ceil((last + 1) / gap) + 1), MAX_EVALUATIONS)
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
        if len(split) > MAX_EVALUATIONS - len(known):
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


@dataclass(frozen=True, kw_only=True)
class ExcitationCertificate(Certificate):
    """Persistent excitation of a recorded regressor over sliding windows (lesson section 6).

    ``margin`` is the smaller of ``alpha_lower_bound - threshold`` (``alpha - threshold`` when
    some starts were left unresolved) and the sustained-excitation margin
    ``lambda_min(last windows) - DECAY_RATIO * lambda_min(first windows)``.

    Attributes
    ----------
    window : float
        Window length ``T``.
    alpha : float
        ``min lambda_min(W(t_k))`` over the windows evaluated exactly (numpy ``eigh``): the level
        of an actual window, so the true minimum over all starts is at most this.
    alpha_lower_bound : float
        A lower bound of ``lambda_min(W(t_k))`` over every sample start: the evaluated windows
        and, between them, the overlaps of neighbouring windows (see :attr:`checked`).
    alpha_cvxpy : float or None
        Largest ``a`` with ``W(t_k) >= a I`` for the least-excited windows, by cvxpy (None if
        skipped or the solve failed).
    threshold : float
        Excitation level required of every window.
    persistently_exciting : bool
        Every start's window is above ``threshold`` and the excitation is sustained.
    sustained : bool
        The windows starting last carry at least :data:`DECAY_RATIO` of the level of those
        starting first (a decaying excitation is not persistent).
    decay_ratio : float
        That ratio (``inf`` when the first windows carry nothing).
    starts_total : int
        Sample-time window starts in ``[t_0, t_N - T]``, every one of them covered.
    starts_unresolved : int
        Intervals between evaluated starts that the work limit left open (0 normally; then the
        verdict is "not shown").
    weakest_direction : ndarray, shape (p,)
        Unit eigenvector of the smallest eigenvalue of the worst evaluated window, its
        largest-magnitude component positive: the least identifiable combination ``v^T theta``.
    weakest_window_start : float
        Start time of the worst evaluated window.
    window_starts : ndarray, shape (K,)
        Start times of the windows evaluated exactly, increasing.
    levels : ndarray, shape (K,)
        ``lambda_min(W(t_k))`` of those windows, for plotting.
    parameter_names : tuple of str
        Names used in :attr:`explanation`.
    explanation : str
        The verdict in words.
    """

    window: float
    alpha: float
    alpha_lower_bound: float
    alpha_cvxpy: float | None
    threshold: float
    persistently_exciting: bool
    sustained: bool
    decay_ratio: float
    starts_total: int
    starts_unresolved: int
    weakest_direction: Float1D
    weakest_window_start: float
    window_starts: Float1D
    levels: Float1D
    parameter_names: tuple[str, ...]
    explanation: str

    def details(self) -> dict[str, Any]:
        return {
            "window": self.window,
            "alpha": self.alpha,
            "alpha_lower_bound": self.alpha_lower_bound,
            "alpha_cvxpy": self.alpha_cvxpy,
            "threshold": self.threshold,
            "persistently_exciting": self.persistently_exciting,
            "sustained": self.sustained,
            "decay_ratio": self.decay_ratio,
            "starts_total": self.starts_total,
            "starts_evaluated": int(self.window_starts.shape[0]),
            "starts_unresolved": self.starts_unresolved,
            "weakest_direction": self.weakest_direction,
            "weakest_window_start": self.weakest_window_start,
            "window_starts": self.window_starts,
            "levels": self.levels,
            "parameter_names": list(self.parameter_names),
            "explanation": self.explanation,
        }

    def __str__(self) -> str:
        return "\n".join([super().__str__(), f"  {self.explanation}"])


def _combination(direction: Float1D, names: tuple[str, ...]) -> str:
    terms = [(c, n) for c, n in zip(direction, names, strict=True) if abs(c) >= 0.005]
    text = ""
    for i, (c, n) in enumerate(terms):
        sign = "-" if c < 0 else ("" if i == 0 else "+")
        text += f"{' ' if i else ''}{sign}{' ' if i else ''}{abs(c):.2f}*{n}"
    return text


def _parameter_names(parameter_names: Sequence[str] | None, p: int) -> tuple[str, ...]:
    if parameter_names is None:
        return tuple(f"theta{i + 1}" for i in range(p))
    if isinstance(parameter_names, str):
        raise ValueError(f"parameter_names must be a sequence of {p} strings, got a string")
    names = tuple(str(n) for n in parameter_names)
    if len(names) != p:
        raise ValueError(
            f"parameter_names must have {p} entries (one per column of phi), got {names}"
        )
    return names


def _cvxpy_alpha(
    sums: _GramSums,
    starts: np.ndarray,
    window: float,
    levels: Float1D,
    scale: float,
    solver: str | None,
) -> tuple[float | None, str, list[str]]:
    """``max a`` s.t. ``W_k / scale - a I >= 0`` on the least-excited evaluated windows.

    The optimum over any subset of windows containing the worst one equals the optimum over all
    windows, so only the :data:`CVXPY_WINDOWS` least-excited ones are sent (fewer for many
    parameters, :data:`CVXPY_ENTRIES`; a few hundred PSD constraints take seconds to compile);
    the caller checks the result against numpy. Scaling by ``max lambda_max`` puts the data at
    the solver's absolute tolerances.
    """
    name = select_solver(solver)
    cp = import_cvxpy()
    p = sums.phi.shape[1]
    count = max(1, min(CVXPY_WINDOWS, CVXPY_ENTRIES // (p * p)))
    chosen = starts[np.argsort(levels)[:count]]
    grams = sums.windows(chosen, window)
    a = cp.Variable()
    eye = np.eye(p)
    constraints = [cp.Constant(0.5 * (g + g.T) / scale) - a * eye >> 0 for g in grams]
    problem = cp.Problem(cp.Maximize(a), constraints)
    try:
        status = solve(problem, name)
    except SolverError as e:
        return None, name, [f"cvxpy cross-check failed: {e}"]
    if status != "optimal" or a.value is None:
        return None, name, [f"cvxpy cross-check status {status}: its alpha is not used"]
    return (
        float(a.value) * scale,
        name,
        [f"cvxpy/{name} solved max a s.t. W_k >= a I on the {len(chosen)} least-excited windows"],
    )


def excitation_certificate(
    t: ArrayLike,
    phi: ArrayLike,
    *,
    window: float | None = None,
    threshold: float | None = None,
    parameter_names: Sequence[str] | None = None,
    solver: str | None = None,
    use_cvxpy: bool = True,
    start: float = 0.0,
    limits: Limits | None = None,
) -> ExcitationCertificate:
    """Check persistent excitation of recorded regressor data (lesson section 6, problem 5).

    Two conditions, both on the data over the recorded horizon (a finite check, not a proof for
    all ``t >= 0``):

    1. **Every window is excited.** ``lambda_min(W(t_k)) > threshold`` for the window
       ``W(t_k) = int_{t_k}^{t_k+T} phi phi^T`` of every sample-time start ``t_k`` in
       ``[t_0, t_N - T]``: evaluated exactly at evenly spread starts, and between two evaluated
       neighbours ``t_a < t_b`` bounded below by the overlap ``int_{t_b}^{t_a+T} phi phi^T``,
       which every window starting in ``[t_a, t_b]`` contains; where that bound does not clear
       the threshold the interval is split at an evaluated start, down to neighbouring samples.
    2. **The excitation is sustained.** With ``d = min(T, H/4)`` (``H`` the horizon), the
       smallest ``lambda_min`` of the windows of length ``d`` starting in the last ``d`` before
       the last start is at least :data:`DECAY_RATIO` times that of those starting in the first
       ``d``. Excitation that dies out (a constant command's transient, a decaying command) is
       not persistent, however long a window averages it.

    Parameters
    ----------
    t : array_like, shape (N,)
        Strictly increasing sample times.
    phi : array_like, shape (N, p) or (N,)
        Regressor samples ``phi(x(t))``.
    window : float, optional
        Window length ``T``. Default: chosen by :func:`scan_windows` (see its Notes), at most a
        quarter of the horizon.
    threshold : float, optional
        Required level. Default: ``max(1e-6 * max_k lambda_max(W(t_k)), 1e-12 * T)``, relative
        to the strongest excitation in the data (so it does not depend on the units of ``phi``),
        with an absolute floor that rejects an identically zero regressor.
    parameter_names : sequence of str, optional
        One name per column of ``phi``; default ``theta1, theta2, ...``.
    solver : str, optional
        cvxpy solver for the cross-check; default CLARABEL, then SCS.
    use_cvxpy : bool, default True
        Cross-check ``alpha`` with a semidefinite program. A disagreement beyond
        ``1e-6 * max_k lambda_max(W(t_k))`` makes the certificate not verified.
    start : float, default 0.0
        Ignore samples before this time (e.g. an initial transient).
    limits : Limits, optional
        Memory and dimension limits (:class:`~mrac_analysis.limits.Limits`; default the
        documented defaults).

    Returns
    -------
    ExcitationCertificate
        ``verified`` is True when the data are PE (both conditions) and the cross-check (if used)
        agrees.

    Raises
    ------
    ValueError
        On inconsistent shapes, non-finite values, too few samples after ``start``, or an invalid
        ``window``/``threshold``; a :class:`~mrac_analysis.exceptions.ScenarioError` (a
        ValueError) when the data exceed ``limits``.
    SolverError
        If ``use_cvxpy`` and the requested solver is not installed.
    """
    grid = time_grid(t)
    reg = _regressor(phi, grid.shape[0])
    if threshold is not None and not (math.isfinite(float(threshold)) and threshold >= 0):
        raise ValueError(f"threshold must be a finite number >= 0, got {threshold!r}")
    if not math.isfinite(float(start)):
        raise ValueError(f"start must be a finite time, got {start!r}")
    first = int(np.searchsorted(grid, float(start), side="left"))
    if grid.shape[0] - first < 2:
        raise ValueError(f"start = {start!r} leaves fewer than 2 samples (t ends at {grid[-1]:g})")
    grid, reg = grid[first:], reg[first:]
    check_excitation(grid.shape[0], reg.shape[1], limits or Limits(), cross_check=use_cvxpy)
    names = _parameter_names(parameter_names, reg.shape[1])
    if window is not None:
        length = _window_length(window, grid)
    sums = _GramSums(grid, reg)
    notes: list[str] = []

    if window is None:
        length = _auto_window(_scan(sums, None))
        notes.append(
            f"window T = {length:.6g} chosen automatically: shortest of {SCAN_POINTS} geometric "
            "lengths (10 samples to a quarter of the horizon) with alpha(T)/T >= 90 % of the best"
        )
    check = _check_every_start(sums, length, None if threshold is None else float(threshold))
    level = check.threshold
    starts = grid[check.evaluated]
    worst = int(np.argmin(check.low))
    alpha = float(check.low[worst])
    direction = check.vectors[worst]
    direction = direction * (1.0 if direction[np.argmax(np.abs(direction))] >= 0 else -1.0)
    strongest = float(np.max(check.high))
    if threshold is None:
        notes.append(
            f"threshold = max(1e-6 * max lambda_max(W) = {RELATIVE_THRESHOLD * strongest:.3g}, "
            f"1e-12 * T = {ABSOLUTE_THRESHOLD * length:.3g})"
        )
    total = check.last + 1
    every_window = alpha > level and check.unresolved == 0
    early, late, d = _decay(sums, length)
    ratio = late / early if early > 0 else math.inf
    sustained = ratio >= DECAY_RATIO
    pe = every_window and sustained
    # Both conditions' margins are in units of lambda_min: the excitation above the threshold,
    # and the last windows' level above DECAY_RATIO times the first ones'.
    decay_margin = late - DECAY_RATIO * early

    alpha_cvxpy: float | None = None
    agrees = True
    method = (
        "numpy eigh of trapezoid Gram matrices (cumulative sums) at evenly spread starts, "
        "overlap lower bounds between them"
    )
    if use_cvxpy:
        scale = strongest if strongest > 0 else 1.0
        alpha_cvxpy, name, cvx_notes = _cvxpy_alpha(
            sums, check.evaluated, length, check.low, scale, solver
        )
        notes += cvx_notes
        method += f"; cross-checked by cvxpy/{name}"
        if alpha_cvxpy is not None and abs(alpha_cvxpy - alpha) > CVXPY_AGREEMENT * scale:
            agrees = False
            notes.append(
                f"cvxpy alpha {alpha_cvxpy:.9g} disagrees with numpy alpha {alpha:.9g} by more "
                f"than {CVXPY_AGREEMENT:g} * max lambda_max(W) = {CVXPY_AGREEMENT * scale:.3g}"
            )

    # Rounding of the worst window (see gram_windows): N u times the smaller of the integrals of
    # trace(phi phi^T) = |phi|^2 from t_0 to its end and from its start to t_N.
    sq = np.sum(reg**2, axis=1)
    energy = np.concatenate(([0.0], np.cumsum(0.5 * np.diff(grid) * (sq[:-1] + sq[1:]))))
    end = starts[worst] + length
    before_end = float(np.interp(end, grid, energy))
    after_start = float(energy[-1] - np.interp(starts[worst], grid, energy))
    resolution = grid.shape[0] * float(np.finfo(np.float64).eps) * min(before_end, after_start)
    if abs(alpha) <= resolution:
        notes.append(
            f"alpha = {alpha:.3g} is within the rounding resolution {resolution:.2g} of the "
            "cumulative sums: the worst window carries no measurable excitation in that direction"
        )

    span = f"[{grid[0]:.4g}, {grid[check.last]:.4g}] s"
    late_span = f"[{grid[-1] - 2 * d:.4g}, {grid[-1] - d:.4g}] s"
    decay_text = (
        f"windows of {d:.4g} s starting in {late_span} carry lambda_min {late:.3g}, "
        f"{ratio:.2g} times the {early:.3g} of those starting in the first {d:.4g} s"
    )
    combo = _combination(direction, names)
    if pe:
        explanation = (
            f"every parameter direction is excited: lambda_min(W) > threshold {level:.3g} for "
            f"the window of T = {length:.4g} s of every one of the {total} sample starts in "
            f"{span} (lower bound {check.lower_bound:.3g}; weakest evaluated window "
            f"alpha = {alpha:.3g} over [{starts[worst]:.4g}, {end:.4g}] s, least excited "
            f"combination {combo}); the excitation is sustained: {decay_text}"
        )
    elif alpha > level and not sustained:
        explanation = (
            "not shown to be persistently exciting: the excitation decays over the horizon "
            f"({decay_text}, below {DECAY_RATIO:g}); excitation that dies out, such as a "
            "transient, is not persistent, and only the part of the parameter error seen by the "
            "regressor is forced to vanish (lesson section 6)"
        )
    elif alpha > level:
        explanation = (
            f"not shown to be persistently exciting: {check.unresolved} intervals between the "
            f"{starts.shape[0]} windows evaluated (the limit of {MAX_EVALUATIONS}) have an "
            f"overlap bound below the threshold {level:.3g}; give a longer window or fewer "
            "samples"
        )
    elif check.high[worst] <= level:
        # Every direction is unexcited (problem 5: phi(0) = 0), not one combination.
        explanation = (
            f"the regressor vanishes over [{starts[worst]:.4g}, {end:.4g}] s (lambda_max(W) "
            f"<= threshold {level:.3g}): no parameter combination can be identified there; "
            "only the part of the parameter error seen by the regressor is forced to vanish "
            "(lesson section 6, problem 5)"
        )
    else:
        explanation = (
            f"the data cannot identify {combo} (lambda_min = {alpha:.3g} over "
            f"[{starts[worst]:.4g}, {end:.4g}] s, threshold {level:.3g}): only the part of the "
            "parameter error seen by the regressor is forced to vanish (lesson section 6)"
        )

    if alpha <= level and not sustained:
        explanation += f"; the excitation also decays over the horizon ({decay_text})"

    resolved = check.unresolved == 0 and alpha > level
    return ExcitationCertificate(
        verified=bool(pe and agrees),
        checked=(
            f"lambda_min(int_t^(t+T) phi phi^T) > {level:.3g} for T = {length:.6g} and every one "
            f"of the {total} sample-time starts t in {span} ({starts.shape[0]} evaluated "
            "exactly, the others bounded below by the overlap of the neighbouring evaluated "
            f"windows), and sustained excitation (windows of {d:.4g} s starting last >= "
            f"{DECAY_RATIO:g} x those starting first): a finite check on the data over the "
            "recorded horizon, not a proof for all t"
        ),
        margin=min((check.lower_bound if resolved else alpha) - level, decay_margin),
        method=method,
        notes=tuple(notes),
        window=length,
        alpha=alpha,
        alpha_lower_bound=check.lower_bound,
        alpha_cvxpy=alpha_cvxpy,
        threshold=level,
        persistently_exciting=bool(pe),
        sustained=bool(sustained),
        decay_ratio=ratio,
        starts_total=total,
        starts_unresolved=check.unresolved,
        weakest_direction=direction,
        weakest_window_start=float(starts[worst]),
        window_starts=starts,
        levels=check.low,
        parameter_names=names,
        explanation=explanation,
    )
