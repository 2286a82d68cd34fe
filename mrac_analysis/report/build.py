"""The report as one call: run the experiments, render the pages, write every file atomically.

:func:`build_report`::

    from mrac_analysis import load_scenario
    from mrac_analysis.report import build_report
    result = build_report(load_scenario(), "reports/lesson-18-2")
    print(result)                         # what was written where

It runs the nominal simulation, the certificates and the studies selected by the scenario's
``[experiments]`` table (:func:`~mrac_analysis.report.results.run_experiments`), then renders
each selected study's pages, in registry order, after the title page — the report computes
nothing of its own. The files are installed in one rename (:mod:`mrac_analysis.report.staging`
describes the directory's layout and lock).
"""

from __future__ import annotations

import importlib
import json
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..control_process import ControlProcess
from ..design import Design
from ..experiments.config import left_out
from ..experiments.registry import ExperimentsConfig, Page, is_lesson
from ..experiments.table import RunTable
from ..io import directory_for_name, write_text_atomically
from .describe import run_description
from .pages.title import title_page
from .pdf import pdf_metadata, write_pdf
from .progress import Progress, TerminalProgress
from .results import ReportResults, experiments_for, run_experiments, selected_studies
from .staging import (
    REPORT_FILES,
    check_directory,
    current_version,
    locked,
    new_version,
    remove_if_empty,
    remove_stale,
    report_contents,
    switch,
    users_error,
)
from .style import REPORT_TITLE, unavailable_page

__all__ = [
    "REPORT_FILES",
    "ReportResult",
    "ReportResults",
    "build_report",
    "report_contents",
    "report_pages",
    "run_experiments",
]


@dataclass(frozen=True)
class ReportResult:
    """What :func:`build_report` wrote.

    Attributes
    ----------
    out_dir : Path
    files : dict of str to Path
        ``report.pdf``, ``trajectory.csv``, ``summary.csv``, ``certificates.json``.
    pages : tuple of str
        Titles of the PDF's pages, in order.
    results : ReportResults
        What was rendered.
    summary : RunTable
        The rows of ``summary.csv``.
    timings : dict of str to float
        Wall time per stage (seconds), including rendering and writing.
    """

    out_dir: Path
    files: Mapping[str, Path]
    pages: tuple[str, ...]
    results: ReportResults
    summary: RunTable
    timings: Mapping[str, float]

    @property
    def failed_runs(self) -> tuple[str, ...]:
        """Runs marked failed in ``summary.csv`` and the PDF."""
        return self.results.failed_runs

    def __str__(self) -> str:
        descriptions = {
            "report.pdf": f"{len(self.pages)} pages",
            "trajectory.csv": f"nominal run, {len(self.results.nominal)} samples",
            "summary.csv": f"{len(self.summary)} runs",
            "certificates.json": "same content as certify --json",
        }
        lines = [f"Wrote the report of {self.results.design.name} to {self.out_dir}/:"]
        lines += [f"  {name:<18} {descriptions.get(name, '')}" for name in self.files]
        for result in self.results.run_results:
            lines.append(f"  result: {result}")
        for failed in self.failed_runs:
            lines.append(f"  failed run: {failed}")
        for name, reason in self.results.unavailable.items():
            lines.append(f"  not available: {name}: {reason}")
        return "\n".join(lines)


def _drawing(page: Page) -> Callable[[RunTable, ReportResults], Any]:
    """The page's drawing function (a ``"module:function"`` name is imported now)."""
    if callable(page.draw):
        return page.draw
    module, _, name = page.draw.partition(":")
    function: Callable[[RunTable, ReportResults], Any] = getattr(
        importlib.import_module(module), name
    )
    return function


def _page_maker(page: Page, study_name: str, results: ReportResults) -> Callable[[], Any]:
    table = results.tables.get(study_name)
    if table is None:
        reason = results.unavailable.get(study_name, "the experiment was not run")
        lesson = is_lesson(results.design)
        ran = run_description(results.design)
        return lambda: unavailable_page(page.key, reason, lesson=lesson, ran=ran)
    draw = _drawing(page)

    def make() -> Any:
        from matplotlib.figure import Figure

        figure = draw(table, results)
        if not isinstance(figure, Figure):
            raise TypeError(
                f"study {study_name!r}, page {page.key!r}: its draw function returned "
                f"{type(figure).__name__}, not a matplotlib Figure"
            )
        return figure

    return make


def report_pages(results: ReportResults) -> list[tuple[str, Callable[[], Any]]]:
    """``(title, make_figure)`` for every page, in order (figures are drawn lazily): the title
    page, then the pages of every selected study, in registry order."""
    lesson = is_lesson(results.design)
    pages = [
        (page.title_for(lesson), _page_maker(page, study.name, results))
        for study in selected_studies(results.config)
        for page in study.pages
    ]
    titles = [REPORT_TITLE, *(title for title, _ in pages)]

    def title() -> Any:
        return title_page(
            results.design,
            results.certificates,
            results.versions,
            experiments=results.config.run,
            pages=titles,
            left_out={
                name: reason
                for name, reason in left_out(results.design, results.config).items()
                if name not in results.config.run
            },
            ran=run_description(results.design),
        )

    return [(REPORT_TITLE, title), *pages]


