"""One answer of the lesson companion: the lesson's question, what the library computed, and
how that compares with the solution the lesson states (section 14).

The statements are the lesson's questions, quoted; everything in :attr:`ProblemAnswer.lines` and
:attr:`ProblemAnswer.check` is printed from what the library computed (sympy expressions, the
structure analysis' result or its error message, a certificate, a study's table).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

__all__ = ["LESSON_P", "LESSON_REGRESSOR", "STATEMENTS", "AnswerLine", "ProblemAnswer"]

STATEMENTS: Mapping[int, tuple[str, str]] = {
    1: (
        "Identify a linear parameterization",
        "For x2dot = -a sin x1 - b x2|x2| + u, construct theta and phi(x) so that the "
        "uncertain term is theta^T phi.",
    ),
    2: (
        "Derive the error model",
        "For xdot = A x + b [u + theta^T phi(x)] with u = kx*^T x + kr* r - thetahat^T phi(x), "
        "derive the tracking-error dynamics.",
    ),
    3: (
        "Complete the Lyapunov cancellation",
        "Starting with V = e^T P e + thetatilde^T Gamma^-1 thetatilde, derive an adaptive law "
        "that makes Vdot = -e^T Q e.",
    ),
    4: (
        "Solve the Lyapunov equation",
        "For Am = [0 1; -4 -3] and Q = I, find the symmetric matrix P.",
    ),
    5: (
        "Explain nonconvergent parameters with perfect tracking",
        "With a zero reference command the plant reaches the origin: can the two parameters "
        "of the worked example necessarily be identified?",
    ),
    6: (
        "Analyze unmatched uncertainty",
        "For x1dot = x2 + theta sin x1, x2dot = u, explain why the controller of the lesson "
        "cannot directly cancel the uncertainty.",
    ),
    7: (
        "Programming exercise",
        "Compare Gamma = diag(2,2), diag(8,8) and diag(30,30): peak tracking error, final "
        "tracking error and peak control magnitude.",
    ),
}
"""``{problem: (title, question)}``: lesson section 14's problems, quoted (the questions only;
the answers are computed)."""

LESSON_REGRESSOR: tuple[tuple[str, str], ...] = (("a", "-sin(x1)"), ("b", "-x2*abs(x2)"))
"""Problem 1's stated solution, ``(theta_i, phi_i)``: ``theta = [a, b]``, ``phi = [-sin x1,
-x2|x2|]`` (scenario expression syntax), what the structure analysis' result is compared with."""

LESSON_P: tuple[tuple[Fraction, ...], ...] = (
    (Fraction(29, 24), Fraction(1, 8)),
    (Fraction(1, 8), Fraction(5, 24)),
)
"""Problem 4's stated solution, ``P = [29/24 1/8; 1/8 5/24]``."""


@dataclass(frozen=True)
class AnswerLine:
    """One line of a computed answer.

    Attributes
    ----------
    text : str
        Plain text (the terminal and the PDF's text layer): formulas as
        :func:`~mrac_analysis.expressions.to_text` prints them.
    math : str
        The same formula as mathtext (``$...$``) for the PDF; empty: the page draws ``text``.
    """

    text: str
    math: str = ""


@dataclass(frozen=True)
class ProblemAnswer:
    """The library's answer to one problem of lesson section 14.

    Attributes
    ----------
    number : int
        The problem's number (1-7).
    title, statement : str
        The lesson's title and question (:data:`STATEMENTS`).
    lines : tuple of AnswerLine
        The computed answer, in reading order.
    check : str
        The comparison with the lesson's stated solution, as computed.
    agrees : bool or None
        Whether the computed answer is the lesson's solution (None: the lesson gives guidance,
        not a value, or the computation was not available).
    values : mapping
        The computed objects themselves (sympy expressions, matrices, numbers), by name, for
        tests and notebooks.
    """

    number: int
    lines: tuple[AnswerLine, ...]
    check: str
    agrees: bool | None
    values: Mapping[str, Any] = field(default_factory=dict)

    @property
    def title(self) -> str:
        return STATEMENTS[self.number][0]

    @property
    def statement(self) -> str:
        return STATEMENTS[self.number][1]

    def __str__(self) -> str:
        verdict = {True: "agrees", False: "DIFFERS", None: "no stated value"}[self.agrees]
        body = "\n".join(f"    {line.text}" for line in self.lines)
        return (
            f"Problem {self.number} — {self.title}\n  {self.statement}\n{body}\n"
            f"  check ({verdict}): {self.check}"
        )
