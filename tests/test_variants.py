"""The robust-variants comparison (issue 4): every registered law through the same closed-loop
tests, the drift ordering of the shipped scenario, the comparison's inputs, and the command.

Every law-parametrized test picks up a newly registered law automatically, with the options the
law declares: its comparison options (or the robust-variants scenario's) for the closed-loop runs
and :meth:`~mrac_analysis.laws.AdaptiveLaw.gradient_options` for the reduction to the gradient
law. All runs use the robust-variants model (its matched disturbance makes the laws differ), one
compiled kernel per law.
"""

from __future__ import annotations

import copy
import math
import re
from typing import Any

import numpy as np
import pytest

import mrac_analysis as ma
from mrac_analysis.cli import main
from mrac_analysis.exceptions import ScenarioError
from mrac_analysis.experiments import METRIC_COLUMNS, variant_comparison
from mrac_analysis.experiments.variants import (
    VARIANTS_COLUMNS,
    resolve_laws,
    variant_design,
    variants_table,
)
from mrac_analysis.laws import LAWS, default_laws, law_from_options
from mrac_analysis.scenario import BUILTIN_SCENARIOS, design_with, scenario_text

# The laws of the lesson's (known-gain) form; the direct-only MIT rule is compared on a direct
# scenario in tests/test_direct_mrac.py.
LAW_NAMES = [name for name, cls in LAWS.items() if not cls.direct_only]

BOUNDED = ("projection", "sigma", "e-mod", "dead-zone")
"""Laws whose guarantee bounds the estimate under a bounded disturbance (docs/laws.md)."""


@pytest.fixture(scope="session")
def robust() -> ma.Design:
    return ma.load_scenario("robust-variants")


@pytest.fixture(scope="session")
def robust_short(robust: ma.Design) -> ma.Design:
    """The same model over 40 s with 0.1 s records: cheap closed-loop runs for every law."""
    return design_with(robust, {"simulation.t_final": 40.0})


@pytest.fixture(scope="session")
def drift_table(robust: ma.Design) -> ma.experiments.RunTable:
    """The shipped comparison over the full 400 s horizon (about 0.3 s per law once compiled)."""
    return variant_comparison(robust)


@pytest.fixture(scope="session")
def short_table(robust_short: ma.Design) -> ma.experiments.RunTable:
    """Every registered law, with the scenario's options or else its own comparison options."""
    return variant_comparison(robust_short, LAW_NAMES)


def row_of(table: ma.experiments.RunTable, law: str) -> dict[str, Any]:
    (row,) = [r for r in table.rows if r["law"] == law]
    return dict(row)


# --- every registered law ------------------------------------------------------------------------


@pytest.mark.parametrize("name", LAW_NAMES)
def test_every_law_runs_finite_through_the_comparison(short_table, name: str) -> None:
    row = row_of(short_table, name)
    assert row["status"] == "ok"
    assert all(math.isfinite(row[c]) for c in METRIC_COLUMNS)
    run = short_table.trajectories[row["run"]]
    assert np.all(np.isfinite(run.table()))
    assert run.law == row["run"]


@pytest.mark.parametrize("name", LAW_NAMES)
def test_reduces_to_gradient_when_its_modification_is_zero(
    short_table, robust_short, name: str
) -> None:
    """Whole trajectories, bit for bit: each law's update with the modification off performs the
    gradient law's floating-point operations (``tests/test_laws.py`` checks the functions to the
    last bit), and the closed loop around it is the same code, so any difference is a bug."""
    zero_options = LAWS[name].gradient_options(robust_short.plant.n_parameters)
    if not zero_options:
        pytest.skip(f"law {name!r} declares no options under which it is the gradient law")
    gradient = short_table.trajectories["gradient"]
    for options in zero_options:
        law = law_from_options(name, options)
        run = ma.simulate(variant_design(robust_short, law))
        np.testing.assert_array_equal(run.table(), gradient.table(), err_msg=law.describe())
        np.testing.assert_array_equal(run.u_command, gradient.u_command)
        assert run.metrics() == gradient.metrics()


def test_the_modifications_change_the_run(short_table) -> None:
    """With their options on, the robust laws do differ from gradient (the tests above bite)."""
    gradient = short_table.trajectories["gradient"].theta_hat
    for name in BOUNDED:
        other = short_table.trajectories[row_of(short_table, name)["run"]].theta_hat
        assert np.max(np.abs(other - gradient)) > 0.1, name


def test_projection_respects_its_bound_in_the_comparison(drift_table) -> None:
    row = row_of(drift_table, "projection")
    assert row["max_theta_hat_norm"] <= 2.0
    assert row["max_theta_hat_norm"] > 1.99


# --- the drift example ---------------------------------------------------------------------------


