"""Problems 2-4 of lesson section 14, derived with sympy.

- :func:`error_model` (problem 2): substitute the control law and the matching conditions into
  the plant, subtract the reference model, and compare with ``edot = Am e - b thetatilde^T phi``;
  generic symbols (any ``A``, ``b``, gains, regressor values), then the lesson's own numbers.
- :func:`lyapunov_cancellation` (problem 3): ``Vdot`` of ``V = e^T P e + thetatilde^T
  Gamma^-1 thetatilde`` along the error model, the law that removes the cross terms (solved for,
  then compared with the library's gradient law's own ``rate``), and ``Vdot + e^T Q e = 0``;
  generic symmetric ``P`` and ``Gamma``, any ``Am``, ``b`` and ``phi``.
- :func:`lyapunov_solution` (problem 4): the coefficient equations of ``Am^T P + P Am = -Q`` for
  a symmetric ``P``, solved exactly, against the Lyapunov certificate's exact ``P``.
"""

from __future__ import annotations

from fractions import Fraction
from typing import TYPE_CHECKING, Any

import sympy

from ..equations import (
    adaptation_signal,
    adaptive_law,
    control_law,
    estimate_symbols,
    tracking_error_symbols,
)
from ..expressions import to_mathtext
from ..expressions.printing import to_text
from ..laws import LAWS, LawSymbols
from ..structure import exact_number
from .answer import LESSON_P, AnswerLine, ProblemAnswer

if TYPE_CHECKING:
    from ..design import Design

__all__ = ["error_model", "lyapunov_cancellation", "lyapunov_solution"]

N = 2
"""States and parameters of the generic derivations (the lesson's sizes; nothing in them
depends on it)."""


def _vector(name: str, n: int = N) -> sympy.Matrix:
    return sympy.Matrix([sympy.Symbol(f"{name}{i + 1}") for i in range(n)])


def _matrix(name: str, *, symmetric: bool = False) -> sympy.Matrix:
    def entry(i: int, j: int) -> sympy.Symbol:
        if symmetric and i > j:
            i, j = j, i
        return sympy.Symbol(f"{name}{i + 1}{j + 1}")

    return sympy.Matrix(N, N, entry)


def _scalar(m: sympy.Matrix) -> sympy.Expr:
    return m[0, 0]


def _exact(m: Any) -> sympy.Matrix:
    return sympy.Matrix([[exact_number(float(v)) for v in row] for row in m])


