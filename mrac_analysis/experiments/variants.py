"""The same scenario under several adaptive laws: the robust-variants comparison (issue 4).

Lesson section 6.1: with a residual or disturbance the plain gradient law "may exhibit parameter
drift", and projection, leakage (sigma-, e-modification) and dead zones trade asymptotic tracking
for boundedness. :func:`variant_comparison` makes that trade measurable: it runs one design once per
law, changing nothing but ``[adaptation] law`` and the law's own options, and returns one row of
metrics per law (peak, final and RMS tracking error, final parameter error, max ``||thetahat||``,
drift rate, peak ``|u|``, time saturated).

Options of a law named without options are looked up, in this order, in

1. the scenario's ``[experiments.variants]`` table (schema below);
2. the scenario's own ``[adaptation]`` table, when it selects that law;
3. the law's own comparison options,
   :meth:`~mrac_analysis.laws.AdaptiveLaw.comparison_options` (projection: a ball of radius
   :data:`PROJECTION_MARGIN` times the larger of ``||theta||`` and ``||thetahat(0)||``).

The ``[experiments.variants]`` table, all keys optional::

    [experiments.variants]
    laws = ["gradient", "projection", "sigma", "e-mod", "dead-zone"]  # default: default_laws()
    projection = { bound = 2.0 }            # one inline table per law: its [adaptation] options
    sigma = { sigma = 0.05 }
    e-mod = { mu = 0.5 }
    dead-zone = { dead_zone = 0.4 }

The report's ``scenario`` key (which scenario its variants page compares on) may sit in the same
table and is ignored here. Every key is validated when the scenario loads
(:func:`~mrac_analysis.experiments.variants_table.parse_variants_table`); errors name it, e.g.
``experiments.variants.sigma.sigma: must be >= 0 ...``.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ..design import Design
from ..exceptions import ScenarioError
from ..laws import LAWS, AdaptiveLaw, default_laws
from ..laws.projection import PROJECTION_MARGIN
from ..scenario_build import design_from_document, design_with, load_scenario
from ..simulation.precompile import precompile
from ..validation import as_text, describe
from .registry import Option, Page, Study, StudyContext, is_lesson
from .runs import RUN_COLUMNS, run_design
from .table import RunTable
from .variants_table import (
    REPORT_KEY,
    TABLE_KEY,
    VariantsTable,
    build_law,
    parse_variants_table,
    unknown_law,
)

if TYPE_CHECKING:
    from .registry import ExperimentsConfig

__all__ = [
    "DEFAULT_DISTURBANCE",
    "DEFAULT_VARIANTS_SCENARIO",
    "POST_TRANSIENT_COLUMNS",
    "PROJECTION_MARGIN",
    "VARIANTS",
    "VARIANTS_COLUMNS",
    "LawSpec",
    "VariantsStudy",
    "VariantsTable",
    "has_disturbance",
    "post_transient_metrics",
    "resolve_laws",
    "variant_comparison",
    "variant_design",
    "variants_table",
]

LawSpec = str | tuple[str, Mapping[str, Any]] | AdaptiveLaw
"""A law for :func:`variant_comparison`: a name, ``(name, options)`` or an :class:`AdaptiveLaw`."""

VARIANTS_COLUMNS: tuple[str, ...] = RUN_COLUMNS
"""Columns of the :func:`variant_comparison` table."""

DEFAULT_VARIANTS_SCENARIO = "robust-variants"
"""Scenario whose plain gradient law drifts: the lesson's plant with a bounded matched
disturbance and a weakly exciting command, the lesson report's robust-variants page."""

DEFAULT_DISTURBANCE = "0.5 + 0.25*sin(0.5*t)"
"""The bounded matched disturbance (a bias and a slow oscillation, which no regressor of the
state can represent) the robust laws are compared under on a scenario that has none of its own;
the page says so."""

MAX_PATH_LENGTH = 4096
"""Longest ``[experiments.variants] scenario`` path accepted (Linux's PATH_MAX)."""


