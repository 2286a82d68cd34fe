"""Gram matrices of sliding windows of a recorded regressor, and the ``alpha(T)`` scan.

``W(t) = int_t^{t+T} phi phi^T dtau`` by the trapezoid rule over cumulative sums (evaluated in
batches of bounded memory); :func:`scan_windows` estimates ``alpha(T) = min_t lambda_min(W(t))``
over a grid of lengths, and :func:`cvxpy_alpha` is the solver's cross-check of ``alpha`` on the
least-excited windows. The certificate built on them is
:func:`~mrac_analysis.certificates.excitation.excitation_certificate`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .._typing import ArrayLike, Float1D, Float2D
from ..exceptions import SolverError
from ._samples import time_grid
from ._solvers import import_cvxpy, select_solver, solve

__all__ = [
    "AUTO_WINDOW_HORIZON",
    "CVXPY_ENTRIES",
    "CVXPY_WINDOWS",
    "MAX_WINDOWS",
    "SCAN_POINTS",
    "SCAN_STARTS",
    "cvxpy_alpha",
    "gram_windows",
    "scan_windows",
]

MAX_WINDOWS = 2000
"""Windows evaluated first, evenly spread over the starts (more where the bound needs them)."""

SCAN_STARTS = 500
"""Window starts per length when :func:`scan_windows` estimates ``alpha(T)`` to choose ``T``."""

CVXPY_WINDOWS = 32
"""Number of least-excited windows handed to cvxpy (fewer for many parameters, see
:data:`CVXPY_ENTRIES`)."""

CVXPY_ENTRIES = 8192
"""Most matrix entries (windows x p^2) of the cvxpy cross-check: its compile time grows fast
with the size (about 3 s for 32 windows of 20 x 20)."""

SCAN_POINTS = 24
"""Number of window lengths in the default geometric grid of :func:`scan_windows`."""

AUTO_WINDOW_HORIZON = 0.25
"""Longest automatic window, as a fraction of the horizon: four disjoint windows fit, so the
first and the last windows see different parts of the run."""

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


def cvxpy_alpha(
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
