"""LMI certificate that the reference model is Hurwitz, with its guaranteed decay rate.

Lesson section 5 needs ``Am`` Hurwitz so that ``Am^T P + P Am = -Q`` has a solution ``P > 0``.
Here the existence of such a ``P`` is shown by a semidefinite program (cvxpy, Clarabel by default)
and the returned ``P`` is then re-checked independently with numpy, so the verdict never rests on
the solver's own tolerance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._typing import ArrayLike, Float1D, Float2D
from ..exceptions import SolverError
from ._solvers import import_cvxpy, select_solver, solve
from .base import Certificate
from .registry import CertificateKind, CertifyContext

__all__ = ["DECAY_GAPS", "LMICertificate", "check_lmi", "lmi_certificate", "lmi_resolution"]

RESOLUTION_FACTOR = 100.0
"""Multiple of ``n * machine-eps * ||.||`` below which an eigenvalue margin is not trusted."""

DEFECTIVE_CONDITION = 1e8
"""Eigenvector condition number above which ``Am`` is reported as (nearly) defective."""


def _square(name: str, value: ArrayLike) -> Float2D:
    arr = np.asarray(value)
    if np.iscomplexobj(arr):
        raise ValueError(f"{name} must be a real matrix, got dtype {arr.dtype}")
    arr = arr.astype(np.float64)
    if arr.ndim != 2 or arr.shape[0] != arr.shape[1] or arr.shape[0] == 0:
        raise ValueError(f"{name} must be a non-empty square 2-D matrix, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} has non-finite entries (NaN or inf): {arr.tolist()}")
    return arr


def _positive(name: str, value: float) -> float:
    out = float(value)
    if not (math.isfinite(out) and out > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return out


def _symmetric_part(m: Float2D) -> Float2D:
    return 0.5 * (m + m.T)


def check_lmi(
    Am: ArrayLike, P: ArrayLike, *, eps: float = 0.0, alpha: float = 0.0
) -> tuple[float, float]:
    """Independent numpy re-check of a Lyapunov LMI (lesson section 5).

    Both matrices are symmetrised before ``numpy.linalg.eigvalsh`` is applied, so only the
    symmetric part of ``P`` counts (which is all a quadratic form ``e^T P e`` sees).

    Parameters
    ----------
    Am : array_like, shape (n, n)
        Reference-model matrix.
    P : array_like, shape (n, n)
        Candidate Lyapunov matrix.
    eps : float, default 0.0
        Required margin subtracted from both results.
    alpha : float, default 0.0
        Decay rate: the second margin is for ``Am^T P + P Am + 2 alpha P``.

    Returns
    -------
    p_margin : float
        ``lambda_min(sym(P)) - eps``; positive means ``P >= eps I`` holds with room.
    lmi_margin : float
        ``-lambda_max(sym(Am^T P + P Am + 2 alpha P)) - eps``; positive means
        ``Am^T P + P Am + 2 alpha P <= -eps I`` holds with room.

    Notes
    -----
    Both margins must exceed the rounding resolution of :func:`lmi_resolution` before they prove
    anything.
    """
    am = _square("Am", Am)
    p = _square("P", P)
    if p.shape != am.shape:
        raise ValueError(f"P must have the shape of Am {am.shape}, got shape {p.shape}")
    ps = _symmetric_part(p)
    lmi = _symmetric_part(am.T @ ps + ps @ am + 2.0 * float(alpha) * ps)
    return (
        float(np.linalg.eigvalsh(ps)[0]) - float(eps),
        float(-np.linalg.eigvalsh(lmi)[-1]) - float(eps),
    )


def lmi_resolution(Am: ArrayLike, P: ArrayLike, *, alpha: float = 0.0) -> tuple[float, float]:
    """Rounding resolution of the two margins of :func:`check_lmi`.

    Forming ``Am^T P + P Am + 2 alpha P`` and taking its eigenvalues in floating point is exact
    up to about ``n * u * (||Am|| + |alpha|) * ||P||`` (``u`` the machine epsilon, 2-norms);
    a margin smaller than :data:`RESOLUTION_FACTOR` times that is indistinguishable from zero.

    Returns
    -------
    p_resolution : float
        ``100 n u ||P||``.
    lmi_resolution : float
        ``100 n u (||Am|| + |alpha|) ||P||``.
    """
    am = _square("Am", Am)
    p = _square("P", P)
    n = am.shape[0]
    unit = RESOLUTION_FACTOR * n * float(np.finfo(np.float64).eps) * float(np.linalg.norm(p, 2))
    return unit, unit * (float(np.linalg.norm(am, 2)) + abs(float(alpha)))


@dataclass(frozen=True, kw_only=True)
class LMICertificate(Certificate):
    """Certificate that ``Am`` is Hurwitz: some ``P = P^T`` has ``P >= eps I`` and
    ``Am^T P + P Am <= -eps I`` (lesson section 5).

    ``margin`` is ``min(lambda_min(P) - eps, -lambda_max(Am^T P + P Am) - eps)`` computed in numpy
    for the solver's ``P``; when no ``P`` reaches ``eps`` it is the solver's ``t* - eps``
    (negative), and NaN when the solver failed.

    Attributes
    ----------
    status : str
        The solver's status string for the margin problem (``"optimal"``,
        ``"optimal_inaccurate"``, ``"solver_error"``, ...). The margin problem is always feasible,
        so an unstable ``Am`` shows as ``"optimal"`` with ``feasible`` False.
    solver : str
        cvxpy name of the solver used (``"CLARABEL"``).
    feasible : bool
        The solver returned a solution (``"optimal"`` or ``"optimal_inaccurate"``) whose margin
        ``t*`` reaches ``eps``: the solver says the LMI is feasible. Only ``verified`` is a
        certificate.
    P : ndarray or None
        Solver's ``P`` (symmetrised), normalised by ``P <= I``; None if infeasible or failed.
    decay_rate : float or None
        Largest ``alpha`` for which ``Am^T P + P Am + 2 alpha P <= 0`` with ``P > 0`` was verified
        in numpy (so ``||e(t)|| <= c exp(-alpha t) ||e(0)||`` for ``edot = Am e``); None if not
        computed.
    spectral_abscissa : float
        ``max Re eig(Am)`` from numpy; ``-spectral_abscissa`` is the supremum of the decay rate.
    eig_P, eig_lmi : ndarray or None
        Eigenvalues of ``P`` and of ``Am^T P + P Am`` (ascending).
    eps : float
        Required margin.
    condition_number : float
        2-norm condition number of the eigenvector matrix of ``Am`` (Bauer-Fike constant; ``inf``
        for a defective ``Am``). Large values mean the eigenvalues, and the decay-rate supremum,
        are sensitive to rounding.
    """

    status: str
    solver: str
    feasible: bool
    P: Float2D | None
    decay_rate: float | None
    spectral_abscissa: float
    eig_P: Float1D | None
    eig_lmi: Float1D | None
    eps: float
    condition_number: float

    def decay_rate_text(self) -> str:
        """The verified decay rate to 8 significant digits, as the report prints it
        (``1.4999999``: the supremum ``1.5`` itself is only marginally feasible)."""
        return "not computed" if self.decay_rate is None else f"{self.decay_rate:.8g}"

    def __str__(self) -> str:
        extra = [
            f"  status:  {self.status} ({self.solver})",
            f"  max Re eig(Am): {self.spectral_abscissa:.6g}",
            f"  decay rate: {self.decay_rate_text()}",
            f"  cond(eigenvectors of Am): {self.condition_number:.3g}",
        ]
        return "\n".join([super().__str__(), *extra])


def _eigen_condition(am: Float2D) -> tuple[float, float]:
    eigvals, eigvecs = np.linalg.eig(am)
    with np.errstate(all="ignore"):
        cond = float(np.linalg.cond(eigvecs))
    if not math.isfinite(cond):
        cond = math.inf
    return float(np.max(eigvals.real)), cond


def _margin_problem(cp: Any, am: Float2D) -> tuple[Any, Any, Any, Any]:
    """``max t`` s.t. ``t I <= P <= I`` and ``Am^T P + P Am + 2 alpha P <= -t I``.

    ``alpha`` is a parameter so that the decay rate re-solves one compiled problem. The bound
    ``P <= I`` makes the homogeneous LMI bounded; maximising ``t`` leaves room for the numpy
    re-check instead of a ``P`` whose eigenvalues sit exactly on the bound. The problem is always
    strictly feasible (``P = I/2`` with ``t`` very negative) and ``t* >= 0`` (``P = 0``), so the
    solver never has to detect infeasibility, which Clarabel does unreliably on these LMIs: an
    unstable ``Am`` simply gives ``t* = 0``.
    """
    n = am.shape[0]
    eye = np.eye(n)
    p = cp.Variable((n, n), symmetric=True)
    t = cp.Variable()
    alpha = cp.Parameter(nonneg=True)
    lmi = am.T @ p + p @ am + 2 * alpha * p
    constraints = [p >> t * eye, p << eye, lmi << -t * eye]
    return cp.Problem(cp.Maximize(t), constraints), p, t, alpha


def _verified_at(am: Float2D, p_value: Any, alpha: float, eps: float) -> tuple[bool, float]:
    """Numpy re-check of a returned ``P``: both margins above :func:`lmi_resolution`."""
    if p_value is None or not np.all(np.isfinite(p_value)):
        return False, math.nan
    p_margin, lmi_margin = check_lmi(am, p_value, eps=eps, alpha=alpha)
    p_res, lmi_res = lmi_resolution(am, p_value, alpha=alpha)
    return bool(p_margin > p_res and lmi_margin > lmi_res), min(p_margin, lmi_margin)


DECAY_GAPS: tuple[float, ...] = (5e-8, 5e-7, 5e-6, 5e-5, 5e-4, 5e-3, 5e-2, 0.5)
"""Relative distances below the supremum ``-max Re eig(Am)`` at which the decay rate is tried,
nearest first. 5e-8 is about where the lesson's margin falls under the solver's accuracy, and it
keeps the rate's 8-digit text below the supremum's (``1.4999999`` for the lesson, not ``1.5``)."""


def _decay_rate(
    problem: Any,
    p: Any,
    alpha: Any,
    am: Float2D,
    solver: str,
    spectral_abscissa: float,
    bisection_tol: float,
) -> tuple[float, list[str]]:
    """The largest verified ``alpha`` (lesson section 5, ``V`` decays like ``exp(-2 alpha t)``).

    Some ``P > 0`` has ``Am^T P + P Am + 2 alpha P < 0`` exactly when ``Am + alpha I`` is
    Hurwitz, so the supremum is ``-max Re eig(Am)``, known from the eigenvalues and not attained.
    The candidates are :data:`DECAY_GAPS` below it, nearest first; the first whose solver ``P``
    passes the numpy re-check is the rate, refined by bisection towards the candidate before it
    until the bracket is ``bisection_tol`` (relative) wide. A normal ``Am`` verifies at the first
    candidate: one SDP solve. Every candidate's ``P`` is re-checked in numpy, so the rate is
    exactly as certified as a bisection's.
    """
    solves = 0

    def feasible(a: float) -> bool:
        nonlocal solves
        alpha.value = a
        solves += 1
        try:
            status = solve(problem, solver)
        except SolverError:
            return False
        return status == "optimal" and _verified_at(am, p.value, a, 0.0)[0]

    supremum = max(-spectral_abscissa, 0.0)
    lo, hi = 0.0, supremum
    for gap in DECAY_GAPS:
        candidate = supremum * (1.0 - gap)
        if candidate <= 0.0:
            break
        if feasible(candidate):
            lo = candidate
            break
        hi = candidate
    while hi - lo > bisection_tol * supremum:
        mid = 0.5 * (lo + hi)
        if feasible(mid):
            lo = mid
        else:
            hi = mid
    notes = [
        f"decay rate {lo:.9g} = largest alpha verified in numpy after {solves} SDP "
        f"solve{'' if solves == 1 else 's'}, "
        f"tried just below its supremum -max Re eig(Am) = {supremum:.9g} (the rate of "
        f"Am + alpha I Hurwitz; bracket {bisection_tol:g} relative), where the LMI is only "
        "marginally feasible"
    ]
    return lo, notes


def lmi_certificate(
    Am: ArrayLike,
    *,
    eps: float = 1e-6,
    solver: str | None = None,
    decay_rate: bool = True,
    bisection_tol: float = 1e-6,
) -> LMICertificate:
    """Certify that ``Am`` is Hurwitz by a Lyapunov LMI (lesson section 5).

    Solves ``max t`` subject to ``t I <= P <= I`` and ``Am^T P + P Am <= -t I`` over symmetric
    ``P``; the LMI ``P >= eps I``, ``Am^T P + P Am <= -eps I`` is feasible when ``t* >= eps``. The
    normalisation ``P <= I`` makes the problem bounded, and maximising the margin ``t`` rather than
    asking only for feasibility leaves room for the independent numpy re-check
    (:func:`check_lmi`). ``verified`` is True only when the status is ``"optimal"`` and
    both numpy margins ``lambda_min(P) - eps`` and ``-lambda_max(Am^T P + P Am) - eps`` exceed the
    rounding resolution ``100 n u ||P|| (||Am|| + ...)`` of :func:`lmi_resolution`.

    Parameters
    ----------
    Am : array_like, shape (n, n)
        Reference-model matrix.
    eps : float, default 1e-6
        Required margin, absolute, with ``P`` normalised by ``P <= I``. A stable ``Am`` whose
        slowest mode is slower than about ``eps / 2`` (e.g. an eigenvalue at ``-1e-9``) is not
        certified: its stability is below what the solver (accuracy about 1e-8) can resolve.
        Rescale time for very slow or very fast models.
    solver : str or None, default None
        cvxpy solver name; None picks CLARABEL, then SCS.
    decay_rate : bool, default True
        Also compute the decay rate (only when the stability certificate is verified): tried just
        below its supremum ``-max Re eig(Am)`` (see :data:`DECAY_GAPS`), one SDP solve for a
        normal ``Am``.
    bisection_tol : float, default 1e-6
        Relative width (of the supremum) at which the decay-rate bracket stops narrowing when
        the nearest candidate does not verify.

    Returns
    -------
    LMICertificate
        Infeasible, inaccurate and failed solves are reported in it (``verified`` False, ``notes``
        saying why); they do not raise.

    Raises
    ------
    SolverError
        If the requested solver (or any SDP solver when ``solver`` is None) is not installed.
    ValueError
        If ``Am`` is not a finite real square matrix, or ``eps``/``bisection_tol`` is not > 0.
    """
    am = _square("Am", Am)
    eps = _positive("eps", eps)
    bisection_tol = _positive("bisection_tol", bisection_tol)
    name = select_solver(solver)
    cp = import_cvxpy()
    n = am.shape[0]
    spectral_abscissa, condition_number = _eigen_condition(am)
    notes: list[str] = [
        "condition_number is cond_2 of the eigenvector matrix of Am (Bauer-Fike constant)"
    ]
    if condition_number > DEFECTIVE_CONDITION:
        notes.append(
            f"Am is (nearly) defective, cond = {condition_number:.3g}: its eigenvalues are "
            "sensitive to rounding and the decay-rate supremum is approached only with "
            "ill-conditioned P"
        )

    problem, p, t, alpha = _margin_problem(cp, am)
    alpha.value = 0.0
    try:
        status = solve(problem, name)
    except SolverError as e:
        status = "solver_error"
        notes.append(str(e))

    solved = status in ("optimal", "optimal_inaccurate") and p.value is not None
    best = float(t.value) if solved and t.value is not None else math.nan
    feasible = bool(best >= eps)
    p_value: Float2D | None = None
    eig_p: Float1D | None = None
    eig_lmi: Float1D | None = None
    verified = False
    margin = best - eps
    if feasible:
        p_value = _symmetric_part(np.array(p.value, dtype=np.float64))
        eig_p = np.asarray(np.linalg.eigvalsh(p_value), dtype=np.float64)
        lmi = _symmetric_part(am.T @ p_value + p_value @ am)
        eig_lmi = np.asarray(np.linalg.eigvalsh(lmi), dtype=np.float64)
        checked_ok, margin = _verified_at(am, p_value, 0.0, eps)
        verified = status == "optimal" and checked_ok
        if status == "optimal_inaccurate":
            notes.append("solver status optimal_inaccurate: its P is a solution, not a certificate")
        elif not checked_ok:
            p_res, lmi_res = lmi_resolution(am, p_value)
            notes.append(
                f"numpy re-check failed: margins {margin:.3g} not above eps-adjusted "
                f"resolution ({p_res:.3g}, {lmi_res:.3g}); the stability margin of Am is "
                "below what can be resolved"
            )
    elif solved:
        notes.append(
            f"solver status {status} with largest margin t* = {best:.3g} < eps = {eps:g}: no P "
            "with P >= eps I and Am^T P + P Am <= -eps I (P <= I), i.e. Am is unstable, "
            f"marginally stable or too slowly stable to certify (max Re eig(Am) = "
            f"{spectral_abscissa:.6g})"
        )
    elif status != "solver_error":
        notes.append(f"solver status {status}: no solution returned")

    rate: float | None = None
    if verified and decay_rate:
        rate, rate_notes = _decay_rate(
            problem, p, alpha, am, name, spectral_abscissa, bisection_tol
        )
        notes += rate_notes

    return LMICertificate(
        verified=verified,
        checked=(
            f"exists P = P^T with P >= eps I and Am^T P + P Am <= -eps I (eps = {eps:g}, "
            f"n = {n}, normalised P <= I), so Am is Hurwitz; solver's P re-checked with numpy "
            "eigvalsh"
        ),
        margin=margin,
        method=f"cvxpy/{name} (max margin t), numpy eigvalsh re-check",
        notes=tuple(notes),
        status=status,
        solver=name,
        feasible=feasible,
        P=p_value,
        decay_rate=rate,
        spectral_abscissa=spectral_abscissa,
        eig_P=eig_p,
        eig_lmi=eig_lmi,
        eps=eps,
        condition_number=condition_number,
    )


def _from_context(context: CertifyContext) -> LMICertificate:
    return lmi_certificate(context.design.reference.Am, solver=context.solver)


LMI = CertificateKind("lmi", "lmi", _from_context)
"""The stability LMI of ``Am`` as ``certify`` computes it."""