def variants_table(design: Design) -> VariantsTable:
    """The scenario's validated ``[experiments.variants]`` table (empty when absent).

    The table is validated when the scenario loads
    (:func:`~mrac_analysis.experiments.variants_table.parse_variants_table`); a Design built from a
    document is validated again here.
    """
    experiments = design.document.get("experiments", {})
    raw = experiments.get("variants") if isinstance(experiments, Mapping) else None
    return parse_variants_table(raw)


def _default_options(design: Design, name: str, table: VariantsTable) -> dict[str, Any]:
    """Options for law ``name`` given by name only (the order of the module docstring)."""
    if name in table.options:
        return dict(table.options[name])
    if design.law.name == name:
        return design.law.settings()
    return LAWS[name].comparison_options(design)


def resolve_laws(design: Design, laws: Sequence[LawSpec] | None = None) -> tuple[AdaptiveLaw, ...]:
    """The laws of a comparison, built and validated.

    Parameters
    ----------
    design : Design
    laws : sequence, optional
        Each a law name (options from the scenario or the law's comparison options), a
        ``(name, options)`` pair or an :class:`~mrac_analysis.laws.AdaptiveLaw`. Default: the
        scenario's ``[experiments.variants] laws``, else
        :func:`~mrac_analysis.laws.default_laws`.

    Raises
    ------
    ScenarioError
        For an unknown law (with a did-you-mean), an invalid option (naming ``laws[i].<key>``) or
        a law listed twice.
    TypeError
        For an entry that is none of the three forms.
    """
    table = variants_table(design)
    if laws is None:
        laws = table.laws or default_laws()
    if isinstance(laws, (str, AdaptiveLaw)) or not isinstance(laws, Sequence):
        raise TypeError(
            f"laws: expected a list of law names, (name, options) pairs or AdaptiveLaw objects, "
            f"got {describe(laws)}"
        )
    if not laws:
        raise ScenarioError("laws: must list at least one adaptive law")
    built: list[AdaptiveLaw] = []
    for i, spec in enumerate(laws):
        key = f"laws[{i}]"
        if isinstance(spec, AdaptiveLaw):
            law = spec
        elif isinstance(spec, str):
            if spec not in LAWS:
                raise unknown_law(spec, key)
            source = f"{TABLE_KEY}.{spec}" if spec in table.options else f"{key} (default options)"
            law = build_law(spec, _default_options(design, spec, table), key=source)
        elif isinstance(spec, (tuple, list)) and len(spec) == 2 and isinstance(spec[0], str):
            law = build_law(spec[0], spec[1], key=key)
        else:
            raise TypeError(
                f"{key}: expected a law name, a (name, options) pair or an AdaptiveLaw, "
                f"got {describe(spec)}"
            )
        if law in built:
            raise ScenarioError(f"{key}: {law.describe()} is listed twice")
        built.append(law)
    return tuple(built)


def variant_design(design: Design, law: AdaptiveLaw) -> Design:
    """``design`` with its adaptive law replaced by ``law``, validated like a scenario file.

    The options of the design's own law are dropped and ``law``'s written in their place, so no
    option is left behind for a law it does not belong to.
    """
    document = copy.deepcopy(design.document)
    every_option = {option for cls in LAWS.values() for option in cls.options}
    adaptation = {k: v for k, v in document["adaptation"].items() if k not in every_option}
    adaptation["law"] = law.name
    adaptation.update(copy.deepcopy(law.settings()))
    document["adaptation"] = adaptation
    return design_from_document(document, origin=f"variant {law.describe()}")


POST_TRANSIENT_COLUMNS: tuple[str, ...] = (
    "late_rms_tracking_error",
    "late_max_tracking_error",
    "late_rms_control",
    "late_max_theta_hat_norm",
)
"""Metrics over the second half of a run (:func:`post_transient_metrics`): the peaks of the
first half are set by the initial condition and are the same for every law."""


