"""Reports on a user's own scenario (issue 15): every study runs on the scenario given, lesson
problem numbers only for the lesson, a default set of studies chosen from what the scenario has,
every page saying what it ran, and comparison texts that are true of their tables.

The three scenarios in ``tests/data`` are unlike the lesson: a pendulum with quadratic drag
(lesson problem 1's plant), a third-order chain with a full-matrix gain and a known cubic, and a
plant with its own disturbance, measurement noise and an actuator limit. The full reports are
slow (each compiles its own kernels); the rules they rely on are tested quickly below.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import mrac_analysis as ma
from mrac_analysis.experiments import registered_studies
from mrac_analysis.experiments.config import experiments_config, left_out
from mrac_analysis.experiments.gain_sweep import GAIN_SWEEP, clear_best
from mrac_analysis.experiments.registry import is_lesson
from mrac_analysis.experiments.sample_period import DEFAULT_DTS, SAMPLE_PERIOD
from mrac_analysis.experiments.sample_period_notes import divergence_text
from mrac_analysis.experiments.variants import (
    DEFAULT_DISTURBANCE,
    DEFAULT_VARIANTS_SCENARIO,
    VARIANTS,
)
from mrac_analysis.report import build_report
from mrac_analysis.report.describe import run_description, without_problem_numbers
from mrac_analysis.report.pages.gain_sweep import gain_verdict
from mrac_analysis.report.pages.title import model_matrices
from mrac_analysis.report.pages.variants import tradeoff_sentence
from mrac_analysis.scenario import design_with, scenario_text

DATA = Path(__file__).parent / "data"
SCENARIOS = ("pendulum", "chain3", "disturbed")
PROBLEM = re.compile(r"problem\s*\d", re.IGNORECASE)


def _load(name: str) -> ma.Design:
    return ma.load_scenario(DATA / f"{name}.toml")


# --------------------------------------------------------------------------- which scenario


def test_the_lesson_is_known_by_its_built_in_name() -> None:
    lesson = ma.load_scenario()
    assert is_lesson(lesson)
    assert is_lesson(design_with(lesson, {"simulation.t_final": 2.0}))
    text, _ = scenario_text("lesson-18-2")
    renamed = ma.load_scenario(text.replace('name = "lesson-18-2"', 'name = "my-copy"'))
    assert not is_lesson(renamed)  # same title and equations: not the lesson by a text match
    assert not any(is_lesson(_load(name)) for name in SCENARIOS)
    pages = {page.key: page for study in registered_studies() for page in study.pages}
    assert pages["gain_sweep"].title_for(True) == "Problem 7: adaptation-gain sweep"
    assert pages["excitation"].title_for(True) == "Problem 5: zero command"
    for page in pages.values():
        assert not PROBLEM.search(page.title_for(False)), page.key


def test_problem_numbers_are_dropped_from_the_librarys_explanations() -> None:
    text = "only the part seen by the regressor vanishes (lesson section 6, problem 5)"
    assert without_problem_numbers(text) == (
        "only the part seen by the regressor vanishes (lesson section 6)"
    )
    assert without_problem_numbers("judge a gain by all of them (problem 7).") == (
        "judge a gain by all of them."
    )


def test_the_robust_laws_are_compared_on_the_scenario_itself() -> None:
    """The lesson keeps its drift scenario; a scenario with disturbances of its own is compared
    as it is; one without gets the stated default disturbance, nothing else changed."""
    lesson = ma.load_scenario()
    assert VARIANTS.prepare(lesson, experiments_config(lesson)).name == DEFAULT_VARIANTS_SCENARIO
    disturbed = _load("disturbed")
    assert VARIANTS.prepare(disturbed, experiments_config(disturbed)) is disturbed
    pendulum = _load("pendulum")
    compared = VARIANTS.prepare(pendulum, experiments_config(pendulum))
    assert compared.name == "pendulum"
    assert compared.document["uncertainty"]["matched"] == DEFAULT_DISTURBANCE
    assert compared.document["plant"] == pendulum.document["plant"]
    assert compared.document["command"] == pendulum.document["command"]
    np.testing.assert_array_equal(compared.gamma, pendulum.gamma)
    assert "matched d = 0.5 + 0.25*sin(0.5*t)" in run_description(compared)


def test_a_scenario_without_a_run_list_gets_the_studies_that_fit_it() -> None:
    every = tuple(study.name for study in registered_studies())
    assert experiments_config(ma.load_scenario()).run == every
    # The lesson companion answers the lesson's problems: the lesson's report only.
    users = tuple(n for n in every if n != "companion")
    assert experiments_config(_load("pendulum")).run == users
    assert "lesson" in left_out(_load("pendulum"))["companion"]
    # chain3 has a known term h(x) = -x1^3, which concurrent learning takes (LawContext.h).
    chain = _load("chain3")
    assert experiments_config(chain).run == users
    assert "concurrent_learning" not in left_out(chain)
    assert "lesson" in left_out(chain)["companion"]
    # Several inputs: concurrent learning's stack is one channel's.
    aircraft = ma.load_scenario("aircraft-lateral-direct")
    assert "one input" in left_out(aircraft)["concurrent_learning"]
    disturbed = _load("disturbed")
    assert experiments_config(disturbed).run == tuple(n for n in users if n != "sample_period")
    assert "measurement noise" in left_out(disturbed)["sample_period"]
    # A run list is the user's choice: kept as given.
    text = (DATA / "disturbed.toml").read_text() + '\n[experiments]\nrun = ["sample_period"]\n'
    assert experiments_config(ma.load_scenario(text)).run == ("nominal", "sample_period")
    # The reference run's size: a 400 s scenario at dt = 2e-3 would need 4e6 reference steps.
    robust = ma.load_scenario(DEFAULT_VARIANTS_SCENARIO)
    assert "steps" in left_out(robust)["sample_period"]


def test_default_gains_and_steps_come_from_the_scenario() -> None:
    """The lesson's Gamma = diag(8, 8) and dt = 1e-3 give problem 7's gains and section 8.2's
    steps exactly (the same floats); another scenario's own Gamma and dt are scaled alike."""
    lesson = ma.load_scenario()
    config = experiments_config(lesson)
    gammas = GAIN_SWEEP.gammas(lesson, config)
    assert [np.diag(g).tolist() for g in np.asarray(gammas)] == [[2, 2], [8, 8], [30, 30]]
    assert SAMPLE_PERIOD.dts(lesson, config) == DEFAULT_DTS
    chain = _load("chain3")
    gammas = GAIN_SWEEP.gammas(chain, experiments_config(chain))
    np.testing.assert_array_equal(gammas[0], [[1.0, 0.25], [0.25, 0.75]])
    assert SAMPLE_PERIOD.dts(chain, experiments_config(chain)) == (0.02, 0.01, 0.004, 0.002, 0.001)
    given = experiments_config(lesson).replace(gammas=((3, 3),), dts=(1e-2, 1e-3))
    assert GAIN_SWEEP.gammas(lesson, given) == [(3, 3)]
    assert SAMPLE_PERIOD.dts(lesson, given) == (1e-2, 1e-3)