def build_report(
    design: Design,
    out_dir: str | os.PathLike[str] | None = None,
    *,
    experiments: Sequence[str] | ExperimentsConfig | None = None,
    quiet: bool = True,
    progress: Progress | None = None,
    control: ControlProcess | None = None,
) -> ReportResult:
    """Write ``report.pdf``, ``trajectory.csv``, ``summary.csv`` and ``certificates.json``.

    Parameters
    ----------
    design : Design
        The scenario to report on (the lesson scenario gives the lesson report).
    out_dir : path, optional
        Directory to write into (created if needed); default ``reports/<design name>``
        (:func:`~mrac_analysis.io.directory_for_name`: a name that is not one plain directory
        name is refused). The four names in it are links into a version directory
        (``.current/``), and the new report replaces the previous one in a single rename once
        every new file is complete.
    experiments : sequence of str or ExperimentsConfig, optional
        Which experiments to run (see :func:`run_experiments`); default: the scenario's
        ``[experiments]`` table, which defaults to all of them.
    quiet : bool, default True
        When False and ``progress`` is None, show a progress bar on stderr if it is a terminal.
    progress : callable, optional
        ``progress(label, done, total)`` before each step (experiments, pages, writing).
    control : ControlProcess, optional
        The caller's python-control worker (see :func:`run_experiments`).

    Returns
    -------
    ReportResult

    Raises
    ------
    NonFiniteSimulationError
        The nominal run failed; nothing is written.
    ScenarioError
        Invalid ``[experiments]`` settings, or no ``out_dir`` and a name that cannot be a
        directory name; nothing is written.
    OSError
        ``out_dir`` cannot be created or written (``NotADirectoryError``, ``PermissionError``,
        ...; ``filename`` names ``out_dir`` or the report file at fault). Checked before the
        experiments run where it can be (a read-only directory), else after (a full disk),
        leaving the previous report in either case.
    """
    out = Path(out_dir) if out_dir is not None else directory_for_name(design.name)
    check_directory(out)
    if progress is None and not quiet:
        with TerminalProgress() as bar:
            return build_report(design, out, experiments=experiments, progress=bar, control=control)
    config = experiments_for(design, experiments)
    studies = selected_studies(config)
    n_pages = 1 + sum(len(study.pages) for study in studies)
    created = not out.exists()
    with locked(out):
        remove_stale(out)
        staging = new_version(out)
        try:
            results = run_experiments(
                design,
                experiments=config,
                progress=progress,
                extra_steps=n_pages + 1,
                control=control,
            )
            done = 2 + len([study for study in studies if not study.always])
            total = done + n_pages + 1
            timings = dict(results.timings)

            pages = report_pages(results)
            labels = iter([f"page: {title}" for title, _ in pages[1:]])

            def on_page(title: str) -> None:
                nonlocal done
                done += 1
                if progress is not None:
                    progress(next(labels, "writing files"), done, total)

            if progress is not None:
                progress(f"page: {pages[0][0]}", done, total)
            start = time.perf_counter()
            titles = write_pdf(
                staging / "report.pdf",
                pages,
                metadata=pdf_metadata(
                    f"MRAC report: {design.name}",
                    design.title or design.name,
                    f"mrac-analysis; scenario hash {design.scenario_hash}",
                ),
                footer=(
                    f"mrac-analysis report · {design.name} · scenario {design.scenario_hash[:12]}"
                ),
                on_page=on_page,
            )
            timings["pdf"] = time.perf_counter() - start
            start = time.perf_counter()
            summary = results.summary()
            results.nominal.to_csv(staging / "trajectory.csv")
            summary.to_csv(staging / "summary.csv")
            document = json.dumps(results.certificates.to_dict(), indent=2, allow_nan=False)
            write_text_atomically(staging / "certificates.json", document + "\n")
            switch(out, staging)
            files = {name: out / name for name in REPORT_FILES}
            timings["write"] = time.perf_counter() - start
            if progress is not None:
                progress("done", total, total)
        except OSError as exc:
            raise users_error(exc, out) from exc
        finally:
            # What decides is what .current shows, not how far this code got: an interrupt
            # just after the switch must not delete the report it installed.
            installed = current_version(out) == staging.name
            remove_stale(out)  # the staging unless installed, or a half-adopted old report
            if not installed and created:
                remove_if_empty(out)
    return ReportResult(
        out_dir=out,
        files=files,
        pages=tuple(titles),
        results=results,
        summary=summary,
        timings=timings,
    )