def error_model(design: Design) -> ProblemAnswer:
    """Problem 2: the tracking-error dynamics, derived symbolically."""
    x, xm, r = _vector("x"), _vector("xm"), sympy.Symbol("r")
    A, b = _matrix("a"), _vector("b")
    kx, kr = _vector("kx"), sympy.Symbol("kr")
    theta, theta_hat, phi = _vector("theta"), _vector("thetahat"), _vector("phi")
    u = _scalar(kx.T * x) + kr * r - _scalar(theta_hat.T * phi)
    xdot = A * x + b * (u + _scalar(theta.T * phi))
    Am, bm = A + b * kx.T, b * kr  # the matching conditions, as definitions of Am and bm
    closed = xdot - (Am * x + bm * r - b * _scalar((theta_hat - theta).T * phi))
    closed_ok = all(sympy.expand(v) == 0 for v in closed)
    e = _vector("e")
    edot = (xdot - (Am * xm + bm * r)).subs(
        {x[i]: xm[i] + e[i] for i in range(N)}, simultaneous=True
    )
    edot = sympy.Matrix([sympy.expand(v) for v in edot])
    theta_tilde = theta_hat - theta
    lesson = Am * e - b * _scalar(theta_tilde.T * phi)
    identity = all(sympy.expand(v) == 0 for v in edot - lesson)
    gone = sorted(map(str, set().union(*(v.free_symbols for v in edot)) & {r, *xm}))

    # The lesson's own numbers: the design's A, b, ideal gains and regressor.
    plant = design.plant
    states = sympy.Matrix(plant.states)
    errors = sympy.Matrix(tracking_error_symbols(design))
    hats = sympy.Matrix(estimate_symbols(design))
    regressor = sympy.Matrix(plant.regressor)
    A_l, b_l = _exact(plant.A), sympy.Matrix([exact_number(float(v)) for v in plant.b])
    Am_l = _exact(design.reference.Am)
    bm_l = sympy.Matrix([exact_number(float(v)) for v in design.reference.bm])
    kx_l, kr_l = _exact([design.gains.kx]), exact_number(float(design.gains.kr))
    matched = (A_l + b_l * kx_l - Am_l).is_zero_matrix and (b_l * kr_l - bm_l).is_zero_matrix
    u_l = control_law(design)
    true_theta = sympy.Matrix([exact_number(float(v)) for v in plant.theta])
    xdot_l = A_l * states + b_l * (u_l + _scalar(true_theta.T * regressor))
    tilde = sympy.Matrix([sympy.Symbol(f"{th.name}_tilde") for th in plant.parameters])
    # e = x - xm, so xm = x - e; thetahat = theta + thetatilde; phi stays a function of x.
    edot_l = (xdot_l - (Am_l * (states - errors) + bm_l * r)).subs(
        {h: th + t for h, th, t in zip(hats, true_theta, tilde, strict=True)}
    )
    edot_l = sympy.Matrix([sympy.expand(v) for v in edot_l])
    lesson_l = Am_l * errors - b_l * _scalar(tilde.T * regressor)
    instance_ok = all(sympy.expand(v) == 0 for v in edot_l - lesson_l)
    names = {t: rf"\tilde{{\theta}}_{{{i + 1}}}" for i, t in enumerate(tilde)}
    lines = [
        AnswerLine(
            "Generic A, b, kx*, kr*, theta, thetahat and phi values, with the matching "
            "conditions Am = A + b kx*^T, bm = b kr*:"
        ),
        AnswerLine(
            "xdot = Am x + bm r - b (thetahat - theta)^T phi(x)   [sympy: difference "
            + ("0]" if closed_ok else "NOT 0]"),
            r"$\dot{x} = A_m x + b_m r - b\,(\hat{\theta} - \theta)^T \phi(x)$   "
            + ("(sympy: difference 0)" if closed_ok else "(sympy: difference NOT 0)"),
        ),
        AnswerLine(
            "edot = xdot - xmdot = Am e - b thetatilde^T phi(x)   [sympy: difference "
            + ("0" if identity else "NOT 0")
            + "; r and xm cancel]",
            r"$\dot{e} = \dot{x} - \dot{x}_m = A_m e - b\,\tilde{\theta}^T \phi(x)$   "
            + ("(sympy: difference 0; r and x_m cancel)" if identity else "(NOT 0)"),
        ),
    ]
    lines.append(
        AnswerLine(
            f"the lesson's numbers: the library's ideal gains kx* = {kx_l.tolist()[0]}, "
            f"kr* = {kr_l} "
            + ("satisfy A + b kx*^T = Am and b kr* = bm exactly" if matched else "do NOT match")
        )
    )
    lines.append(
        AnswerLine(
            "the lesson's numbers: "
            + ",  ".join(f"de{i + 1}/dt = {to_text(v)}" for i, v in enumerate(edot_l)),
            "the lesson's numbers:  "
            + ",   ".join(
                rf"$\dot{{e}}_{{{i + 1}}} = {to_mathtext(v, names)}$" for i, v in enumerate(edot_l)
            ),
        )
    )
    agrees = closed_ok and identity and instance_ok and not gone and matched
    check = (
        "edot - (Am e - b thetatilde^T phi) expands to 0, for generic symbols and with the "
        "lesson's A, b, kx*, kr*, phi"
        if agrees
        else f"the derived error model differs from the lesson's (left over: {gone})"
    )
    return ProblemAnswer(
        2,
        tuple(lines),
        check,
        agrees,
        {"edot": edot, "lesson": lesson, "edot_lesson": edot_l, "expected_lesson": lesson_l},
    )


