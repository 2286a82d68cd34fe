"""Is the fixed RK4 step stable and accurate for the dynamics it integrates? (lesson section 8)

RK4 advances a linear mode ``y' = lambda y`` by ``R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24`` with
``z = lambda dt`` per step. Outside the stability region ``|R(z)| <= 1`` a decaying mode grows
instead: the run is numerical garbage, however finite. Inside it, the effective eigenvalue
differs from ``lambda``; this module measures by how much over the time the mode lasts.

Two sets of eigenvalues are checked:

* the reference model's ``Am``, which is also the ideal closed loop of ``x`` (the matching
  gains make ``A + b kx^T = Am``): exact data, checked when a :class:`~mrac_analysis.design.Design`
  is built, so every command and the API refuse a step outside the stability region before
  running (:func:`check_reference_step`);
* the adaptation loop, linearised: with ``w = thetatilde^T phi`` and ``g = phi^T Gamma phi`` the
  error and parameter loops couple as ``[e; w]' = [[Am, -b], [g (P b)^T, 0]] [e; w]`` (section 5:
  ``thetahat_dot = Gamma phi e^T P b`` and ``e_dot = Am e - b thetatilde^T phi``). Its
  eigenvalues grow like ``sqrt(g b^T P b)``, so with ``Gamma`` (1e6 at dt = 1 ms). ``g`` depends
  on the trajectory, so this is checked on the run, at the largest ``g`` the recorded regressor
  reaches (:func:`check_adaptation_step`).

With ``method = "sampled"`` the estimator is forward Euler at the sample period with the control
held: that is the discrete-time controller being modelled (section 8.1), whose instability at a
long sample period is real behaviour of that controller, not an integration error, so only the
reference model (integrated by RK4 at ``dt``) is checked.
"""

from __future__ import annotations

import functools
import math
import warnings
from dataclasses import dataclass

import numpy as np

from ._typing import Float1D, Float2D
from .exceptions import NumericalAccuracyWarning, ScenarioError

__all__ = [
    "ACCURACY_TOLERANCE",
    "AdaptationStep",
    "ModeCheck",
    "adaptation_loop_matrix",
    "adaptation_messages",
    "check_adaptation_step",
    "check_modes",
    "check_reference_step",
    "mode_error",
    "rk4_growth",
    "stability_limit",
]

ACCURACY_TOLERANCE = 1e-2
"""Largest accepted relative error of a mode over the time it lasts (see :func:`mode_error`).

One per cent of the mode's own size: below it the error is below what a figure of the run
shows and far below the tracking errors the lesson discusses; above it the mode's transient
(or, for the lightly damped adaptation loop, its phase over the run) is visibly wrong. The
lesson's modes are at 1e-13 and below; ``Gamma = 1e6`` at dt = 1 ms reaches about 0.1."""

_SCAN = np.linspace(0.0, 4.0, 401)[1:]
"""Ray lengths scanned for the first exit from the stability region (it lies within 2.85)."""


def rk4_growth(z: complex | np.ndarray) -> complex | np.ndarray:
    """RK4's stability function ``R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24``."""
    return 1.0 + z * (1.0 + z * (0.5 + z * (1.0 / 6.0 + z / 24.0)))


@functools.lru_cache(maxsize=1024)
def stability_limit(direction: complex) -> float:
    """Largest ``s`` with ``|R(s d)| <= 1`` for all ``0 <= s' <= s``, ``d = lambda / |lambda|``.

    The boundary of RK4's stability region along the ray of ``direction``, found as the first
    crossing of a fine scan, refined by bisection on ``|R(s d)| = 1`` to rounding: 2.785293563 on
    the negative real axis, ``2 sqrt 2`` on the imaginary axis. Zero for a direction in the open
    right half-plane (where ``|R| > 1`` at once).
    """
    d = complex(direction) / abs(complex(direction))
    outside = np.nonzero(np.abs(rk4_growth(_SCAN * d)) > 1.0)[0]
    if outside.size == 0:  # pragma: no cover - the region is bounded within |z| < 2.9
        return float(_SCAN[-1])
    k = int(outside[0])
    lo, hi = (float(_SCAN[k - 1]) if k else 0.0), float(_SCAN[k])
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        if abs(complex(rk4_growth(mid * d))) > 1.0:
            hi = mid
        else:
            lo = mid
    return lo