def test_the_run_description_names_plant_disturbance_command_and_gains() -> None:
    text = run_description(_load("disturbed"), varied="the adaptation gain Gamma")
    for part in (
        "scenario disturbed",
        "x2' = k*x1**3 + d*x2 + u",
        "k = 2, d = -0.8",
        "matched d = 0.2 + 0.1*sin(3*t)",
        "measurement noise std [0.001, 0.001]",
        "actuator |u| <= 20 (clip)",
        "command r = 0.5*sin(t)",
        "Gamma = diag(6, 6)",
        "Varied between runs: the adaptation gain Gamma.",
    ):
        assert part in text, part
    assert "disturbance none" in run_description(_load("pendulum"))


def test_the_model_matrices_are_the_structure_analysis_ones() -> None:
    """A, b of the lesson's plant written out by hand (x1' = x2, x2' = ... + u), Am, bm from the
    scenario file."""
    matrices = dict(model_matrices(ma.load_scenario()))
    assert list(matrices) == ["A", "b", "Am", "bm"]
    np.testing.assert_array_equal(matrices["A"], [[0, 1], [0, 0]])
    np.testing.assert_array_equal(matrices["b"], [0, 1])
    np.testing.assert_array_equal(matrices["Am"], [[0, 1], [-4, -3]])
    np.testing.assert_array_equal(matrices["bm"], [0, 4])


# --------------------------------------------------------------------------- comparison texts


def _row(run: str, **values: float) -> dict[str, Any]:
    return {"run": run, "status": "ok", **values}


def test_a_gain_is_best_only_by_more_than_the_resolution() -> None:
    """The lesson's peak ||e|| (0.8681, 0.8684, 0.8695) is a tie; 2.68 against 2.485 is not."""
    rows = [
        _row("a", peak_tracking_error=0.8681, peak_control=2.68, final_tracking_error=0.04),
        _row("b", peak_tracking_error=0.8684, peak_control=2.569, final_tracking_error=0.009),
        _row("c", peak_tracking_error=0.8695, peak_control=2.485, final_tracking_error=0.0002),
    ]
    metrics = ("peak_tracking_error", "peak_control", "final_tracking_error")
    best = clear_best(rows, metrics)
    assert best == {"peak_tracking_error": None, "peak_control": "c", "final_tracking_error": "c"}
    assert "c is best on all metrics but peak ||e||, where no gain is better" in gain_verdict(best)
    # Another table: a different gain wins the one metric the leader loses.
    rows[0]["peak_tracking_error"] = 0.5
    best = clear_best(rows, metrics)
    assert "c is best on all metrics but peak ||e||, where Gamma = a is" in gain_verdict(best)
    rows[2]["peak_tracking_error"] = 0.1
    assert "Gamma = c is best on every metric" in gain_verdict(clear_best(rows, metrics))
    split = {"peak_tracking_error": "a", "peak_control": "b", "final_tracking_error": None}
    assert "No gain is best on all metrics" in gain_verdict(split)
    assert "problem 7" not in gain_verdict(split) and "(problem 7)" in gain_verdict(
        split, lesson=True
    )