def test_robust_variants_is_a_builtin_with_its_own_law_options(robust) -> None:
    assert "robust-variants" in BUILTIN_SCENARIOS
    assert not robust.uncertainty.is_ideal
    table = variants_table(robust)
    assert table.laws == default_laws()
    assert dict(table.options["projection"]) == {"bound": 2.0}
    assert [law.describe() for law in resolve_laws(robust)] == [
        "gradient",
        "projection(bound=2.0)",
        "sigma(sigma=0.05)",
        "e-mod(mu=0.5)",
        "dead-zone(dead_zone=0.4)",
    ]


def test_gradient_drifts_while_the_robust_laws_stay_bounded(drift_table) -> None:
    """The qualitative ordering of the drift example, not its values.

    Measured (docs/laws.md): gradient max ||thetahat|| 9.8 and still rising at 9.7e-3 /s over the
    second half; the bounded laws at most 2.0 and below 1.1e-4 /s in magnitude. The thresholds
    leave a factor 2 or more on each side.
    """
    gradient = row_of(drift_table, "gradient")
    assert all(row["status"] == "ok" for row in drift_table.rows)
    assert gradient["drift_rate"] > 4e-3
    assert gradient["max_theta_hat_norm"] > 5.0
    norms = np.linalg.norm(drift_table.trajectories["gradient"].theta_hat, axis=1)
    quarters = [norms[len(norms) * q // 4 - 1] for q in (2, 3, 4)]
    assert quarters[0] < quarters[1] < quarters[2]  # it keeps growing over the whole horizon
    for name in BOUNDED:
        row = row_of(drift_table, name)
        assert row["max_theta_hat_norm"] < 0.3 * gradient["max_theta_hat_norm"], name
        assert abs(row["drift_rate"]) < 0.05 * gradient["drift_rate"], name
        run = drift_table.trajectories[row["run"]]
        second_half = np.linalg.norm(run.theta_hat[len(run) // 2 :], axis=1)
        assert second_half.max() < 2.0 + 1e-12, name


def test_gradient_tracks_best_while_it_drifts(drift_table) -> None:
    """Drift is not bad tracking: the gradient law has the smallest RMS error of the five — the
    robust laws buy boundedness with tracking, as their guarantees say (lesson section 6.1)."""
    rms = {row["law"]: row["rms_tracking_error"] for row in drift_table.rows}
    assert rms["gradient"] == min(rms.values())


# --- the comparison's table ----------------------------------------------------------------------


def test_table_layout(drift_table, robust) -> None:
    assert drift_table.name == "variants"
    assert drift_table.columns == VARIANTS_COLUMNS
    assert VARIANTS_COLUMNS[:5] == ("experiment", "run", "law", "gamma", "dt")
    assert VARIANTS_COLUMNS[-1] == "status"
    for row in drift_table.rows:
        assert row["experiment"] == "variants"
        assert row["gamma"] == [20.0, 20.0]
        assert row["dt"] == robust.simulation.dt
        assert set(drift_table.columns) <= set(row)
    assert set(drift_table.trajectories) == {row["run"] for row in drift_table.rows}
    assert drift_table.meta["scenario"] == "robust-variants"
    assert drift_table.meta["laws"]["sigma(sigma=0.05)"]["options"] == {"sigma": 0.05}
    lines = drift_table.to_csv().splitlines()
    assert lines[0] == ",".join(VARIANTS_COLUMNS)
    assert len(lines) == 1 + len(drift_table)
    assert lines[1].startswith("variants,gradient,gradient,20 20,0.002,")


def test_law_specs_name_object_and_pair_give_the_same_run(robust_short, short_table) -> None:
    law = law_from_options("sigma", {"sigma": 0.05})
    table = variant_comparison(robust_short, [law, ("e-mod", {"mu": 0.5})], keep_trajectories=False)
    assert table.trajectories == {}
    for row in table.rows:
        reference = row_of(short_table, row["law"])
        assert row == reference


def test_a_failed_run_is_a_row_not_an_error(lesson) -> None:
    """Sampling the lesson at 1 s diverges (the nominal loop's ZOH limit is 2/3 s)."""
    design = design_with(lesson, {"simulation.method": "sampled", "simulation.sample_period": 1.0})
    table = variant_comparison(design, ["gradient"])
    (row,) = table.rows
    assert row["status"].startswith("non-finite at t=")
    assert all(math.isnan(row[c]) for c in METRIC_COLUMNS)
    assert table.trajectories == {}


# --- options of a law named alone ----------------------------------------------------------------


def test_default_options_come_from_one_place(lesson) -> None:
    laws = resolve_laws(lesson, list(LAWS))
    described = {law.name: law.describe() for law in laws}
    # ||theta|| = 1.265 for the lesson: 2 x 1.265 rounded up to two significant digits.
    assert described["projection"] == "projection(bound=2.6)"
    assert described["sigma"] == "sigma(sigma=0.1)"
    assert described["e-mod"] == "e-mod(mu=0.5)"
    assert described["dead-zone"] == "dead-zone(dead_zone=0.05)"
    for law in laws:
        law.pack(lesson.plant.n_parameters)
        if law.name == "projection":
            law.check_initial(lesson.initial_estimate)  # type: ignore[attr-defined]
            assert law.bound > 2 * np.linalg.norm(lesson.plant.theta)  # type: ignore[attr-defined]


def test_scenario_table_and_own_law_take_precedence(lesson) -> None:
    document = copy.deepcopy(lesson.document)
    document["adaptation"].update({"law": "e-mod", "mu": 0.25})
    document["experiments"] = {"variants": {"sigma": {"sigma": 0.3}, "scenario": "elsewhere"}}
    design = ma.load_scenario(document)
    laws = {law.name: law.describe() for law in resolve_laws(design, ["sigma", "e-mod"])}
    assert laws == {"sigma": "sigma(sigma=0.3)", "e-mod": "e-mod(mu=0.25)"}
    assert [law.name for law in resolve_laws(design)] == list(default_laws())


def test_variant_design_drops_the_options_of_the_previous_law(lesson) -> None:
    base = design_with(lesson, {"adaptation.law": "sigma", "adaptation.sigma": 0.2})
    variant = variant_design(base, law_from_options("projection", {"bound": 3.0}))
    assert variant.law.describe() == "projection(bound=3.0)"
    assert "sigma" not in variant.document["adaptation"]
    np.testing.assert_array_equal(variant.gamma, base.gamma)
    assert variant.document["simulation"] == base.document["simulation"]


# --- bad input -----------------------------------------------------------------------------------

BAD_LAWS: list[tuple[list[Any], str]] = [
    (["sigm"], r"laws\[0\]: unknown adaptive law 'sigm' \(did you mean 'sigma'\?\)"),
    (["gradient", "deadzone"], r"laws\[1\]: .*did you mean 'dead-zone'"),
    ([("sigma", {"sigma": -1.0})], r"laws\[0\]\.sigma: must be >= 0"),
    ([("e-mod", {"mu": -0.5})], r"laws\[0\]\.mu: must be >= 0"),
    ([("dead-zone", {"dead_zone": -0.1})], r"laws\[0\]\.dead_zone: must be >= 0"),
    ([("projection", {"bound": 0.0})], r"laws\[0\]\.bound: must be > 0"),
    ([("projection", {"lower": [1, 0], "upper": [0, 1]})], r"laws\[0\]\.upper\[0\]"),
    ([("sigma", {"bound": 2.0})], r"laws\[0\]\.bound: not an option of law 'sigma'"),
    ([("gradient", {"mu": 0.5})], r"laws\[0\]\.mu: not an option of law 'gradient'"),
    ([("sigma", 0.1)], r"laws\[0\]: the options of law 'sigma' must be a table"),
    (["sigma", ("sigma", {"sigma": 0.1})], r"laws\[1\]: sigma\(sigma=0\.1\) is listed twice"),
    ([], r"laws: must list at least one"),
]


@pytest.mark.parametrize(("laws", "message"), BAD_LAWS)
def test_bad_laws_name_the_entry_and_key(lesson, laws: list[Any], message: str) -> None:
    with pytest.raises(ScenarioError, match=message):
        variant_comparison(lesson, laws)


@pytest.mark.parametrize("laws", ["gradient", [42], [("sigma",)], 3])
def test_laws_of_the_wrong_type_are_a_type_error(lesson, laws: Any) -> None:
    with pytest.raises(TypeError, match="laws"):
        variant_comparison(lesson, laws)


def test_unknown_keyword_arguments_are_rejected(lesson) -> None:
    with pytest.raises(TypeError):
        variant_comparison(lesson, ["gradient"], keep_trajectory=False)  # type: ignore[call-arg]
    with pytest.raises(TypeError):
        variant_comparison(lesson, ["gradient"], False)  # type: ignore[call-arg]
    with pytest.raises(TypeError):
        resolve_laws(lesson, ["gradient"], strict=True)  # type: ignore[call-arg]


BAD_TABLES: list[tuple[Any, str]] = [
    ({"sigma": {"sigma": -0.1}}, r"experiments\.variants\.sigma\.sigma: must be >= 0"),
    ({"sigma": {"bound": 1.0}}, r"experiments\.variants\.sigma\.bound: not an option"),
    ({"projection": {"bound": 0}}, r"experiments\.variants\.projection\.bound: must be > 0"),
    ({"dead-zone": 0.1}, r"experiments\.variants\.dead-zone: the options .* must be a table"),
    ({"laws": ["gradient", "sigmaa"]}, r"experiments\.variants\.laws\[1\]: .*'sigma'"),
    ({"laws": []}, r"experiments\.variants\.laws: expected a non-empty list"),
    ({"laws": "gradient"}, r"experiments\.variants\.laws: expected a non-empty list"),
    ({"laws": ["sigma", "sigma"]}, r"experiments\.variants\.laws: lists a law twice"),
    ({"laws": [["gradient"]]}, r"experiments\.variants\.laws\[0\]: unknown adaptive law"),
    ({"laws": [{"a": 1}]}, r"experiments\.variants\.laws\[0\]: unknown adaptive law"),
    ({"sigm": {"sigma": 0.1}}, r"experiments\.variants\.sigm: .*did you mean 'sigma'"),
    (["gradient"], r"experiments\.variants: expected a table"),
    ({"scenario": "a\0b"}, r"experiments\.variants\.scenario: .*U\+0000"),
    ({"scenario": ["robust-variants"]}, r"experiments\.variants\.scenario: expected a built-in"),
]
"""Refused when the scenario loads, with the rest of the ``[experiments]`` table, for every
command (the docs promise it; this was once checked only when the comparison ran)."""


@pytest.mark.parametrize(("table", "message"), BAD_TABLES)
def test_bad_variants_table_is_refused_at_load_naming_the_key(
    lesson, table: Any, message: str
) -> None:
    document = copy.deepcopy(lesson.document)
    document["experiments"] = {"variants": table}
    with pytest.raises(ScenarioError, match=message):
        ma.load_scenario(document)


# --- the command ---------------------------------------------------------------------------------


def run_cli(capsys, *args: str) -> tuple[int, str, str]:
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def test_command_prints_the_table_and_writes_the_csv(tmp_path, capsys, drift_table) -> None:
    out_csv = tmp_path / "variants.csv"
    code, out, err = run_cli(
        capsys, "variants", "robust-variants", "--laws", "gradient", "sigma", "--out", str(out_csv)
    )
    assert code == 0, err
    assert "scenario robust-variants" in out
    assert "sigma(sigma=0.05)" in out and "drift_rate" in out
    lines = out_csv.read_text().splitlines()
    expected = drift_table.to_csv().splitlines()
    assert lines == [expected[0], expected[1], expected[3]]
    assert not list(tmp_path.glob(".*.tmp"))


def test_command_takes_inline_options(tmp_path, capsys) -> None:
    out_csv = tmp_path / "v.csv"
    code, out, err = run_cli(
        capsys,
        "variants",
        "robust-variants",
        "--laws",
        'projection:lower=[-2,-2],upper=[2,2],method="exact"',
        "sigma:sigma=0.2",
        "--out",
        str(out_csv),
    )
    assert code == 0, err
    assert "projection(lower=[-2.0, -2.0], upper=[2.0, 2.0], method=exact)" in out
    assert "sigma(sigma=0.2)" in out
    assert len(out_csv.read_text().splitlines()) == 3


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["--laws", "sigm"],
            r"--laws sigm: unknown adaptive law 'sigm' \(did you mean 'sigma'\?\)",
        ),
        (["--laws", "sigma:sigma=-1"], r"--laws sigma:sigma=-1: sigma: must be >= 0"),
        (["--laws", "sigma:bound=2"], r"--laws sigma:bound=2: bound: not an option of law"),
        (["--laws", "sigma:sigma="], r"--laws sigma:sigma=: options must be KEY=VALUE pairs"),
        (["--laws", "sigma", "sigma"], r"listed twice"),
        (["no-such-scenario.toml"], r"no such scenario file"),
        (["--out", "/nonexistent-dir/v.csv"], r"output directory .* does not exist"),
    ],
)
def test_command_bad_input_exits_2(capsys, args: list[str], message: str) -> None:
    code, _, err = run_cli(capsys, "variants", *args)
    assert code == 2
    assert re.search(message, err), err
    assert "Traceback" not in err


def test_command_exits_1_when_a_law_diverges(tmp_path, capsys) -> None:
    # gamma = 1e9 at dt = 0.01 puts the adaptation loop far outside RK4's stability region, so
    # the gradient run becomes non-finite within the 2 s horizon; the table still lists it.
    text = scenario_text()[0]
    for old, new in (
        ("gamma = [8, 8]", "gamma = [1e9, 1e9]"),
        ("dt = 0.001", "dt = 0.01"),
        ("t_final = 20.0", "t_final = 2.0"),
    ):
        assert old in text
        text = text.replace(old, new)
    scenario = tmp_path / "diverges.toml"
    scenario.write_text(text)
    code, out, err = run_cli(capsys, "variants", str(scenario), "--laws", "gradient")
    assert code == 1, err
    assert "non-finite at t=" in out
    assert "1 of 1 runs became non-finite: gradient" in err
