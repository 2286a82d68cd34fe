"""The Lyapunov matrix ``P`` of ``Am^T P + P Am = -Q`` (lesson section 5, problem 4), verified.

``P`` is the one the simulation uses, :func:`mrac_analysis.lyapunov_equation.lyapunov_matrix`
(scipy's Bartels-Stewart solver), and is checked here by its residual, symmetry and eigenvalues,
and against two other solves of the same equation: python-control's ``control.lyap(Am.T, Q)``
(the design card's ``lyap``; SLICOT's SB03MD when slycot is installed, else the same scipy
routine that produced ``P``, so without slycot it checks the call, not the algorithm) and an
independent algorithm, the ``n (n + 1) / 2`` linear equations of the upper triangle by LU in
numpy (:func:`vectorised_lyapunov`), which can disagree whatever is installed. When ``Am`` and
``Q`` are rational the exact rational ``P`` is also solved in exact arithmetic and checked to
satisfy the equation exactly.
"""

from __future__ import annotations

import math
import threading
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from fractions import Fraction
from typing import TYPE_CHECKING, Any

import numpy as np
import sympy

from .._typing import ArrayLike, Float1D, Float2D
from ..control_process import control_lyap_here
from ..exceptions import CertificateError
from ..lyapunov_equation import lyapunov_matrix_and_asymmetry
from ..validation import as_positive_definite
from .base import Certificate
from .registry import CertificateKind, CertifyContext

if TYPE_CHECKING:
    from ..design import Design

__all__ = [
    "LyapunovCertificate",
    "design_lyapunov",
    "exact_lyapunov",
    "lyapunov_certificate",
    "vectorised_lyapunov",
]

# Above this order the exact solve (n(n+1)/2 rational unknowns) is skipped.
EXACT_MAX_ORDER = 8
# Rationals with denominators up to this are treated as exact decimal data (0.1 -> 1/10).
_MAX_DENOMINATOR = 10**6
_BY_DESIGN: weakref.WeakKeyDictionary[Design, LyapunovCertificate] = weakref.WeakKeyDictionary()
_LOCK = threading.Lock()


@dataclass(frozen=True, kw_only=True)
class LyapunovCertificate(Certificate):
    """``P = P^T > 0`` solving ``Am^T P + P Am = -Q``.

    ``margin`` is the smallest eigenvalue of ``P`` minus an a-posteriori bound on the error of
    ``P`` (``||R||_2 ||P||_2 / lambda_min(Q)`` with ``R`` the residual and the rounding of
    computing it); the residual is relative: ``||Am^T P + P Am + Q||_F / ||Q||_F``.
    """

    P: Float2D
    P_exact: tuple[tuple[Fraction, ...], ...] | None
    eigenvalues: Float1D
    residual: float
    asymmetry: float
    exact_verified: bool | None
    condition_number: float

    @property
    def title(self) -> str:
        return "Lyapunov certificate"

    def details(self) -> dict[str, Any]:
        return {
            "P": self.P,
            "P_exact": None
            if self.P_exact is None
            else [[str(v) for v in row] for row in self.P_exact],
            "eigenvalues": self.eigenvalues,
            "residual": self.residual,
            "asymmetry": self.asymmetry,
            "exact_verified": self.exact_verified,
            "condition_number": self.condition_number,
        }

    def __str__(self) -> str:
        prefix = "  P =       "
        lines = [super().__str__(), prefix + np.array2string(self.P, precision=10, prefix=prefix)]
        if self.P_exact is not None:
            exact = ", ".join("[" + ", ".join(str(v) for v in row) + "]" for row in self.P_exact)
            lines.append(
                f"  P exact = [{exact}] (exact check: "
                f"{'holds' if self.exact_verified else 'FAILS'})"
            )
        lines.append(f"  eig(P) =  {np.array2string(self.eigenvalues, precision=6)}")
        lines.append(
            f"  residual {self.residual:.3e} (relative), cond(P) {self.condition_number:.3g}"
        )
        return "\n".join(lines)


def _rational(value: float) -> Fraction | None:
    f = Fraction(value).limit_denominator(_MAX_DENOMINATOR)
    return f if abs(float(f) - value) <= 1e-15 * max(1.0, abs(value)) else None


