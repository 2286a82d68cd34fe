"""The lesson companion's two pages: problems 1-4 (symbolic) and 5-7 (from the runs).

Every line is one of the :class:`~mrac_analysis.companion.ProblemAnswer` lines the library
computed; the page only lays them out (the lesson's question, the answer, the check against the
lesson's solution). Problems 5 and 7 are read from the report's excitation and gain-sweep tables,
or from the runs the companion study made itself when the report has none.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from matplotlib.figure import Figure

from ...companion import ProblemAnswer, lesson_problems
from ...experiments.table import RunTable
from ..describe import run_description
from ..style import FAILED, FONT, lines, plain_text, wrap
from ..style import new_page as _page

if TYPE_CHECKING:
    from ..results import ReportResults

__all__ = ["answers", "companion_page", "draw_runs", "draw_symbolic"]

AGREES = "#1a7f37"
WIDTH = 165
"""Characters per wrapped line at the page's font size."""
LINE = 0.0215
"""Height of one text line (figure fraction)."""


def answers(table: RunTable, results: ReportResults) -> list[ProblemAnswer]:
    """The seven answers: the study's symbolic ones with problems 5 and 7 from the report's
    excitation and gain-sweep tables (else the companion's own runs of them)."""
    own = table.meta.get("tables", {})
    tables = {
        name: own.get(name, results.tables.get(name)) for name in ("excitation", "gain_sweep")
    }
    return lesson_problems(results.design, tables, symbolic=list(table.meta.get("symbolic", ())))


def _text(fig: Figure, x: float, y: float, text: str, **kwargs: object) -> float:
    wrapped = wrap(plain_text(text), WIDTH)
    fig.text(x, y, wrapped, va="top", linespacing=1.3, **kwargs)  # type: ignore[arg-type]
    return y - LINE * lines(wrapped) - 0.004


def _block(fig: Figure, y: float, answer: ProblemAnswer) -> float:
    fig.text(
        0.04,
        y,
        plain_text(f"Problem {answer.number} — {answer.title}"),
        fontsize=FONT + 2,
        weight="bold",
        va="top",
    )
    y -= 0.026
    y = _text(
        fig,
        0.05,
        y,
        f"The lesson asks: {answer.statement}",
        fontsize=FONT,
        color="0.35",
        style="italic",
    )
    for line in answer.lines:
        if line.math:
            tall = r"\frac" in line.math  # a fraction needs room above and below
            fig.text(0.06, y - (0.004 if tall else 0.0), line.math, fontsize=FONT + 1, va="top")
            y -= 0.036 if tall else 0.028
        else:
            y = _text(fig, 0.06, y, line.text, fontsize=FONT)
    if answer.agrees is None:
        verdict, color = "against the lesson's guidance (no value stated): ", "0.3"
    elif answer.agrees:
        verdict, color = "✓ agrees with the lesson's solution: ", AGREES
    else:
        verdict, color = "✗ differs from the lesson's solution: ", FAILED
    y = _text(fig, 0.06, y, verdict + answer.check, fontsize=FONT, color=color)
    return y - 0.01


def companion_page(
    key: str, problems: Sequence[ProblemAnswer], *, subtitle: str, ran: str = ""
) -> Figure:
    """One page of the companion: ``problems`` one under the other."""
    fig = _page(key, subtitle, lesson=True, ran=ran)
    y = 0.895
    for answer in problems:
        y = _block(fig, y, answer)
    return fig


def draw_symbolic(table: RunTable, results: ReportResults) -> Figure:
    chosen = [a for a in answers(table, results) if a.number <= 4]
    return companion_page(
        "companion_symbolic",
        chosen,
        subtitle="problems 1-4 answered by the structure analysis, sympy and the Lyapunov "
        "certificate, each checked against the solution the lesson states",
        ran=run_description(results.design),
    )


def draw_runs(table: RunTable, results: ReportResults) -> Figure:
    chosen = [a for a in answers(table, results) if a.number >= 5]
    return companion_page(
        "companion_runs",
        chosen,
        subtitle="problems 5 and 7 from the excitation and gain-sweep studies' runs, problem 6 "
        "from the structure analysis' refusal",
        ran=run_description(results.design, varied="the command (problem 5), Gamma (problem 7)"),
    )
