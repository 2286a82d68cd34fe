"""The lesson companion: the library's own answers to the seven problems of lesson section 14.

::

    import mrac_analysis as ma
    from mrac_analysis.experiments.companion import lesson_companion

    for answer in lesson_companion(ma.load_scenario()):   # runs problems 5 and 7's studies
        print(answer)

Every answer is computed: problem 1 by the structure analysis, 2-4 with sympy
(:mod:`.derivations`), 5 and 7 from the excitation and gain-sweep studies' tables
(:mod:`.results`), 6 by the structure analysis' refusal (:mod:`.plants`). Each
:class:`ProblemAnswer` carries the lesson's question, the computed lines, and its check against
the solution the lesson states. :func:`lesson_problems` assembles them from tables already run
(the report's); :func:`mrac_analysis.experiments.companion.lesson_companion` runs what is missing.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from .answer import LESSON_P, LESSON_REGRESSOR, STATEMENTS, AnswerLine, ProblemAnswer
from .derivations import error_model, lyapunov_cancellation, lyapunov_solution
from .plants import regressor_problem, unmatched_problem
from .results import (
    LESSON_GAINS,
    ZERO_COMMAND,
    gain_problem,
    lesson_gains_in,
    zero_command_problem,
    zero_command_run,
)

if TYPE_CHECKING:
    from ..design import Design
    from ..experiments.table import RunTable

__all__ = [
    "LESSON_GAINS",
    "LESSON_P",
    "LESSON_REGRESSOR",
    "STATEMENTS",
    "ZERO_COMMAND",
    "AnswerLine",
    "ProblemAnswer",
    "error_model",
    "gain_problem",
    "lesson_gains_in",
    "lesson_problems",
    "lyapunov_cancellation",
    "lyapunov_solution",
    "regressor_problem",
    "symbolic_problems",
    "unmatched_problem",
    "zero_command_problem",
    "zero_command_run",
]


def symbolic_problems(design: Design, P_exact: Any = None) -> list[ProblemAnswer]:
    """Problems 1, 2, 3, 4 and 6: what needs no simulation. ``P_exact`` is the Lyapunov
    certificate's exact ``P`` (default: computed from ``design``)."""
    if P_exact is None:
        from ..certificates.lyapunov import design_lyapunov

        P_exact = design_lyapunov(design).P_exact
    return [
        regressor_problem(design),
        error_model(design),
        lyapunov_cancellation(design, P_exact),
        lyapunov_solution(design, P_exact),
        unmatched_problem(design),
    ]


def lesson_problems(
    design: Design,
    tables: Mapping[str, RunTable | None],
    *,
    symbolic: list[ProblemAnswer] | None = None,
    P_exact: Any = None,
) -> list[ProblemAnswer]:
    """All seven answers, in problem order.

    Parameters
    ----------
    design : Design
        The lesson's design.
    tables : mapping
        The ``"excitation"`` and ``"gain_sweep"`` studies' tables (missing or None: that
        problem's answer says it is not available).
    symbolic : list of ProblemAnswer, optional
        :func:`symbolic_problems` already computed (the companion study's table holds them).
    P_exact : rows of Fraction, optional
        The Lyapunov certificate's exact ``P``.
    """
    answers = list(symbolic) if symbolic is not None else symbolic_problems(design, P_exact)
    answers.append(zero_command_problem(design, tables.get("excitation")))
    answers.append(gain_problem(tables.get("gain_sweep")))
    return sorted(answers, key=lambda answer: answer.number)