def _law(run: str, *, drift: float, theta: float, rms: float, effort: float) -> tuple[Any, Any]:
    row = {
        "run": run,
        "law": run,
        "status": "ok",
        "drift_rate": drift,
        "max_theta_hat_norm": theta,
    }
    post = {
        "late_rms_tracking_error": rms,
        "late_max_tracking_error": 2 * rms,
        "late_rms_control": effort,
        "late_max_theta_hat_norm": theta,
    }
    return row, post


def _sentence(*laws: tuple[Any, Any], half: float = 200.0) -> str:
    rows = [row for row, _ in laws]
    post = {row["run"]: values for row, values in laws}
    return tradeoff_sentence(rows, post, half=half)


def test_the_tradeoff_sentence_is_true_of_its_table() -> None:
    """robust-variants' numbers: the drifting gradient law has the lowest RMS; the sentence says
    it drifts and names the best bounded law. Then tables where a bounded law tracks best, and
    where nothing drifts."""
    gradient = _law("gradient", drift=0.0097, theta=9.81, rms=0.128, effort=1.18)
    projection = _law("projection", drift=-1.4e-6, theta=2.0, rms=0.225, effort=1.35)
    sigma = _law("sigma", drift=-5.7e-5, theta=0.70, rms=0.335, effort=1.48)
    text = _sentence(gradient, projection, sigma)
    assert text.startswith("Over the second half, gradient tracks best (RMS ||e|| = 0.128)")
    assert "its estimate drifts: ||thetahat|| grows by 1.94" in text
    assert "Of the laws whose estimate stays bounded, projection tracks best" in text
    assert f"{0.225 / 0.128:.3g} times gradient's" in text
    assert "Least control effort: gradient" in text

    sigma = _law("sigma", drift=-5.7e-5, theta=0.70, rms=0.1, effort=1.0)
    text = _sentence(gradient, projection, sigma)
    assert text.startswith("Over the second half, sigma tracks best (RMS ||e|| = 0.1)")
    assert "its estimate stays bounded; the estimate of gradient drifts." in text
    assert "Least control effort: sigma" in text

    calm = _law("gradient", drift=1e-4, theta=2.0, rms=0.05, effort=2.0)
    text = _sentence(calm, projection, half=5.0)
    assert "gradient tracks best" in text and "No estimate drifts on this run" in text
    assert "Least control effort: projection" in text


def test_a_divergence_is_stated_against_the_limit() -> None:
    limit = 2.0 / 3.0
    assert divergence_text(1.0, limit).startswith(
        "diverges at Ts = 1 s, as the stability limit Ts = 0.667 s"
    )
    assert "below the nominal loop's zero-order-hold limit" in divergence_text(0.5, limit)
    assert "stays stable there" in divergence_text(0.5, None)


# --------------------------------------------------------------------------- full reports


def _pdf_text(path: Path) -> list[str]:
    reader = pytest.importorskip("pypdf").PdfReader(str(path))
    return [page.extract_text() or "" for page in reader.pages]


@pytest.mark.slow
@pytest.mark.parametrize("name", SCENARIOS)
def test_a_report_on_a_user_scenario_is_about_that_scenario(name: str, tmp_path: Path) -> None:
    design = _load(name)
    result = build_report(design, tmp_path / name)
    pages = _pdf_text(tmp_path / name / "report.pdf")
    assert len(pages) == len(result.pages)
    others = {"lesson-18-2", DEFAULT_VARIANTS_SCENARIO} - {name}
    for title, text in zip(result.pages, pages, strict=True):
        flat = " ".join(text.split())
        assert not PROBLEM.search(flat), (title, PROBLEM.search(flat))
        assert f"Ran on scenario {name}:" in flat, title
        assert not any(other in flat for other in others), title
        assert "command r = " in flat and "Gamma = " in flat and "disturbance " in flat, title
    assert "Problem" not in " ".join(result.pages)
    variants = result.results.tables["variants"]
    assert variants.meta["scenario"] == name
    flat = " ".join(pages[result.pages.index("Robust adaptive-law variants")].split())
    if name == "disturbed":
        assert "0.2 + 0.1*sin(3*t)" in flat and DEFAULT_DISTURBANCE not in flat
        assert "Sample-period study" not in result.pages
        assert "left out, as they do not fit this scenario: sample_period" in " ".join(
            pages[0].split()
        )
    else:
        assert f"matched d = {DEFAULT_DISTURBANCE}" in flat
    post = variants.meta["post_transient"]
    assert set(post) == {row["run"] for row in variants.rows if row["status"] == "ok"}
    assert all(math.isfinite(v) for values in post.values() for v in values.values())
    assert result.failed_runs == ()