def lyapunov_cancellation(design: Design, P_exact: Any = None) -> ProblemAnswer:
    """Problem 3: ``Vdot = -e^T Q e`` for the gradient law, with generic symbols; then the
    lesson's own law with its exact ``P`` (``P_exact``; default the design's float ``P``)."""
    e, tt, phi, b = _vector("e"), _vector("thetatilde"), _vector("phi"), _vector("b")
    Am, P, Gamma = _matrix("m"), _matrix("p", symmetric=True), _matrix("g", symmetric=True)
    Q = -(Am.T * P + P * Am)  # the Lyapunov equation Am^T P + P Am = -Q, as Q's definition
    w = _vector("w")  # thetahat_dot, unknown; thetatilde_dot = thetahat_dot (theta constant)
    edot = Am * e - b * _scalar(tt.T * phi)
    V = _scalar(e.T * P * e) + _scalar(tt.T * Gamma.inv() * tt)
    Vdot = sum(sympy.diff(V, e[i]) * edot[i] + sympy.diff(V, tt[i]) * w[i] for i in range(N))
    sigma = _scalar(e.T * P * b)
    stated = (
        -_scalar(e.T * Q * e)
        - 2 * sigma * _scalar(tt.T * phi)
        + 2 * _scalar(tt.T * Gamma.inv() * w)
    )
    expansion_ok = sympy.cancel(Vdot - stated) == 0
    cross = sympy.expand(Vdot + _scalar(e.T * Q * e))
    # The law: the cross terms vanish for every thetatilde (each coefficient zero), solved for w.
    coefficients = [sympy.diff(cross, t) for t in tt]
    solved = sympy.solve(coefficients, list(w), dict=True)
    law = sympy.Matrix([sympy.factor(solved[0][wi]) for wi in w]) if len(solved) == 1 else None
    library = LAWS["gradient"]().rate(
        LawSymbols(theta_hat=_vector("thetahat"), phi=phi, sigma=sigma, gamma=Gamma, e=e)
    )
    law_ok = law is not None and all(sympy.expand(v) == 0 for v in law - library)
    residual = sympy.cancel(Vdot.subs(dict(zip(w, library, strict=True))) + _scalar(e.T * Q * e))
    agrees = expansion_ok and law_ok and residual == 0
    # The lesson's instance: the design's law printed with its own P (as the title page does).
    sigma_e = sympy.Symbol("sigma_e")
    instance = adaptive_law(design, sigma_e)
    hats = estimate_symbols(design)
    lines = [
        AnswerLine(
            "Generic symmetric P and Gamma, any Am, b, phi; Q = -(Am^T P + P Am):",
        ),
        AnswerLine(
            "Vdot = -e^T Q e - 2 e^T P b thetatilde^T phi + 2 thetatilde^T Gamma^-1 "
            "thetahat_dot   [sympy: difference " + ("0]" if expansion_ok else "NOT 0]"),
            r"$\dot{V} = -e^TQe - 2e^TPb\,\tilde{\theta}^T\phi + 2\tilde{\theta}^T\Gamma^{-1}"
            r"\dot{\hat{\theta}}$   " + ("(sympy: difference 0)" if expansion_ok else "(NOT 0)"),
        ),
        AnswerLine(
            "cross terms zero for every thetatilde, solved for thetahat_dot: "
            + (", ".join(to_text(v) for v in law) if law is not None else "no unique solution")
            + (" = Gamma phi e^T P b, the library's gradient law" if law_ok else ""),
            r"cross terms zero for every $\tilde{\theta}$: $\dot{\hat{\theta}} = \Gamma\phi\,e^TPb$"
            + (" (solved by sympy; the library's gradient law's rate)" if law_ok else " (NOT)"),
        ),
        AnswerLine(
            "with it: Vdot + e^T Q e = " + to_text(residual) + "  [sympy.cancel]",
            r"with it: $\dot{V} + e^TQe = " + to_mathtext(residual) + r"$, so "
            r"$\dot{V} = -e^TQe \leq 0$",
        ),
    ]
    sigma_exact = adaptation_signal(design, P_exact)
    lines.append(
        AnswerLine(
            "the lesson: "
            + ",  ".join(
                f"d{th}/dt = {to_text(rate)}" for th, rate in zip(hats, instance, strict=True)
            )
            + f",  sigma_e = e^T P b = {to_text(sigma_exact)}",
            "the lesson:  "
            + ",   ".join(
                rf"$\dot{{\hat{{\theta}}}}_{{{k + 1}}} = "
                + to_mathtext(rate, {sigma_e: r"\sigma_e"})
                + "$"
                for k, rate in enumerate(instance)
            )
            + rf",   $\sigma_e = e^TPb = {to_mathtext(sigma_exact)}$",
        )
    )
    check = (
        "the solved law equals Gamma phi e^T P b and Vdot + e^T Q e simplifies to 0: the "
        "lesson's law and cancellation"
        if agrees
        else "the computed cancellation differs from the lesson's"
    )
    return ProblemAnswer(
        3,
        tuple(lines),
        check,
        agrees,
        {"Vdot": Vdot, "law": law, "library_law": library, "residual": residual, "Q": Q},
    )


