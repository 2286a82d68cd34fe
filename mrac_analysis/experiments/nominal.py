"""The nominal run as a study: the design as the scenario gives it, with its certificates.

Every report makes it (``always``): the report simulates the design and certifies the run
itself (``trajectory.csv`` and ``certificates.json`` are that run), and this study turns them into
the first row of ``summary.csv`` and the pages on the nominal run.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .registry import Page, Study, StudyContext
from .runs import design_labels
from .table import RunTable

if TYPE_CHECKING:
    from ..design import Design
    from ..simulation import Trajectory
    from .registry import ExperimentsConfig

__all__ = ["NOMINAL", "NominalStudy", "nominal_row"]

_PAGES = "mrac_analysis.report.pages.nominal"


def nominal_row(design: Design, trajectory: Trajectory, alpha: float) -> dict[str, Any]:
    """The summary row of the nominal run: its labels, metrics and the PE level ``alpha``."""
    row: dict[str, Any] = {"experiment": "nominal", "run": "nominal", **design_labels(design)}
    row.update(trajectory.metrics().to_dict())
    row["pe_alpha"] = alpha
    row["status"] = "ok"
    return row


class NominalStudy(Study):
    """The nominal run: no options, four pages, one summary row."""

    name = "nominal"
    title = "Nominal run"
    always = True
    pages = (
        Page("certificates", "Certificates", f"{_PAGES}:draw_certificates"),
        Page("tracking", "Tracking", f"{_PAGES}:draw_tracking"),
        Page("parameters", "Parameters", f"{_PAGES}:draw_parameters"),
        Page("convergence", "Tracking against parameter convergence", f"{_PAGES}:draw_convergence"),
    )
    summary_columns = ("pe_alpha",)

    def run(self, design: Design, config: ExperimentsConfig, context: StudyContext) -> RunTable:
        row = nominal_row(design, context.nominal, context.certificates.excitation.alpha)
        return RunTable(name="nominal", columns=tuple(row), rows=(row,))


NOMINAL = NominalStudy()
"""The registered nominal study."""