def exact_lyapunov(Am: ArrayLike, Q: ArrayLike) -> tuple[tuple[Fraction, ...], ...] | None:
    """Solve ``Am^T P + P Am = -Q`` exactly when all entries are rational.

    Returns ``None`` when an entry is not a (small-denominator) rational or ``n`` exceeds
    :data:`EXACT_MAX_ORDER`.
    """
    A = np.asarray(Am, dtype=float)
    Qm = np.asarray(Q, dtype=float)
    n = A.shape[0]
    if n > EXACT_MAX_ORDER:
        return None
    maybe = [_rational(float(v)) for v in (*A.ravel(), *Qm.ravel())]
    entries = [v for v in maybe if v is not None]
    if len(entries) != len(maybe):
        return None
    As = sympy.Matrix(n, n, [sympy.Rational(v.numerator, v.denominator) for v in entries[: n * n]])
    Qs = sympy.Matrix(n, n, [sympy.Rational(v.numerator, v.denominator) for v in entries[n * n :]])
    unknowns = sympy.symbols(f"p0:{n * (n + 1) // 2}")
    Ps = sympy.zeros(n, n)
    k = 0
    for i in range(n):
        for j in range(i, n):
            Ps[i, j] = Ps[j, i] = unknowns[k]
            k += 1
    residual = As.T * Ps + Ps * As + Qs
    eqs = [residual[i, j] for i in range(n) for j in range(i, n)]
    matrix, rhs = sympy.linear_eq_to_matrix(eqs, unknowns)
    try:
        solution = matrix.LUsolve(rhs)
    except (ValueError, ZeroDivisionError):
        return None
    values = dict(zip(unknowns, solution, strict=True))
    rows = []
    for i in range(n):
        row = []
        for j in range(n):
            value = sympy.Rational(values[Ps[i, j]])
            row.append(Fraction(int(value.p), int(value.q)))
        rows.append(tuple(row))
    return tuple(rows)


def vectorised_lyapunov(Am: ArrayLike, Q: ArrayLike) -> Float2D:
    """``P = P^T`` of ``Am^T P + P Am = -Q`` from the vectorised equation, by LU in numpy.

    The unknowns are the ``n (n + 1) / 2`` entries of the upper triangle of ``P`` and the
    equations the same entries of ``Am^T P + P Am + Q``: a different algorithm from the
    Bartels-Stewart (Schur) solver of :func:`~mrac_analysis.lyapunov_equation.lyapunov_matrix`,
    so the two agree only when both are right. The equations are singular exactly when two
    eigenvalues of ``Am`` sum to zero (``numpy.linalg.LinAlgError``).
    """
    A = np.asarray(Am, dtype=np.float64)
    Qm = np.asarray(Q, dtype=np.float64)
    n = A.shape[0]
    rows, cols = np.triu_indices(n)
    operator = np.empty((rows.shape[0], rows.shape[0]))
    for k, (i, j) in enumerate(zip(rows.tolist(), cols.tolist(), strict=True)):
        # Am^T S + S Am for the basis matrix S = e_i e_j^T + e_j e_i^T (e_i e_i^T when i = j):
        # X = Am^T S has column j equal to row i of Am and column i equal to row j.
        x = np.zeros((n, n))
        x[:, j] += A[i]
        if i != j:
            x[:, i] += A[j]
        operator[:, k] = (x + x.T)[rows, cols]
    upper = np.linalg.solve(operator, -Qm[rows, cols])
    P = np.zeros((n, n))
    P[rows, cols] = upper
    P[cols, rows] = upper
    return P


def _exact_check(Am: Float2D, Q: Float2D, P: tuple[tuple[Fraction, ...], ...]) -> bool:
    n = len(P)
    A = [[_rational(float(v)) or Fraction(0) for v in row] for row in Am]
    Qr = [[_rational(float(v)) or Fraction(0) for v in row] for row in Q]
    for i in range(n):
        for j in range(n):
            total = sum((A[k][i] * P[k][j] + P[i][k] * A[k][j] for k in range(n)), Fraction(0))
            if total + Qr[i][j] != 0:
                return False
    # Sylvester's criterion in exact arithmetic: leading principal minors positive.
    matrix = sympy.Matrix(
        n, n, [sympy.Rational(v.numerator, v.denominator) for row in P for v in row]
    )
    return all(matrix[:k, :k].det() > 0 for k in range(1, n + 1))