def post_transient_metrics(trajectory: Any) -> dict[str, float]:
    """RMS and max ``||e||``, RMS ``u`` (control effort) and max ``||thetahat||`` over the recorded
    samples of the second half, ``t >= t_final / 2`` (of :data:`POST_TRANSIENT_COLUMNS`)."""
    t = trajectory.t
    late = t >= t[0] + 0.5 * (t[-1] - t[0])
    e = trajectory.tracking_error_norm[late]
    u = np.asarray(trajectory.u, dtype=float)[late]
    theta = np.linalg.norm(trajectory.estimates[late], axis=1)
    return {
        "late_rms_tracking_error": float(np.sqrt(np.mean(e**2))),
        "late_max_tracking_error": float(np.max(e)),
        "late_rms_control": float(np.sqrt(np.mean(u**2))),
        "late_max_theta_hat_norm": float(np.max(theta)),
    }


def variant_comparison(
    design: Design,
    laws: Sequence[LawSpec] | None = None,
    *,
    keep_trajectories: bool = True,
) -> RunTable:
    """Run ``design`` once per adaptive law (issue 4, lesson section 6.1).

    Parameters
    ----------
    design : Design
        The scenario; only ``[adaptation] law`` and the law's options change between runs (same
        plant, disturbances, noise, actuator, command, gain, integrator and horizon). Each law
        has its own compiled kernel; those not yet in the compile cache are built in parallel
        first (:func:`~mrac_analysis.simulation.precompile.precompile`).
    laws : sequence, optional
        Law names, ``(name, options)`` pairs or :class:`~mrac_analysis.laws.AdaptiveLaw` objects
        (see :func:`resolve_laws`). Default: the scenario's ``[experiments.variants] laws``, else
        :func:`~mrac_analysis.laws.default_laws`.
    keep_trajectories : bool, default True
        Keep each finished run's :class:`~mrac_analysis.simulation.Trajectory` in
        ``table.trajectories`` under its ``run`` label.

    Returns
    -------
    RunTable
        ``name = "variants"``; one row per law with ``experiment = "variants"``, ``run`` (the law
        with its options, ``"sigma(sigma=0.1)"``), ``law``, ``gamma`` (diagonal entries), ``dt``,
        :data:`~mrac_analysis.experiments.METRIC_COLUMNS` and ``status`` (a run that becomes
        non-finite is a row with its status, not an error). ``meta`` holds ``scenario``,
        ``scenario_hash``, ``t_final``, under ``laws`` each run's law name, options,
        guarantee and reference, and under ``post_transient`` each finished run's
        :func:`post_transient_metrics` (not columns: the comparison's CSV keeps its columns).

    Raises
    ------
    ScenarioError
        For an unknown law or invalid option (see :func:`resolve_laws`), or a law whose set
        excludes the initial estimate (projection).
    """
    resolved = resolve_laws(design, laws)
    variants = [variant_design(design, law) for law in resolved]
    # One kernel per law: those not in the compile cache build on all cores at once.
    precompile(variants).wait()
    rows: list[dict[str, Any]] = []
    trajectories: dict[str, Any] = {}
    described: dict[str, dict[str, Any]] = {}
    post: dict[str, dict[str, float]] = {}
    gamma = [float(v) for v in np.diag(design.gamma)]
    for law, variant in zip(resolved, variants, strict=True):
        label = law.describe()
        row, trajectory = run_design(
            variant,
            experiment="variants",
            run=label,
            law=law.name,
            gamma=gamma,
            dt=variant.simulation.dt,
        )
        rows.append(row)
        described[label] = {
            "law": law.name,
            "options": law.settings(),
            "guarantee": law.guarantee,
            "reference": law.reference,
        }
        if trajectory is not None:
            post[label] = post_transient_metrics(trajectory)
            if keep_trajectories:
                trajectories[label] = trajectory
    return RunTable(
        name="variants",
        columns=VARIANTS_COLUMNS,
        rows=tuple(rows),
        meta={
            "scenario": design.name,
            "scenario_hash": design.scenario_hash,
            "t_final": design.simulation.t_final,
            "laws": described,
            "post_transient": post,
        },
        trajectories=trajectories,
    )


