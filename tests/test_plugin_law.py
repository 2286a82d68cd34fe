"""The plug-in proof: a law defined here, registered with one call, runs through ``simulate``,
``variants`` (the function and the command) and ``report`` without any other file changing.

The law reuses the gradient law's numba function object (``update = Gradient.update``) under its
own name and metadata, so its numbers must be the gradient law's to the last bit: the gradient
runs come through the built-in registration, independent of the path under test. The registry is
restored after every test.
"""

from __future__ import annotations

import copy
import csv
from collections.abc import Iterator
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import pytest
import sympy

import mrac_analysis as ma
from mrac_analysis.cli import main
from mrac_analysis.exceptions import ScenarioError
from mrac_analysis.experiments import variant_comparison
from mrac_analysis.experiments.variants import resolve_laws
from mrac_analysis.laws import (
    LAWS,
    AdaptiveLaw,
    Gradient,
    LawSymbols,
    Option,
    default_laws,
    register_law,
)
from mrac_analysis.report import build_report
from mrac_analysis.scenario import design_with

NAME = "plugin-gradient"


class PluginGradient(AdaptiveLaw):
    """The gradient law under another name, with one option of its own (ignored by the update)."""

    name = NAME
    option_specs = (Option("label_gain", "a number that only shows in the label", default=1.0),)
    guarantee = "As the gradient law (test law)."
    reference = "tests/test_plugin_law.py"
    comparison = MappingProxyType({"label_gain": 2.0})
    update = Gradient.update

    label_gain: float

    @classmethod
    def gradient_options(cls, n_parameters: int) -> tuple[dict[str, Any], ...]:
        return ({}, {"label_gain": 0.5})

    def rate(self, s: LawSymbols) -> sympy.Matrix:
        return s.gradient()


@pytest.fixture
def registered() -> Iterator[type[AdaptiveLaw]]:
    saved = dict(LAWS)
    try:
        yield register_law(PluginGradient)
    finally:
        LAWS.clear()
        LAWS.update(saved)


@pytest.fixture(scope="module")
def short(lesson: ma.Design) -> ma.Design:
    return design_with(lesson, {"simulation.t_final": 5.0})


@pytest.fixture(scope="module")
def gradient_run(short: ma.Design) -> ma.Trajectory:
    return ma.simulate(short)


def test_the_registry_is_restored() -> None:
    assert NAME not in LAWS
    assert list(LAWS) == [
        "gradient",
        "projection",
        "sigma",
        "e-mod",
        "dead-zone",
        "normalized",
        "mit",
        "concurrent-learning",
    ]
    # The comparison of issue 4 (normalized has no Lyapunov guarantee in direct MRAC).
    assert default_laws() == ("gradient", "projection", "sigma", "e-mod", "dead-zone")


def test_registration_makes_the_law_a_scenario_law(registered, short) -> None:
    assert LAWS[NAME] is PluginGradient
    assert default_laws()[-1] == NAME
    design = design_with(short, {"adaptation.law": NAME, "adaptation.label_gain": 3.0})
    assert design.law.describe() == f"{NAME}(label_gain=3.0)"
    with pytest.raises(ScenarioError, match=rf"adaptation\.label_gain: must be >= 0 .*'{NAME}'"):
        design_with(short, {"adaptation.law": NAME, "adaptation.label_gain": -1.0})
    with pytest.raises(ScenarioError, match=r"adaptation\.label_gain: not an option of law"):
        design_with(short, {"adaptation.label_gain": 3.0})  # the lesson's gradient law


def test_simulate_runs_the_registered_law(registered, short, gradient_run) -> None:
    run = ma.simulate(design_with(short, {"adaptation.law": NAME}))
    assert run.law == NAME
    np.testing.assert_array_equal(run.table(), gradient_run.table())
    np.testing.assert_array_equal(run.u_command, gradient_run.u_command)


def test_variants_function_compares_the_registered_law(registered, short) -> None:
    assert NAME in [law.name for law in resolve_laws(short)]  # in the default comparison
    table = variant_comparison(short, ["gradient", NAME], keep_trajectories=False)
    rows = {row["law"]: row for row in table.rows}
    assert rows[NAME]["run"] == f"{NAME}(label_gain=2.0)"  # its own comparison options
    assert table.meta["laws"][rows[NAME]["run"]]["guarantee"] == PluginGradient.guarantee
    metrics = [c for c in table.columns if c not in ("experiment", "run", "law")]
    assert {c: rows[NAME][c] for c in metrics} == {c: rows["gradient"][c] for c in metrics}


def test_variants_command_compares_the_registered_law(registered, tmp_path, capsys) -> None:
    out_csv = tmp_path / "variants.csv"
    code = main(["variants", "lesson-18-2", "--laws", "gradient", NAME, "--out", str(out_csv)])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert f"{NAME}(label_gain=2.0)" in out
    with out_csv.open(newline="") as handle:
        laws = [row["law"] for row in csv.DictReader(handle)]
    assert laws == ["gradient", NAME]


@pytest.mark.slow
def test_report_runs_the_registered_law(registered, short, tmp_path) -> None:
    document = copy.deepcopy(short.document)
    document["adaptation"]["law"] = NAME
    document["experiments"] = {"run": ["nominal", "variants"], "variants": {"laws": [NAME]}}
    design = ma.load_scenario(document)
    result = build_report(design, tmp_path / "report")
    variants = result.results.tables["variants"]
    # The scenario's own law, with its own (here: no) options.
    assert [row["run"] for row in variants.rows] == [NAME]
    assert "Robust adaptive-law variants" in result.pages
    summary = Path(result.files["summary.csv"]).read_text()
    assert NAME in summary
    nominal = result.results.nominal
    assert nominal.law == NAME


def _variant(**change: Any) -> type[AdaptiveLaw]:
    """:class:`PluginGradient`'s body with ``change`` (a value of None drops the member)."""
    body = {k: v for k, v in vars(PluginGradient).items() if not k.startswith("_")}
    body.update(change)
    return type("Incomplete", (AdaptiveLaw,), {k: v for k, v in body.items() if v is not None})


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"guarantee": ""}, "guarantee must say something"),
        ({"name": ""}, "name must be a non-empty string"),
        ({"update": staticmethod(lambda *a: None)}, "module-level function"),
        ({"comparison": {"label_gain": -1.0}}, "must be >= 0"),
        ({"rate": None}, "implement rate"),
    ],
)
def test_an_incomplete_law_is_refused(change: dict[str, Any], message: str) -> None:
    before = dict(LAWS)
    with pytest.raises((TypeError, ScenarioError), match=message):
        register_law(_variant(**change))
    assert before == LAWS


def test_a_name_is_registered_once(registered) -> None:
    clone = type("Clone", (PluginGradient,), {})
    with pytest.raises(ValueError, match=f"law '{NAME}' is already registered"):
        register_law(clone)
    assert register_law(PluginGradient) is PluginGradient  # the same class again is a no-op
