"""A study defined here, registered with one call, runs in the report with no other file edited.

The study ("final error against the initial condition") runs the design from each initial plant
state of ``[experiments.initial_condition] states`` and has one page with a table of the runs. The
tests select it in a scenario's ``[experiments]`` table and with ``report --experiments``, and find
its page in the PDF and its rows in ``summary.csv``; the registry is restored after each test.
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

import mrac_analysis as ma
from mrac_analysis.cli import main
from mrac_analysis.exceptions import ScenarioError
from mrac_analysis.experiments import RunTable, Study, register_study, registered_studies
from mrac_analysis.experiments.registry import (
    ExperimentsConfig,
    Option,
    Page,
    StudyContext,
    unregister_study,
)
from mrac_analysis.experiments.runs import METRIC_COLUMNS, run_design
from mrac_analysis.report import build_report, summary_columns
from mrac_analysis.report.style import new_page, table
from mrac_analysis.scenario import design_with, scenario_text
from mrac_analysis.validation import as_vector

NAME = "initial_condition"
PAGE_TITLE = "Final error against the initial condition"
STATES = [[0.5, 0.0], [-0.5, 0.25]]
HORIZON = 2.0


def _states(value: Any, *, key: str, **_: Any) -> tuple[tuple[float, ...], ...]:
    if not isinstance(value, list) or not value:
        raise ScenarioError(f"{key}: expected a non-empty list of initial states")
    return tuple(tuple(as_vector(v, key=f"{key}[{i}]").tolist()) for i, v in enumerate(value))


def _label(state: tuple[float, ...]) -> str:
    return "x(0) = [" + ", ".join(f"{v:g}" for v in state) + "]"


def _draw(run_table: RunTable, results: Any) -> Any:
    figure = new_page(NAME, f"{len(run_table)} runs of {results.design.name}")
    cells = [
        [str(row["run"]), f"{row['final_tracking_error']:.4g}", str(row["status"])]
        for row in run_table.rows
    ]
    table(
        figure,
        (0.05, 0.85, 0.6),
        ["run", "final ||e||", "status"],
        cells,
        col_widths=[0.4, 0.3, 0.3],
    )
    return figure


class InitialConditionStudy(Study):
    name = NAME
    title = PAGE_TITLE
    options = (Option("states", ((1.0, 0.0),), _states),)
    pages = (Page(NAME, PAGE_TITLE, _draw),)
    summary_columns = ("initial_state",)

    def run(self, design: ma.Design, config: ExperimentsConfig, context: StudyContext) -> RunTable:
        rows = [
            run_design(
                design_with(design, {"plant.initial_state": list(state)}),
                experiment=NAME,
                run=_label(state),
                initial_state=list(state),
            )[0]
            for state in config.states
        ]
        columns = ("experiment", "run", "initial_state", *METRIC_COLUMNS, "status")
        return RunTable(name=NAME, columns=columns, rows=tuple(rows))


@pytest.fixture
def registered() -> Iterator[Study]:
    before = registered_studies()
    study = register_study(InitialConditionStudy())  # the one line a new study needs
    try:
        yield study
    finally:
        unregister_study(NAME)
        assert registered_studies() == before


def _scenario(tmp_path: Path, experiments: str) -> Path:
    text, _ = scenario_text("lesson-18-2")
    assert "t_final = 20.0" in text
    path = tmp_path / "plugin.toml"
    path.write_text(text.replace("t_final = 20.0", f"t_final = {HORIZON}") + experiments)
    return path


def _pdf_text(path: Path) -> list[str]:
    reader = pytest.importorskip("pypdf").PdfReader(str(path))
    return [page.extract_text() or "" for page in reader.pages]


def _summary(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    with path.open(newline="") as handle:
        reader = csv.DictReader(handle)
        return list(reader.fieldnames or []), list(reader)


def _check_rows(out: Path, design: ma.Design) -> None:
    """The study's rows in summary.csv: one per state, numbers of a plain ``simulate`` from
    that state (the same floats printed with 15 digits)."""
    columns, rows = _summary(out / "summary.csv")
    assert columns[-1] == "initial_state" and "initial_state" in summary_columns()
    ours = [row for row in rows if row["experiment"] == NAME]
    assert [row["run"] for row in ours] == [_label(tuple(s)) for s in STATES]
    for row, state in zip(ours, STATES, strict=True):
        assert row["initial_state"] == " ".join(f"{v:.15g}" for v in state)
        alone = ma.simulate(design_with(design, {"plant.initial_state": state})).metrics()
        assert math.isclose(float(row["final_tracking_error"]), alone.final_tracking_error)
        assert row["status"] == "ok" and row["law"] == "gradient" and row["gamma"] == "8 8"
    assert [row["experiment"] for row in rows] == ["nominal", NAME, NAME]


def test_a_study_from_a_test_module_runs_in_the_report(registered: Study, tmp_path: Path) -> None:
    states = ", ".join(f"[{a}, {b}]" for a, b in STATES)
    scenario = _scenario(
        tmp_path, f'\n[experiments]\nrun = ["{NAME}"]\n[experiments.{NAME}]\nstates = [{states}]\n'
    )
    design = ma.load_scenario(scenario)
    result = build_report(design, tmp_path / "out")
    assert result.pages == (
        "Model-reference adaptive control report",
        "Certificates",
        "Tracking",
        "Parameters",
        "Tracking against parameter convergence",
        PAGE_TITLE,
    )
    pages = _pdf_text(tmp_path / "out" / "report.pdf")
    assert PAGE_TITLE in pages[-1] and _label(tuple(STATES[1])) in pages[-1]
    assert PAGE_TITLE in pages[0]  # the title page's list of pages
    _check_rows(tmp_path / "out", design)


def test_the_cli_selects_a_registered_study(registered: Study, tmp_path: Path) -> None:
    states = ", ".join(f"[{a}, {b}]" for a, b in STATES)
    scenario = _scenario(tmp_path, f"\n[experiments.{NAME}]\nstates = [{states}]\n")
    out = tmp_path / "out"
    assert main(["report", str(scenario), "--out", str(out), "--quiet", "--experiments", NAME]) == 0
    assert PAGE_TITLE in _pdf_text(out / "report.pdf")[-1]
    _check_rows(out, ma.load_scenario(scenario))


def test_unknown_studies_and_keys_name_the_registered_ones(
    registered: Study, tmp_path: Path
) -> None:
    scenario = _scenario(tmp_path, '\n[experiments]\nrun = ["initial_conditon"]\n')
    listed = ", ".join(study.name for study in registered_studies())
    assert listed.endswith(f"companion, concurrent_learning, margins, {NAME}")  # built-ins first
    message = (
        rf"experiments\.run\[0\]: unknown experiment 'initial_conditon'; "
        rf"did you mean '{NAME}'\? \(experiments: {re.escape(listed)}\)"
    )
    with pytest.raises(ScenarioError, match=message):
        ma.load_scenario(scenario)
    scenario = _scenario(tmp_path, f"\n[experiments.{NAME}]\nstatez = []\n")
    with pytest.raises(ScenarioError, match=rf"experiments\.{NAME}\.statez.*'states'"):
        ma.load_scenario(scenario)
    scenario = _scenario(tmp_path, f"\n[experiments.{NAME}]\nstates = []\n")
    with pytest.raises(ScenarioError, match=rf"experiments\.{NAME}\.states: expected"):
        ma.load_scenario(scenario)


def test_without_the_registration_the_study_is_unknown(tmp_path: Path) -> None:
    assert NAME not in [study.name for study in registered_studies()]
    scenario = _scenario(tmp_path, f'\n[experiments]\nrun = ["{NAME}"]\n')
    with pytest.raises(ScenarioError, match=rf"experiments\.run\[0\]: unknown experiment '{NAME}'"):
        ma.load_scenario(scenario)
    with pytest.raises(ValueError, match="already registered"):
        register_study(registered_studies()[1])


class NoFigureStudy(InitialConditionStudy):
    name = "no_figure"
    pages = (Page("no_figure", "A page that draws nothing", lambda table, results: None),)


def test_a_page_that_draws_no_figure_is_named(tmp_path: Path) -> None:
    register_study(NoFigureStudy())
    try:
        scenario = _scenario(tmp_path, '\n[experiments]\nrun = ["no_figure"]\n')
        design = ma.load_scenario(scenario)
        with pytest.raises(TypeError, match=r"study 'no_figure', page 'no_figure': .*NoneType"):
            build_report(design, tmp_path / "out")
        assert not (tmp_path / "out" / "report.pdf").exists()
    finally:
        unregister_study("no_figure")
