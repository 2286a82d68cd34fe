"""Run what the report renders: the nominal simulation, its certificates and every selected
study of the registry (:mod:`mrac_analysis.experiments.registry`), in registry order.

The report computes nothing of its own: :class:`ReportResults` holds what the library returned.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..certificates import CertificateSet, certify
from ..certificates.bundle import software_versions
from ..control_process import ControlProcess
from ..design import Design
from ..exceptions import MRACError, ScenarioError
from ..experiments.config import experiments_config, select_experiments
from ..experiments.registry import ExperimentsConfig, Study, StudyContext, registered_studies
from ..experiments.runs import design_labels
from ..experiments.table import RunTable
from ..simulation import Trajectory, simulate
from ..simulation.precompile import precompile
from .progress import Progress
from .tables import summary_table

__all__ = ["ReportResults", "experiments_for", "run_experiments", "selected_studies"]


@dataclass(frozen=True)
class ReportResults:
    """Everything the report renders: computed by the library, not by the report.

    Attributes
    ----------
    design : Design
    config : ExperimentsConfig
    nominal : Trajectory
        The nominal run (``trajectory.csv``).
    certificates : CertificateSet
        ``certify(design, trajectory=nominal)`` (``certificates.json``).
    tables : dict of str to RunTable
        The studies' tables by study name, in registry order (``"nominal"`` first).
    unavailable : dict of str to str
        Selected studies that produced no table, with the reason.
    prepared : dict of str to Any
        What each selected study's :meth:`~mrac_analysis.experiments.registry.Study.prepare`
        returned (the variants study: the design it compared on, or None).
    versions : dict of str to str
        Software versions.
    timings : dict of str to float
        Wall time of each stage in seconds.
    """

    design: Design
    config: ExperimentsConfig
    nominal: Trajectory
    certificates: CertificateSet
    tables: Mapping[str, RunTable]
    unavailable: Mapping[str, str]
    prepared: Mapping[str, Any]
    versions: Mapping[str, str]
    timings: Mapping[str, float] = field(default_factory=dict)

    @property
    def nominal_row(self) -> Mapping[str, Any]:
        """The nominal run's summary row (its metrics and the PE ``alpha``)."""
        return self.tables["nominal"].rows[0]

    def summary(self) -> RunTable:
        """``summary.csv``: every study's rows, in registry order (the nominal row first)."""
        studies = [study for study in registered_studies() if study.name in self.tables]
        parts = [(study.name, self.tables[study.name]) for study in studies]
        defaults = {
            study.name: design_labels(
                study.summary_design(self.design, self.prepared.get(study.name))
            )
            for study in studies
        }
        return summary_table(parts, defaults=defaults)

    @property
    def failed_runs(self) -> tuple[str, ...]:
        """``"experiment/run: status"`` of every run that did not finish, except those whose
        divergence is the study's result (:attr:`run_results`)."""
        return tuple(
            f"{name}/{row.get('run')}: {row.get('status')}"
            for name, table in self.tables.items()
            for row in table.rows
            if row.get("status") != "ok" and str(row.get("run")) not in _results(table)
        )

    @property
    def run_results(self) -> tuple[str, ...]:
        """``"experiment/run: sentence"`` of the runs whose divergence a study expects and
        reports as its result (a table's ``meta["results"]``: the sample-period study's sampled
        runs beyond the stability limit)."""
        return tuple(
            f"{name}/{run}: {sentence}"
            for name, table in self.tables.items()
            for run, sentence in _results(table).items()
        )


def _results(table: RunTable) -> Mapping[str, str]:
    results = table.meta.get("results", {})
    return results if isinstance(results, Mapping) else {}