def mode_error(z: complex, n_steps: int) -> float:
    """Relative error of a mode ``exp(lambda t)`` integrated by RK4 over the time it lasts.

    ``|R(z) exp(-z) - 1|`` is the relative error one step adds to the mode; it accumulates over
    the steps during which the mode is still present: ``1 / |Re z|`` steps (one time constant)
    for a decaying mode, the whole run for an undamped one. For small ``z`` this is about
    ``|z|^5 / 120`` per step (RK4 is fourth order).
    """
    if z == 0:
        return 0.0
    per_step = abs(complex(rk4_growth(z)) * np.exp(-z) - 1.0)
    lasting = float(n_steps) if z.real == 0 else min(float(n_steps), 1.0 / abs(z.real))
    return float(per_step * max(lasting, 1.0))


@dataclass(frozen=True)
class ModeCheck:
    """RK4 at ``dt`` against one eigenvalue.

    Attributes
    ----------
    eigenvalue : complex
    z : complex
        ``eigenvalue * dt``.
    stable : bool
        ``|R(z)| <= 1`` (always True for a mode that grows in continuous time, ``Re z >= 0``,
        where the question is accuracy, not stability).
    largest_stable_dt : float
        ``stability_limit(eigenvalue) / |eigenvalue|`` (inf for ``Re eigenvalue >= 0``).
    error : float
        :func:`mode_error` of the mode over the run.
    accurate_dt : float
        A step with ``error`` about :data:`ACCURACY_TOLERANCE` (``dt`` itself when accurate).
    """

    eigenvalue: complex
    z: complex
    stable: bool
    largest_stable_dt: float
    error: float
    accurate_dt: float


def _accurate_dt(eigenvalue: complex, dt: float, t_final: float) -> float:
    """Bisection on the step for ``mode_error = ACCURACY_TOLERANCE`` (the error grows with dt)."""
    lo, hi = 0.0, dt
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if mode_error(eigenvalue * mid, max(1, round(t_final / mid))) > ACCURACY_TOLERANCE:
            hi = mid
        else:
            lo = mid
    return lo


def check_modes(eigenvalues: np.ndarray, dt: float, t_final: float) -> list[ModeCheck]:
    """RK4 at ``dt`` over ``t_final`` against each eigenvalue (one per conjugate pair)."""
    n_steps = max(1, round(t_final / dt))
    checks = []
    with np.errstate(all="ignore"):  # |R(z)| overflows to inf for huge |z|: outside, as it should
        for lam in np.asarray(eigenvalues, dtype=complex):
            checks.append(_check_mode(lam, eigenvalues, dt, t_final, n_steps))
    return [check for check in checks if check is not None]


def _check_mode(
    lam: complex, eigenvalues: np.ndarray, dt: float, t_final: float, n_steps: int
) -> ModeCheck | None:
    if lam.imag < 0 and np.any(np.asarray(eigenvalues) == np.conj(lam)):
        return None  # its conjugate is checked
    z = complex(lam * dt)
    if lam.real < 0:
        limit = stability_limit(lam) / abs(lam)
        stable = abs(complex(rk4_growth(z))) <= 1.0
    else:
        limit, stable = math.inf, True
    error = mode_error(z, n_steps)
    if not math.isfinite(error):
        error = math.inf
    accurate = dt if error <= ACCURACY_TOLERANCE else _accurate_dt(lam, dt, t_final)
    return ModeCheck(complex(lam), z, bool(stable), float(limit), error, accurate)


def _number(value: complex) -> str:
    value = complex(value)
    if value.imag == 0:
        return f"{value.real:.6g}"
    return f"{value.real:.6g}{value.imag:+.6g}j"


def _mode(check: ModeCheck, what: str) -> tuple[str, str]:
    """``("<what> eigenvalue <lambda>", "<lambda dt>")`` as the messages write them."""
    return f"{what} eigenvalue {_number(check.eigenvalue)}", _number(check.z)


def _refusal(check: ModeCheck, dt: float, what: str) -> str:
    mode, z = _mode(check, what)
    return (
        f"simulation.dt: dt = {dt:g} puts {mode} at lambda*dt = {z}, outside RK4's stability "
        f"region (|R(lambda dt)| = {abs(complex(rk4_growth(check.z))):.4g} > 1), where RK4 "
        "makes a decaying mode grow. The largest stable dt for this eigenvalue is "
        f"{check.largest_stable_dt:.6g} (|lambda dt| <= "
        f"{check.largest_stable_dt * abs(check.eigenvalue):.10g} along its direction); use a "
        "smaller simulation.dt"
    )