def has_disturbance(design: Design) -> bool:
    """Whether ``design``'s plant carries a disturbance or residual of its own (``[uncertainty]``
    matched or unmatched terms, or measurement noise)."""
    uncertainty = design.uncertainty
    return (
        uncertainty.matched != 0
        or any(term != 0 for term in uncertainty.unmatched)
        or uncertainty.noise is not None
    )


def _scenario_option(value: Any, *, key: str, **_: Any) -> str:
    if not isinstance(value, str):
        raise ScenarioError(
            f"{key}: expected a built-in scenario name or a TOML path, got {describe(value)}"
        )
    as_text(value, key=key, max_length=MAX_PATH_LENGTH)
    return value


class VariantsStudy(Study):
    """Issue 4 as a study: the variant comparison's own keys and the report's ``scenario`` in
    ``[experiments.variants]``, one page.

    Where the laws are compared, first match wins:

    1. ``scenario`` when the table names one (the user asked for it);
    2. the scenario itself when its table sets the comparison up (``laws`` or per-law options);
    3. for the lesson, :data:`DEFAULT_VARIANTS_SCENARIO` (the lesson's plant with a disturbance);
    4. the scenario itself when it has disturbances of its own (:func:`has_disturbance`);
    5. the scenario with :data:`DEFAULT_DISTURBANCE` added as its matched disturbance.

    Each law has a kernel of its own.
    """

    name = "variants"
    title = "Robust adaptive-law variants"
    options = (Option(REPORT_KEY, None, _scenario_option, field="variants_scenario"),)
    pages = (Page("variants", title, "mrac_analysis.report.pages.variants:draw"),)

    def keys(self) -> tuple[str, ...]:
        return (REPORT_KEY, "laws", *LAWS)

    def fields(self) -> dict[str, Any]:
        return {**super().fields(), "variants_options": {}}

    def parse(self, table: Mapping[str, Any], **where: Any) -> dict[str, Any]:
        parse_variants_table(table)
        values = super().parse(table, **where)
        values["variants_options"] = {k: v for k, v in table.items() if k != REPORT_KEY}
        return values

    def prepare(self, design: Design, config: ExperimentsConfig) -> Design | None:
        """The scenario of the comparison, its laws built (None when the default scenario is
        not installed)."""
        variants = self._scenario(design, config)
        if variants is not None:
            resolve_laws(variants)
        return variants

    def _scenario(self, design: Design, config: ExperimentsConfig) -> Design | None:
        explicit = config.variants_scenario is not None
        if config.variants_options and not explicit:
            return design
        if not explicit and not is_lesson(design):
            if has_disturbance(design):
                return design
            return design_with(design, {"uncertainty.matched": DEFAULT_DISTURBANCE})
        name = config.variants_scenario or DEFAULT_VARIANTS_SCENARIO
        if name == design.name:
            if not explicit:
                return design
            document = copy.deepcopy(design.document)
            document["experiments"]["variants"].pop(REPORT_KEY, None)
            return design_from_document(document, origin=f"{design.name} (variants)")
        try:
            # Only this scenario's model and laws are used: its own [experiments] table, if it
            # has one, plays no part in the user's report and is not checked.
            return load_scenario(name)
        except ScenarioError:
            if explicit or name != DEFAULT_VARIANTS_SCENARIO:
                raise
            return None

    def designs(self, design: Design, config: ExperimentsConfig, prepared: Any) -> list[Design]:
        if prepared is None:
            return []
        return [variant_design(prepared, law) for law in resolve_laws(prepared)]

    def run(self, design: Design, config: ExperimentsConfig, context: StudyContext) -> RunTable:
        if context.prepared is None:
            raise LookupError(
                f"the built-in scenario {DEFAULT_VARIANTS_SCENARIO!r} is not installed"
            )
        if context.background is not None:
            context.background.wait_for(self.designs(design, config, context.prepared))
        return variant_comparison(context.prepared)

    def summary_design(self, design: Design, prepared: Any) -> Design:
        return design if prepared is None else prepared


VARIANTS = VariantsStudy()
"""The registered variants study."""