def run_experiments(
    design: Design,
    *,
    experiments: Sequence[str] | ExperimentsConfig | None = None,
    progress: Progress | None = None,
    extra_steps: int = 0,
    control: ControlProcess | None = None,
) -> ReportResults:
    """Run the nominal simulation, the certificates and the selected experiments.

    Parameters
    ----------
    design : Design
    experiments : sequence of str or ExperimentsConfig, optional
        Experiment names (overriding the scenario's ``[experiments] run``, other settings still
        from the scenario) or a full configuration. Default: the scenario's ``[experiments]``.
    progress : callable, optional
        ``progress(label, done, total)`` before each step.
    extra_steps : int
        Steps the caller will report after these (rendering), for the progress total.
    control : ControlProcess, optional
        Where python-control is called (the Lyapunov cross-check, the ideal loop's margins):
        the caller's worker, started earlier (``mrac-analysis report`` starts one first);
        default one started here. The results are the same either way.

    Raises
    ------
    NonFiniteSimulationError
        If the nominal run fails: there is nothing to report.
    ScenarioError
        For an invalid ``[experiments]`` table or experiment name.
    """
    # python-control (1.5 s of one core to import) in another process from the start, for the
    # Lyapunov certificate's control.lyap and the ideal loop's stability margins: this process
    # never imports it.
    if control is not None:
        return _run_experiments(design, experiments, progress, extra_steps, control)
    with ControlProcess() as started:
        return _run_experiments(design, experiments, progress, extra_steps, started)


def _run_experiments(
    design: Design,
    experiments: Sequence[str] | ExperimentsConfig | None,
    progress: Progress | None,
    extra_steps: int,
    control: ControlProcess,
) -> ReportResults:
    config = experiments_for(design, experiments)
    studies = selected_studies(config)
    stepped = [study for study in studies if not study.always]
    total = 2 + len(stepped) + extra_steps
    done = 0
    timings: dict[str, float] = {}

    def step(label: str) -> None:
        if progress is not None:
            progress(label, done, total)

    prepared = {study.name: study.prepare(design, config) for study in studies}
    # The kernels of the later studies compile in other processes while this one runs the
    # nominal run and the first studies (a first report needs eight kernels, ~3 s each).
    later = [d for study in studies for d in study.designs(design, config, prepared[study.name])]
    background = precompile(later, compiled_here=[design])  # the nominal run compiles here
    with background:  # a failure stops the workers; success waits for them
        step("nominal run")
        start = time.perf_counter()
        nominal = simulate(design)
        timings["nominal"] = time.perf_counter() - start
        done += 1
        step("certificates")
        start = time.perf_counter()
        certificates = certify(design, trajectory=nominal, control_process=control)
        timings["certificates"] = time.perf_counter() - start
        done += 1

        tables: dict[str, RunTable] = {}
        unavailable: dict[str, str] = {}
        for study in studies:
            context = StudyContext(
                nominal=nominal,
                certificates=certificates,
                prepared=prepared[study.name],
                background=background,
                control=control,
            )
            if study.always:  # the report's own basis: its failure is the report's
                tables[study.name] = study.run(design, config, context)
                continue
            step(study.label)
            start = time.perf_counter()
            # No ImportError here: a broken module of the package is an error, and an optional
            # third-party package fails with its install command (``_optional.optional_import``).
            try:
                tables[study.name] = study.run(design, config, context)
            except ScenarioError as exc:
                # Settings validated above; what is left is a study that does not fit this
                # scenario (e.g. steps that do not divide t_final): a page saying why.
                unavailable[study.name] = f"the study does not apply to this scenario: {exc}"
            except (MRACError, LookupError, ValueError, ArithmeticError) as exc:
                unavailable[study.name] = f"{type(exc).__name__}: {exc}"
            timings[study.name] = time.perf_counter() - start
            done += 1
    return ReportResults(
        design=design,
        config=config,
        nominal=nominal,
        certificates=certificates,
        tables=tables,
        unavailable=unavailable,
        prepared=prepared,
        versions=software_versions(),
        timings=timings,
    )


def experiments_for(
    design: Design, experiments: Sequence[str] | ExperimentsConfig | None
) -> ExperimentsConfig:
    """The configuration a report of ``design`` runs: ``experiments`` as given, or names
    selected from the scenario's ``[experiments]`` table, or that table itself."""
    if isinstance(experiments, ExperimentsConfig):
        select_experiments(list(experiments.run), key="experiments")  # names must be known
        return experiments
    config = experiments_config(design)
    if experiments is None:
        return config
    return config.replace(run=select_experiments(list(experiments), key="experiments"))


def selected_studies(config: ExperimentsConfig) -> list[Study]:
    """The studies a report of ``config`` runs, in registry order (those that always run too)."""
    return [study for study in registered_studies() if study.always or study.name in config.run]