def _inaccuracy(check: ModeCheck, dt: float, what: str) -> str:
    mode, z = _mode(check, what)
    return (
        f"simulation.dt: dt = {dt:g} integrates {mode} (lambda*dt = {z}) inaccurately: RK4's "
        f"relative error of that mode over its lifetime is about {check.error:.2g} (accepted: "
        f"{ACCURACY_TOLERANCE:g}); dt <= {check.accurate_dt:.3g} keeps it below"
    )


def check_reference_step(Am: Float2D, dt: float, t_final: float) -> None:
    """Refuse (:class:`ScenarioError`, naming ``simulation.dt``) a step outside RK4's stability
    region for an eigenvalue of ``Am``; warn (:class:`NumericalAccuracyWarning`) when inaccurate.

    ``Am`` is both the reference model and the ideal closed loop of the plant state.
    """
    eigenvalues = np.linalg.eigvals(np.asarray(Am, dtype=float))
    checks = check_modes(eigenvalues, dt, t_final)
    for check in checks:
        if not check.stable:
            raise ScenarioError(
                _refusal(check, dt, "the reference model's (the ideal closed loop's)")
            )
    worst = max(checks, key=lambda c: c.error)
    if worst.error > ACCURACY_TOLERANCE:
        warnings.warn(
            _inaccuracy(worst, dt, "the reference model's"), NumericalAccuracyWarning, stacklevel=3
        )


def adaptation_loop_matrix(Am: Float2D, b: Float1D, Pb: Float1D, g: float) -> Float2D:
    """``[[Am, -b], [g (P b)^T, 0]]``: the error and adaptation loops linearised at
    ``g = phi^T Gamma phi`` (module docstring); with several inputs ``b`` and ``P b`` are
    ``n x m`` (one adaptation loop per input)."""
    n = Am.shape[0]
    B = np.asarray(b, dtype=float).reshape(n, -1)
    m = B.shape[1]
    J = np.zeros((n + m, n + m))
    J[:n, :n] = Am
    J[:n, n:] = -B
    J[n:, :n] = g * np.asarray(Pb, dtype=float).reshape(n, m).T
    return J


@dataclass(frozen=True)
class AdaptationStep:
    """Outcome of :func:`check_adaptation_step`: the worst mode and where ``g`` peaked."""

    check: ModeCheck
    g: float
    time: float


def check_adaptation_step(
    Am: Float2D,
    b: Float1D,
    Pb: Float1D,
    gamma: Float2D,
    t: Float1D,
    phi: Float2D,
    dt: float,
    t_final: float,
) -> AdaptationStep | None:
    """RK4 at ``dt`` against the adaptation loop at the largest ``g = phi^T Gamma phi`` of a run.

    Returns the worst mode (None when the regressor is zero throughout); the caller decides what
    an unstable or inaccurate one means for its result.
    """
    with np.errstate(all="ignore"):  # a run near overflow: g = inf is past any step limit
        if phi.size == 0:
            return None
        g = ((phi @ gamma) * phi) @ np.ones(phi.shape[1])
        k = int(np.argmax(g))  # the first NaN if there is one
        g_max = float(g[k])
        if not math.isfinite(g_max):
            g_max = float(np.finfo(float).max)
        if g_max <= 0:
            return None
        J = adaptation_loop_matrix(np.asarray(Am, dtype=float), b, Pb, g_max)
        checks = check_modes(np.linalg.eigvals(J), dt, t_final)
    unstable = [c for c in checks if not c.stable]
    worst = unstable[0] if unstable else max(checks, key=lambda c: c.error)
    return AdaptationStep(check=worst, g=g_max, time=float(t[k]))


def adaptation_messages(step: AdaptationStep, dt: float) -> tuple[str | None, str | None]:
    """``(refusal, warning)`` texts for an adaptation-loop check (None where it passes)."""
    what = (
        f"the adaptation loop's (linearised at g = phi^T Gamma phi = {step.g:.3g}, its largest, "
        f"at t = {step.time:.6g} s)"
    )
    if not step.check.stable:
        return _refusal(step.check, dt, what) + " or a smaller adaptation gain", None
    if step.check.error > ACCURACY_TOLERANCE:
        return None, _inaccuracy(step.check, dt, what) + " (or lower the adaptation gain)"
    return None, None
