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

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._typing import ArrayLike, Float1D
from ..limits import Limits, check_excitation
from ._samples import time_grid
from ._windows import (
    ABSOLUTE_THRESHOLD,
    AUTO_WINDOW_FRACTION,
    RELATIVE_THRESHOLD,
    _auto_window,
    _check_every_start,
    _decay,
)
from .base import Certificate
from .gram import (
    AUTO_WINDOW_HORIZON,
    CVXPY_ENTRIES,
    CVXPY_WINDOWS,
    MAX_WINDOWS,
    SCAN_POINTS,
    SCAN_STARTS,
    _GramSums,
    _regressor,
    _scan,
    _window_length,
    cvxpy_alpha,
    gram_windows,
    scan_windows,
)
from .registry import CertificateKind, CertifyContext

__all__ = [
    "ABSOLUTE_THRESHOLD",
    "AUTO_WINDOW_FRACTION",
    "AUTO_WINDOW_HORIZON",
    "CVXPY_AGREEMENT",
    "CVXPY_ENTRIES",
    "CVXPY_WINDOWS",
    "DECAY_RATIO",
    "MAX_EVALUATIONS",
    "MAX_WINDOWS",
    "SCAN_POINTS",
    "SCAN_STARTS",
    "ExcitationCertificate",
    "excitation_certificate",
    "gram_windows",
    "scan_windows",
]

MAX_EVALUATIONS = 20_000
"""Most windows evaluated exactly by one certificate; past it the verdict is "not shown"."""

CVXPY_AGREEMENT = 1e-6
"""Relative tolerance (of ``max lambda_max``) for cvxpy's alpha to agree with numpy's."""

DECAY_RATIO = 0.1
"""Sustained excitation: the windows starting in the last part of the horizon must carry at least
this fraction of the level of those starting in the first part (see :func:`excitation_certificate`).
The lesson's two-sine command keeps about 0.4 at the shortest windows; a constant command, whose
excitation is only the decaying transient, about 0.01 at 20 s."""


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
    check = _check_every_start(
        sums,
        length,
        None if threshold is None else float(threshold),
        max_evaluations=MAX_EVALUATIONS,
    )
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
        alpha_cvxpy, name, cvx_notes = cvxpy_alpha(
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


def _from_context(context: CertifyContext) -> ExcitationCertificate:
    run, design = context.run, context.design
    return excitation_certificate(
        run.t,
        run.phi,
        window=context.pe_window,
        parameter_names=design.plant.regressor_names,
        solver=context.solver,
        limits=design.simulation.limits,
    )


EXCITATION = CertificateKind("excitation", "pe", _from_context, counts=False)
"""Persistent excitation along the nominal run; counts in the verdict only with ``require_pe``."""
