"""Lyapunov decrease along a recorded run (lesson section 5 and 5.1).

For ``V = e^T P e + thetatilde^T Gamma^-1 thetatilde`` and the gradient law, ``Vdot = -e^T Q e``:
``V`` never increases and ``int_0^T e^T Q e dt = V(0) - V(T)`` (``<= V(0) - V(T)`` for laws that
dissipate more). This module checks both on sampled data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._typing import ArrayLike, Float1D, Float2D
from ._samples import finite_array, time_grid
from .base import Certificate
from .registry import CertificateKind, CertifyContext

__all__ = ["DecreaseCertificate", "decrease_certificate"]

RELATIVE_TOLERANCE = 1e-6
"""Default tolerance relative to ``max |V|`` (beside the quadrature-error estimate)."""

QUADRATURE_SAFETY = 2.0
"""Multiple of the trapezoid error estimate included in the default tolerance."""


def _trapezoid_error_estimate(t: Float1D, f: Float1D) -> float:
    """Estimate of the trapezoid-rule error for ``int f dt`` on a (non-uniform) grid.

    Sums ``h_i^3 / 12 * |f''|`` over the intervals, with ``f''`` from second divided differences
    at the nearest interior sample (the local error term of the trapezoid rule). Summing absolute
    values makes it an upper-side estimate. Zero for fewer than three samples.
    """
    if t.shape[0] < 3:
        return 0.0
    h = np.diff(t)
    slopes = np.diff(f) / h
    second = 2.0 * np.diff(slopes) / (h[:-1] + h[1:])
    per_interval = np.concatenate(([second[0]], second))
    return float(np.sum(h**3 / 12.0 * np.abs(per_interval)))


@dataclass(frozen=True, kw_only=True)
class DecreaseCertificate(Certificate):
    """``V`` non-increasing and ``int e^T Q e dt <= V(0) - V(T)`` along a run (section 5.1).

    ``margin`` is ``min(tolerance - max_increase, dissipation_gap + tolerance)``: positive exactly
    when the certificate holds.

    Attributes
    ----------
    max_increase : float
        Largest rise of ``V`` above its running minimum, ``max_k (V_k - min_{j<=k} V_j)`` (0 when
        ``V`` never rises). Unlike the largest single step, it also catches a slow creep spread
        over many samples.
    max_increase_time : float
        Sample time at which that rise peaks (``t[0]`` when there is none).
    dissipation : float
        ``int e^T Q e dt`` by the trapezoid rule.
    drop : float
        ``V(0) - V(T)``.
    dissipation_gap : float
        ``drop - dissipation``: ``>= 0`` up to integration error, about 0 for the ideal gradient
        law.
    tolerance : float
        Tolerance used for both comparisons.
    """

    max_increase: float
    max_increase_time: float
    dissipation: float
    drop: float
    dissipation_gap: float
    tolerance: float

    def __str__(self) -> str:
        extra = [
            f"  max increase: {self.max_increase:.6g} at t = {self.max_increase_time:.6g}",
            f"  drop V(0)-V(T): {self.drop:.6g}, int e^T Q e: {self.dissipation:.6g}, "
            f"gap: {self.dissipation_gap:.3g}",
            f"  tolerance: {self.tolerance:.3g}",
        ]
        return "\n".join([super().__str__(), *extra])


def dissipation_rate(e: Float2D, Q: Float2D) -> Float1D:
    """``e^T Q e`` at every sample (rows of ``e``): the rate ``V`` must fall at (section 5)."""
    return np.einsum("ki,ij,kj->k", e, Q, e)


def running_dissipation(t: Float1D, e: Float2D, Q: Float2D) -> Float1D:
    """``int_0^t e^T Q e dtau`` at every sample by the trapezoid rule (0 at the first sample):
    the bound ``V(0) - V(t)`` must stay above along the run (section 5.1)."""
    rate = dissipation_rate(e, Q)
    steps = 0.5 * np.diff(t) * (rate[1:] + rate[:-1])
    return np.concatenate(([0.0], np.cumsum(steps)))


def decrease_certificate(
    t: ArrayLike,
    V: ArrayLike,
    e: ArrayLike,
    Q: ArrayLike,
    *,
    tolerance: float | None = None,
) -> DecreaseCertificate:
    """Check the Lyapunov decrease of lesson section 5 on a sampled run.

    Verified when ``max_increase <= tolerance`` (``V`` non-increasing, ``Vdot <= 0``) and
    ``dissipation_gap >= -tolerance`` (``int_0^T e^T Q e dt <= V(0) - V(T)``, section 5.1).

    Parameters
    ----------
    t : array_like, shape (N,)
        Strictly increasing sample times.
    V : array_like, shape (N,)
        Lyapunov function ``e^T P e + thetatilde^T Gamma^-1 thetatilde`` at the samples.
    e : array_like, shape (N, n) or (N,)
        Tracking error ``x - xm`` at the samples.
    Q : array_like, shape (n, n)
        Symmetric positive semidefinite matrix of ``Am^T P + P Am = -Q``; a non-symmetric ``Q`` is
        replaced by its symmetric part (noted).
    tolerance : float, optional
        Default: ``1e-6 * max_k |V_k| + 2 * E`` with ``E`` the trapezoid error estimate of
        the trapezoid error estimate for ``int e^T Q e dt``: relative to the scale of ``V``
        (so independent of units) plus the quadrature error of the dissipation integral. It does
        not cover the integration error of the simulation that produced the samples; pass a
        larger tolerance for coarse runs.

    Returns
    -------
    DecreaseCertificate

    Raises
    ------
    ValueError
        If an array has the wrong shape or non-finite entries (the message names it), ``t`` is
        not increasing, ``Q`` is not positive semidefinite, or ``tolerance`` is negative.
    """
    grid = time_grid(t)
    n_samples = grid.shape[0]
    v = finite_array("V", V)
    if v.shape != (n_samples,):
        raise ValueError(f"V must have shape ({n_samples},) matching t, got shape {v.shape}")
    err = finite_array("e", e)
    if err.ndim == 1:
        err = err[:, None]
    if err.ndim != 2 or err.shape[0] != n_samples:
        raise ValueError(f"e must have shape ({n_samples}, n) matching t, got shape {err.shape}")
    n = err.shape[1]
    q = finite_array("Q", Q)
    if q.shape != (n, n):
        raise ValueError(f"Q must have shape ({n}, {n}) matching e, got shape {q.shape}")
    notes: list[str] = []
    q_sym: Float2D = 0.5 * (q + q.T)
    if not np.allclose(q, q.T, rtol=1e-12, atol=0.0):
        notes.append("Q is not symmetric: its symmetric part (Q + Q^T)/2 was used")
    q_eig = np.linalg.eigvalsh(q_sym)
    if q_eig[0] < -1e-12 * max(abs(float(q_eig[-1])), 1.0):
        raise ValueError(
            f"Q must be positive semidefinite (lesson section 5), got eigenvalues {q_eig.tolist()}"
        )

    rate = dissipation_rate(err, q_sym)
    dissipation = float(np.trapezoid(rate, grid))
    drop = float(v[0] - v[-1])
    gap = drop - dissipation
    rise = v - np.minimum.accumulate(v)
    peak = int(np.argmax(rise))
    max_increase = float(rise[peak])

    if tolerance is None:
        quad = _trapezoid_error_estimate(grid, rate)
        scale = float(np.max(np.abs(v)))
        tol = RELATIVE_TOLERANCE * scale + QUADRATURE_SAFETY * quad
        notes.append(
            f"tolerance = 1e-6 * max|V| ({RELATIVE_TOLERANCE * scale:.3g}) + 2 * trapezoid error "
            f"estimate ({QUADRATURE_SAFETY * quad:.3g})"
        )
    else:
        tol = float(tolerance)
        if not (math.isfinite(tol) and tol >= 0):
            raise ValueError(f"tolerance must be a finite number >= 0, got {tolerance!r}")

    rises = max_increase > tol
    leaks = gap < -tol
    if rises:
        notes.append(
            f"V rises by {max_increase:.3g} above its running minimum at t = {grid[peak]:.6g} "
            f"(tolerance {tol:.3g}): Vdot <= 0 fails"
        )
    if leaks:
        notes.append(
            f"V(0) - V(T) = {drop:.6g} is less than int e^T Q e dt = {dissipation:.6g} by "
            f"{-gap:.3g} (tolerance {tol:.3g})"
        )

    return DecreaseCertificate(
        verified=not (rises or leaks),
        checked=(
            "V(t) never rises above its running minimum by more than the tolerance (Vdot <= 0), "
            "and V(0) - V(T) >= int_0^T e^T Q e dt - tolerance (lesson sections 5, 5.1), on "
            f"{n_samples} samples over [{grid[0]:.6g}, {grid[-1]:.6g}]"
        ),
        margin=min(tol - max_increase, gap + tol),
        method="numpy: running minimum of V, trapezoid rule for int e^T Q e dt",
        notes=tuple(notes),
        max_increase=max_increase,
        max_increase_time=float(grid[peak]),
        dissipation=dissipation,
        drop=drop,
        dissipation_gap=gap,
        tolerance=tol,
    )


def _from_context(context: CertifyContext) -> DecreaseCertificate:
    run = context.run
    return decrease_certificate(run.t, run.V, run.e, context.design.Q)


DECREASE = CertificateKind("decrease", "lyapunov_decrease", _from_context)
"""The Lyapunov decrease along the nominal run as ``certify`` computes it."""