def lyapunov_certificate(
    Am: ArrayLike,
    Q: ArrayLike,
    *,
    notes: tuple[str, ...] = (),
    exact: bool = True,
    control_lyap: Callable[[Float2D, Float2D], Float2D] = control_lyap_here,
) -> LyapunovCertificate:
    """Solve ``Am^T P + P Am = -Q`` as the simulation does (:func:`lyapunov_matrix`) and verify
    it, with ``control.lyap`` and the independent :func:`vectorised_lyapunov` as cross-checks.

    Parameters
    ----------
    Am : array_like, shape (n, n)
        Hurwitz reference-model matrix.
    Q : array_like, shape (n, n)
        Symmetric positive-definite weight (symmetrised here if asymmetric at rounding level,
        relative 1e-12: the equation's ``P`` is symmetric only for a symmetric ``Q``).
    notes : tuple of str
        Notes carried into the certificate (for instance from scenario validation).
    exact : bool
        Also solve in exact rational arithmetic when the data are rational.
    control_lyap : callable
        ``control.lyap`` itself (the default imports python-control here), or its stand-in
        computing it elsewhere (:meth:`.ControlProcess.lyap`).

    Returns
    -------
    LyapunovCertificate
        ``verified`` when ``Am`` is Hurwitz with a margin above numerical resolution, the
        relative residual is below ``1e-9``, ``P`` is symmetric and its smallest eigenvalue
        exceeds the bound on its error.

    Raises
    ------
    ScenarioError
        If ``Q`` is not symmetric (beyond rounding) or not positive definite; the message names
        ``Q`` and its smallest eigenvalue.
    CertificateError
        If the shapes do not fit or a solver fails.
    """
    A = np.asarray(Am, dtype=float)
    Qm = np.asarray(Q, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or Qm.shape != A.shape:
        raise CertificateError(
            f"lyapunov: Am must be square and Q the same shape; got Am {A.shape}, Q {Qm.shape}"
        )
    all_notes = list(notes)
    # Q must be a Lyapunov weight: with an indefinite Q, V = e^T P e has Vdot = -e^T Q e > 0
    # along some direction, whatever P is (lesson section 5).
    Qm, note = as_positive_definite(Qm, key="Q", size=A.shape[0], allow_diagonal=False)
    if note:
        all_notes.append(note + " before the solves")
    try:
        P, asymmetry = lyapunov_matrix_and_asymmetry(A, Qm)  # the simulation's P, bit for bit
    except Exception as exc:  # scipy raises several types (ValueError, LinAlgError)
        raise CertificateError(
            f"lyapunov: the Lyapunov solve failed for Am = {A.tolist()}: {exc}"
        ) from exc
    residual_matrix = A.T @ P + P @ A + Qm
    residual = float(np.linalg.norm(residual_matrix)) / max(float(np.linalg.norm(Qm)), 1e-300)
    eigenvalues = np.asarray(np.linalg.eigvalsh(P), dtype=np.float64)
    n = A.shape[0]
    eps = float(np.finfo(float).eps)
    norm_p = float(np.abs(eigenvalues).max())
    norm_a = float(np.linalg.norm(A, 2))
    norm_r = float(np.linalg.norm(residual_matrix, 2))
    q_min = float(np.linalg.eigvalsh(Qm)[0])
    condition = float(norm_p / eigenvalues[0]) if eigenvalues[0] > 0 else float("inf")
    eig_a = np.linalg.eigvals(A)
    _, vectors = np.linalg.eig(A)
    cond_vectors = float(np.linalg.cond(vectors))
    # A posteriori bound on ||P - P_exact||_2, finite for defective Am: the error D solves
    # Am^T D + D Am = -R (R the residual, plus the rounding of computing it), and for Hurwitz Am
    # the Lyapunov operator is monotone, so |D| <= ||R|| P_I <= ||R|| P / lambda_min(Q) with P_I
    # the solution for Q = I.
    residual_bound = norm_r + n * eps * (2.0 * norm_a * norm_p + float(np.linalg.norm(Qm, 2)))
    resolution = residual_bound * norm_p / q_min
    margin = float(eigenvalues[0] - resolution)
    hurwitz = bool(np.all(eig_a.real < 0))
    if not hurwitz:
        all_notes.append("Am is not Hurwitz: no positive-definite P exists")
    # Is Am's stability robust to the rounding of its entries (||E|| <= n eps ||Am||)? P itself
    # says so when Am^T P + P Am + Q = R gives (Am+E)^T P + P (Am+E) <= -(lambda_min(Q) - ||R||
    # - 2 ||P|| ||E||) I < 0: no eigenvector condition number, which is infinite for a defective
    # Am (a double pole). Only without that proof does Bauer-Fike's u ||Am|| cond(V) count.
    # The floor sqrt(u) ||Am|| (commit e845205) stays: an eigenvalue that close to the axis is
    # not claimed whatever the proof, as a Jordan block's eigenvalues move by ~sqrt(u) ||Am||.
    robust_by_P = (
        hurwitz and eigenvalues[0] > 0 and (q_min - norm_r - 2.0 * norm_p * n * eps * norm_a > 0)
    )
    sensitivity = 0.0 if robust_by_P else eps * cond_vectors
    eig_resolution = norm_a * max(sensitivity, np.sqrt(eps))
    stability_margin = float(-eig_a.real.max())
    if hurwitz and stability_margin <= eig_resolution:
        all_notes.append(
            f"Am's stability margin -max Re eig = {stability_margin:.3g} is below numerical "
            f"resolution {eig_resolution:.2g} (||Am|| {norm_a:.3g}, cond of eigenvectors "
            f"{cond_vectors:.3g}): not claimed verified"
        )
    if condition > 1e12:
        all_notes.append(
            f"P is ill-conditioned (cond {condition:.2e}); its smallest eigenvalue "
            "is near numerical resolution"
        )
    # The cross-checks: another algorithm (LU on the vectorised equation) and python-control's
    # lyap must find the same P.
    try:
        disagreement = float(np.abs(vectorised_lyapunov(A, Qm) - P).max())
    except np.linalg.LinAlgError:  # two eigenvalues of Am sum to zero: no unique P
        disagreement = math.inf
    agrees = disagreement <= 1e-9 * max(norm_p, 1.0)
    if not agrees:
        all_notes.append(f"the vectorised solve's P differs from this P by {disagreement:.2e}")
    try:
        P_control = control_lyap(A.T, Qm)
        control_gap = float(np.abs(0.5 * (P_control + P_control.T) - P).max())
    except ImportError:  # python-control not installed: an error, not a failed cross-check
        raise
    except Exception as exc:  # control and scipy raise several types (ValueError, LinAlgError)
        control_gap = math.inf
        all_notes.append(f"control.lyap failed: {exc}")
    if not control_gap <= 1e-9 * max(norm_p, 1.0):
        agrees = False
        all_notes.append(f"control.lyap's P differs from this P by {control_gap:.2e}")
    verified = (
        hurwitz
        and stability_margin > eig_resolution
        and residual < 1e-9
        and margin > 0
        and asymmetry <= 1e-9 * max(norm_p, 1)
        and agrees
    )
    P_exact = exact_lyapunov(A, Qm) if exact else None
    exact_ok = _exact_check(A, Qm, P_exact) if P_exact is not None else None
    if P_exact is not None:
        deviation = float(np.abs(np.array(P_exact, dtype=float) - P).max())
        if deviation > 1e-9 * max(norm_p, 1.0):
            all_notes.append(f"float P differs from the exact P by {deviation:.2e}")
            verified = False
        if not exact_ok:
            verified = False
    return LyapunovCertificate(
        verified=bool(verified),
        checked="Am^T P + P Am + Q = 0 with P = P^T > 0 (re-checked in numpy, control.lyap and "
        "an independent vectorised solve agree"
        + (", exact rational solve" if P_exact is not None else "")
        + ")",
        margin=margin,
        method="lyapunov_matrix(Am, Q) (scipy), cross-checked with control.lyap(Am.T, Q) and by "
        "LU on the vectorised equation (numpy)",
        notes=tuple(all_notes),
        P=P,
        P_exact=P_exact,
        eigenvalues=eigenvalues,
        residual=residual,
        asymmetry=asymmetry,
        exact_verified=exact_ok,
        condition_number=condition,
    )


def design_lyapunov(
    design: Design, *, control_lyap: Callable[[Float2D, Float2D], Float2D] = control_lyap_here
) -> LyapunovCertificate:
    """The Lyapunov certificate of ``design``'s ``Am`` and ``Q`` with its notes, computed once
    per design (its ``P`` is :attr:`Design.P`, bit for bit); ``control_lyap`` as in
    :func:`lyapunov_certificate`."""
    with _LOCK:
        cached = _BY_DESIGN.get(design)
    if cached is not None:
        return cached
    certificate = lyapunov_certificate(
        design.reference.Am, design.Q, notes=design.notes, control_lyap=control_lyap
    )
    with _LOCK:
        return _BY_DESIGN.setdefault(design, certificate)


def _from_context(context: CertifyContext) -> LyapunovCertificate:
    if context.control_lyap is None:
        return design_lyapunov(context.design)
    return design_lyapunov(context.design, control_lyap=context.control_lyap)


LYAPUNOV = CertificateKind("lyapunov", "lyapunov", _from_context)
"""The Lyapunov certificate of the design's ``P`` as ``certify`` computes it."""