def lyapunov_solution(design: Design, P_exact: Any = None) -> ProblemAnswer:
    """Problem 4: ``P`` from the coefficient equations of ``Am^T P + P Am = -Q``, against
    ``P_exact`` (rows of :class:`fractions.Fraction`: the Lyapunov certificate's exact ``P``)."""
    n = design.plant.n_states
    symbols = {(i, j): sympy.Symbol(f"p{i + 1}{j + 1}") for i in range(n) for j in range(i, n)}
    P = sympy.Matrix(n, n, lambda i, j: symbols[(min(i, j), max(i, j))])
    Am, Q = _exact(design.reference.Am), _exact(design.Q)
    lhs = Am.T * P + P * Am
    equations = [sympy.Eq(sympy.expand(lhs[i, j]), -Q[i, j]) for i, j in symbols]
    solved = sympy.solve(equations, list(symbols.values()), dict=True)
    solution = P.subs(solved[0]) if len(solved) == 1 else None
    certificate = (
        None
        if P_exact is None
        else sympy.Matrix([[sympy.Rational(Fraction(v)) for v in row] for row in P_exact])
    )
    minors = [] if solution is None else [solution[:k, :k].det() for k in range(1, n + 1)]
    positive = bool(minors) and all(m > 0 for m in minors)
    same = solution is not None and certificate is not None and solution == certificate
    lines = [
        AnswerLine(
            "Am^T P + P Am = -Q, entry by entry: "
            + ",  ".join(f"{to_text(eq.lhs)} = {to_text(eq.rhs)}" for eq in equations),
            r"$A_m^TP + PA_m = -Q$, entry by entry:   "
            + ",   ".join(f"${to_mathtext(eq.lhs)} = {to_mathtext(eq.rhs)}$" for eq in equations),
        ),
    ]
    if solution is not None:
        entries = ",  ".join(f"{s} = {to_text(solution[i, j])}" for (i, j), s in symbols.items())
        lines.append(
            AnswerLine(
                f"solved exactly: {entries}",
                "solved exactly:   "
                + ",   ".join(
                    f"${to_mathtext(s)} = {to_mathtext(solution[i, j])}$"
                    for (i, j), s in symbols.items()
                ),
            )
        )
    facts = []
    if minors:
        facts.append(
            "leading minors "
            + ", ".join(to_text(m) for m in minors)
            + (" > 0: P > 0" if positive else ": P is not positive definite")
        )
    if certificate is not None:
        facts.append(
            "the Lyapunov certificate's exact P: ["
            + "; ".join(", ".join(to_text(v) for v in certificate.row(i)) for i in range(n))
            + ("], the same" if same else "], DIFFERENT")
        )
    if facts:
        lines.append(AnswerLine(";  ".join(facts)))
    lesson = sympy.Matrix([[sympy.Rational(Fraction(v)) for v in row] for row in LESSON_P])
    as_lesson = solution is not None and solution.shape == lesson.shape and solution == lesson
    agrees = same and positive and as_lesson
    check = (
        "the solved P is positive definite, the Lyapunov certificate's exact P and the "
        "lesson's [29/24 1/8; 1/8 5/24]"
        if agrees
        else "the solved P differs from "
        + ("the lesson's" if not as_lesson else "the certificate's")
        + " or is not positive definite"
    )
    return ProblemAnswer(
        4,
        tuple(lines),
        check,
        agrees,
        {"P": solution, "equations": equations, "P_certificate": certificate, "minors": minors},
    )
