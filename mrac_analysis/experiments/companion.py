"""The lesson companion as a study: the seven problems of lesson section 14, answered by the
library (:mod:`mrac_analysis.companion`), on two report pages of the lesson's report only.

The study computes the symbolic answers (problems 1-4 and 6). Problems 5 and 7 are the
excitation and gain-sweep studies' results: when the report runs those studies with the lesson's
zero command and gains, the pages read their tables (nothing runs twice); otherwise this study
runs them itself (the table's ``meta["tables"]``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..companion import (
    LESSON_GAINS,
    ZERO_COMMAND,
    ProblemAnswer,
    lesson_problems,
    symbolic_problems,
)
from ..design import Design
from ..exceptions import ScenarioError
from ..scenario_build import design_with
from .excitation import excitation_study
from .gain_sweep import GAIN_SWEEP, gain_sweep, validate_gammas
from .registry import LESSON_SCENARIO, ExperimentsConfig, Page, Study, StudyContext, is_lesson
from .table import RunTable

__all__ = ["COMPANION", "CompanionStudy", "lesson_companion"]

_NOT_THE_LESSON = "it answers the lesson's seven problems, in the lesson's own report only"
"""Why the companion does not apply to another scenario (the title page's "left out" list: it
names no other scenario and no problem number, as a report about a user's scenario must not)."""


def _runs_zero_command(config: ExperimentsConfig) -> bool:
    """Whether the report's excitation study runs problem 5's zero command."""
    commands = config.commands.values() if config.runs("excitation") else ()
    return any(str(text).strip() == ZERO_COMMAND for text in commands)


def _runs_lesson_gains(design: Design, config: ExperimentsConfig) -> bool:
    """Whether the report's gain sweep runs exactly problem 7's gains."""
    if not config.runs("gain_sweep"):
        return False
    matrices = validate_gammas(
        GAIN_SWEEP.gammas(design, config), key="gammas", size=design.plant.n_parameters
    )
    diagonal = all(np.array_equal(m, np.diag(np.diag(m))) for m in matrices)
    ran = sorted(tuple(float(v) for v in np.diag(m)) for m in matrices)
    return diagonal and ran == sorted(LESSON_GAINS)


def lesson_companion(design: Design) -> list[ProblemAnswer]:
    """The seven answers for ``design`` (the lesson), running problems 5 and 7's studies (the
    excitation study with the zero command, the gain sweep over ``Gamma = 2I, 8I, 30I``)."""
    if not is_lesson(design):
        raise ScenarioError(
            f"lesson companion: {_NOT_THE_LESSON} (scenario {LESSON_SCENARIO!r}), not for "
            f"{design.name!r}"
        )
    tables = {
        "excitation": excitation_study(design, commands={"zero": ZERO_COMMAND}),
        "gain_sweep": gain_sweep(design, [list(g) for g in LESSON_GAINS]),
    }
    return lesson_problems(design, tables)


class CompanionStudy(Study):
    """The lesson's problems 1-7, two pages; only the lesson's report (:meth:`applies`)."""

    name = "companion"
    title = "Lesson companion: problems 1-7"
    pages = (
        Page(
            "companion_symbolic",
            "Lesson companion: problems 1-4",
            "mrac_analysis.report.pages.companion:draw_symbolic",
        ),
        Page(
            "companion_runs",
            "Lesson companion: problems 5-7",
            "mrac_analysis.report.pages.companion:draw_runs",
        ),
    )

    def applies(self, design: Design, config: ExperimentsConfig) -> str | None:
        return None if is_lesson(design) else _NOT_THE_LESSON

    def designs(self, design: Design, config: ExperimentsConfig, prepared: Any) -> list[Design]:
        if not is_lesson(design) or _runs_zero_command(config):
            return []
        return [design_with(design, {"command": {"r": ZERO_COMMAND}})]

    def run(self, design: Design, config: ExperimentsConfig, context: StudyContext) -> RunTable:
        if not is_lesson(design):
            raise ScenarioError(_NOT_THE_LESSON)
        tables: dict[str, RunTable] = {}
        if not _runs_zero_command(config):
            tables["excitation"] = excitation_study(
                design, commands={"zero": ZERO_COMMAND}, pe_window=config.pe_window
            )
        if not _runs_lesson_gains(design, config):
            tables["gain_sweep"] = gain_sweep(design, [list(g) for g in LESSON_GAINS])
        symbolic = symbolic_problems(design, context.certificates.lyapunov.P_exact)
        # No rows: summary.csv is every study's runs, and the companion adds none of its own.
        return RunTable(
            name=self.name, columns=(), rows=(), meta={"symbolic": symbolic, "tables": tables}
        )


COMPANION = CompanionStudy()
"""The registered companion study."""
