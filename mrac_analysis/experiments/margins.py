"""Margins before hardware: how much input delay, input-gain error and actuator lag each
adaptive law tolerates on the scenario, beside the ideal non-adaptive loop's margins, and how
the margins fall as ``Gamma`` grows (issue 17; the searches are :mod:`mrac_analysis.margins`).

:func:`margin_laws` resolves the laws (the scenario's own first, then each law named, options as
the variants comparison takes them: :func:`~.variants.resolve_laws`), :func:`margin_comparison`
computes their margins. The report's study keeps its work bounded: the scenario's own law and
:data:`REPORT_LAWS` (the plain gradient law, leakage and projection: one of each kind of robust
modification the variants page compares), or the scenario's ``[experiments.variants] laws``
when it lists them; the ``Gamma`` sweep for the scenario's own law only. Each law is one kernel
with the actuator path compiled in (compiled in the background while the report runs its
nominal simulation); each margin search costs tens of runs of that kernel.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from ..design import Design
from ..exceptions import ScenarioError
from ..laws import LAWS
from .registry import Page, Study, StudyContext
from .table import RunTable
from .variants import LawSpec, resolve_laws, variant_design, variants_table

if TYPE_CHECKING:
    from ..control_process import ControlProcess
    from ..margins import FailureCriterion, MarginSummary, Resolution
    from .registry import ExperimentsConfig

__all__ = ["MARGINS", "REPORT_LAWS", "MarginsStudy", "margin_comparison", "margin_laws"]

REPORT_LAWS: tuple[str, ...] = ("gradient", "sigma", "projection")
"""The laws the report's margins page compares besides the scenario's own (when the scenario's
``[experiments.variants]`` table lists none)."""

MARGIN_COLUMNS = (
    "law",
    "delay_margin",
    "gain_margin_low",
    "gain_margin_high",
    "bandwidth_margin",
    "nominal_peak_error",
    "runs",
)


def margin_laws(
    design: Design, laws: Sequence[LawSpec] | None = None, *, strict: bool | None = None
) -> tuple[list[Design], dict[str, str]]:
    """The designs whose margins are compared and the laws left out with the reason.

    ``laws`` as for :func:`~.variants.resolve_laws`; default: the scenario's own law (with its
    options) first, then every registered law. A law that cannot run on the design (the direct
    form's own laws on a known gain, a law with filters in the sampled loop, ...) is refused
    when ``strict`` (default: when ``laws`` are given), else left out with the reason.
    """
    strict = laws is not None if strict is None else strict
    names: Sequence[LawSpec] = laws if laws is not None else tuple(LAWS)
    designs = [] if laws is not None else [design]
    skipped: dict[str, str] = {}
    resolved = resolve_laws(design, names) if strict else None
    for i, spec in enumerate(names):
        try:
            law = resolved[i] if resolved is not None else resolve_laws(design, [spec])[0]
            if any(law == d.law for d in designs):
                continue
            designs.append(design if law == design.law else variant_design(design, law))
        except ScenarioError as exc:
            if strict:
                raise
            skipped[_spec_name(spec)] = str(exc)
    return designs, skipped


def _spec_name(spec: LawSpec) -> str:
    if isinstance(spec, str):
        return spec
    if isinstance(spec, tuple):
        return str(spec[0])
    return str(getattr(spec, "name", spec))


def margin_comparison(
    design: Design,
    laws: Sequence[LawSpec] | None = None,
    criterion: FailureCriterion | None = None,
    resolution: Resolution | None = None,
    *,
    gamma_factors: Sequence[float] | None = None,
    gamma_laws: int | None = None,
    jobs: int | None = None,
    control: ControlProcess | None = None,
) -> MarginSummary:
    """The margins of ``design`` under each law (:func:`margin_laws`), the ideal loop's, and the
    ``Gamma`` sweep (``gamma_factors``, default
    :data:`~mrac_analysis.margins.DEFAULT_GAMMA_FACTORS`, of the first ``gamma_laws`` laws,
    default all). The kernels not in the compile cache are built in parallel first; the ideal
    loop's python-control call is made in ``control`` when given."""
    from ..margins import DEFAULT_GAMMA_FACTORS, actuator_design, margin_summary
    from ..simulation.precompile import precompile

    designs, skipped = margin_laws(design, laws)
    precompile([actuator_design(d) for d in designs]).wait()
    factors = tuple(DEFAULT_GAMMA_FACTORS if gamma_factors is None else gamma_factors)
    count = len(designs) if gamma_laws is None else gamma_laws
    summary = margin_summary(
        designs[:count], criterion, resolution, gamma_factors=factors, jobs=jobs, control=control
    )
    if count < len(designs):
        rest = margin_summary(
            designs[count:], criterion, resolution, gamma_factors=(1.0,), jobs=jobs, ideal=False
        )
        summary = summary.with_laws(rest.laws)
    return summary.with_skipped(skipped)


def _report_laws(design: Design) -> list[str]:
    listed = variants_table(design).laws
    names = [design.law.name, *(listed or REPORT_LAWS)]
    return list(dict.fromkeys(names))


class MarginsStudy(Study):
    """The report page "Margins before hardware" (module docstring)."""

    name = "margins"
    title = "Margins before hardware"
    pages = (Page(name, title, "mrac_analysis.report.pages.margins:draw"),)

    def prepare(self, design: Design, config: ExperimentsConfig) -> list[Design]:
        """The scenario's own design first, then one per other law of :func:`_report_laws`
        that runs on it."""
        designs, _ = margin_laws(design, _report_laws(design)[1:], strict=False)
        return [design, *[d for d in designs if d.law != design.law]]

    def designs(self, design: Design, config: ExperimentsConfig, prepared: Any) -> list[Design]:
        from ..margins import actuator_design

        return [actuator_design(d) for d in prepared]

    def run(self, design: Design, config: ExperimentsConfig, context: StudyContext) -> RunTable:
        from ..margins import margin_summary

        if context.background is not None:
            context.background.wait_for(self.designs(design, config, context.prepared))
        designs = context.prepared
        summary = margin_summary(designs[:1], control=context.control)
        if len(designs) > 1:
            others = margin_summary(designs[1:], gamma_factors=(1.0,), ideal=False)
            summary = summary.with_laws(others.laws)
        rows = tuple(
            {
                "law": label,
                "delay_margin": found.delay_margin,
                "gain_margin_low": found.gain_margin[0],
                "gain_margin_high": found.gain_margin[1],
                "bandwidth_margin": found.bandwidth_margin,
                "nominal_peak_error": found.nominal_peak_error,
                "runs": found.runs,
            }
            for label, found in summary.laws.items()
        )
        # The rows are in meta, not the table's own: summary.csv keeps the rows it had.
        return RunTable(
            name=self.name, columns=MARGIN_COLUMNS, rows=(), meta={"rows": rows, "summary": summary}
        )


MARGINS = MarginsStudy()
"""The registered margins study."""
