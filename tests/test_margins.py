"""Robustness margins: the bisections, both sides of every margin, the ideal loop's margins
against the closed form of the lesson's loop and an independent python-control computation,
the JSON, the CLI's refusals."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import mrac_analysis as ma
from mrac_analysis.cli import main
from mrac_analysis.exceptions import ScenarioError
from mrac_analysis.margins import (
    FailureCriterion,
    Probe,
    Resolution,
    design_margins,
    ideal_margins,
    input_loop,
    margin_summary,
    search_ratio,
    search_steps,
)

# --- the searches ---------------------------------------------------------------------------


@pytest.mark.parametrize("boundary", [1, 2, 7, 300, 999])
def test_search_steps_finds_the_last_passing_step(boundary: int) -> None:
    found = search_steps(lambda k: k <= boundary, limit=1000)
    assert (found.passed, found.failed) == (boundary, boundary + 1)
    assert found.runs <= 2 * math.ceil(math.log2(boundary + 1)) + 2


def test_search_steps_reports_the_end_of_the_range() -> None:
    found = search_steps(lambda k: True, limit=100)
    assert (found.passed, found.failed, found.bounded) == (100, None, False)


@pytest.mark.parametrize(("edge", "end"), [(37.3, 1000.0), (0.031, 1e-3), (1.5, 100.0)])
def test_search_ratio_brackets_the_edge_within_the_ratio(edge: float, end: float) -> None:
    up = end > 1.0
    found = search_ratio(lambda v: v <= edge if up else v >= edge, start=1.0, end=end, ratio=1.01)
    assert found.passed is not None and found.failed is not None
    low, high = sorted((found.passed, found.failed))
    assert low <= edge <= high and high / low <= 1.01


# --- the lesson's margins: both sides ------------------------------------------------------


@pytest.fixture(scope="module")
def probe(lesson: ma.Design) -> Probe:
    return Probe(lesson)


@pytest.fixture(scope="module")
def gradient_margins(lesson: ma.Design, probe: Probe):
    return design_margins(lesson, probe=probe)


def _fails(probe: Probe, nominal: float, **perturbation) -> bool:
    outcome = probe.run(**perturbation)
    return FailureCriterion().fails(outcome.finite, outcome.peak_error, nominal)


def test_lesson_margins_are_finite_and_both_sides_hold(gradient_margins, probe: Probe) -> None:
    """The gradient law on the lesson: each margin passes when re-run, the value one
    resolution step beyond it fails, and a value clearly beyond it (1.5 x the delay, 0.5 x the
    low gain, 2 x the high gain, 0.5 x the bandwidth) fails too."""
    found = gradient_margins
    nominal = found.nominal_peak_error
    dt = probe.dt
    assert found.nominal_finite
    delay = found.delay_margin
    lo, hi = found.gain_margin
    bandwidth = found.bandwidth_margin
    assert delay is not None and 0.1 < delay < 1.0
    assert lo is not None and hi is not None and 0 < lo < 1 < hi < 1e3
    assert bandwidth is not None and 0.1 < bandwidth < 100
    steps = round(delay / dt)
    assert not _fails(probe, nominal, delay_steps=steps)
    assert _fails(probe, nominal, delay_steps=steps + 1)
    assert _fails(probe, nominal, delay_steps=round(1.5 * steps))
    for value, beyond, clearly in (
        (lo, found.gain_low.failed, 0.5 * lo),
        (hi, found.gain_high.failed, 2.0 * hi),
    ):
        assert not _fails(probe, nominal, gain=value)
        assert _fails(probe, nominal, gain=beyond)
        assert _fails(probe, nominal, gain=clearly)
        assert max(value, beyond) / min(value, beyond) <= Resolution().ratio
    assert not _fails(probe, nominal, bandwidth=bandwidth)
    assert _fails(probe, nominal, bandwidth=found.bandwidth.failed)
    assert _fails(probe, nominal, bandwidth=0.5 * bandwidth)


def test_margins_fall_as_gamma_grows(lesson: ma.Design, probe: Probe) -> None:
    """The lesson's gradient law: the delay margin shrinks with Gamma (x 0.25 -> x 16)."""
    delays = [
        design_margins(lesson, probe=probe, gamma_factor=f).delay_margin for f in (0.25, 4.0, 16.0)
    ]
    assert all(d is not None for d in delays)
    assert delays[0] > delays[1] > delays[2]


def test_criterion_is_configurable(lesson: ma.Design, probe: Probe, gradient_margins) -> None:
    """A looser criterion (peak ||e|| up to 20 x nominal) can only widen the gain interval."""
    loose = design_margins(lesson, FailureCriterion(peak_factor=20.0), probe=probe)
    assert loose.gain_margin[0] <= gradient_margins.gain_margin[0]
    absolute = FailureCriterion(peak_error=1.0)
    assert absolute.threshold(123.0) == 1.0 and "exceeds 1" in absolute.describe()


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: FailureCriterion(peak_factor=1.0), "peak_factor: must be a finite number > 1"),
        (lambda: FailureCriterion(peak_error=-1.0), "peak_error: must be a finite number > 0"),
        (lambda: Resolution(ratio=1.0), r"ratio: must be a number in \(1, 2\]"),
        (lambda: Resolution(max_gain=0.5), "max_gain: must be a finite number > 1"),
    ],
)
def test_bad_settings_are_refused(make, message: str) -> None:
    with pytest.raises(ScenarioError, match=message):
        make()


@pytest.mark.slow
def test_every_law_has_finite_delay_and_gain_margins_on_the_lesson(lesson: ma.Design) -> None:
    """Every registered law that runs on the lesson (one kernel each): finite delay and gain
    margins, each passing when re-run while the value one resolution step beyond fails."""
    from mrac_analysis.experiments.margins import margin_comparison

    summary = margin_comparison(lesson, gamma_factors=(1.0,))
    assert len(summary.laws) >= 6 and "mit" in summary.skipped
    for label, found in summary.laws.items():
        assert found.nominal_finite, label
        assert found.delay.bounded and found.delay_margin > 0, label
        assert found.gain_low.bounded and found.gain_high.bounded, label
        assert math.isfinite(found.gain_margin[1]), label


# --- the ideal loop -------------------------------------------------------------------------


def test_ideal_margins_match_the_closed_form(lesson: ma.Design) -> None:
    """The lesson's ideal loop broken at the input is L(s) = (3 s + 4) / s^2 (Am = [[0, 1],
    [-4, -3]], b = [0, 1]): |L(j wc)| = 1 at wc^2 = (9 + sqrt 145) / 2, PM = atan(3 wc / 4),
    delay margin PM / wc; stable for every gain k > 0 (s^2 + 3k s + 4k); with the lag wa / (s +
    wa) the loop s^3 + wa s^2 + 3 wa s + 4 wa is stable iff wa > 4/3 (Routh); RK4 at dt = 1e-3
    leaves its region where the fast root -(3k + sqrt(9k^2 - 16k)) / 2 reaches -2.7853 / dt."""
    found = ideal_margins(lesson, ratio=1.01)
    wc = math.sqrt((9 + math.sqrt(145)) / 2)
    pm = math.atan(3 * wc / 4)
    assert found.crossover == pytest.approx(wc, rel=1e-6)
    assert found.phase_margin_deg == pytest.approx(math.degrees(pm), rel=1e-6)
    assert found.delay_margin == pytest.approx(pm / wc, rel=1e-6)
    assert found.gain_margin == (0.0, math.inf)
    assert 4 / 3 <= found.bandwidth_margin <= 4 / 3 * 1.01
    k = np.linspace(900, 960, 60001)
    fast = (3 * k + np.sqrt(9 * k**2 - 16 * k)) / 2
    edge = float(k[np.argmax(fast * 1e-3 > 2.785293563)])
    assert edge / 1.01 <= found.step_gain_limit <= edge


def test_ideal_loop_against_an_independent_control_computation(lesson: ma.Design) -> None:
    """The loop built from the design equals the transfer function (3 s + 4) / s^2 typed in,
    and python-control's margins of the latter give the same delay margin."""
    import control

    loop = control.ss2tf(input_loop(lesson))
    typed = control.tf([3.0, 4.0], [1.0, 0.0, 0.0])
    for w in (0.1, 1.0, 3.0, 10.0):
        assert complex(loop(1j * w)) == pytest.approx(complex(typed(1j * w)), rel=1e-9)
    _, pm, _, _, wc, _ = control.stability_margins(typed)
    assert ideal_margins(lesson).delay_margin == pytest.approx(math.radians(pm) / wc, rel=1e-9)


def test_the_adaptive_loop_keeps_less_delay_margin_than_the_ideal(gradient_margins, lesson):
    assert gradient_margins.delay_margin < ideal_margins(lesson).delay_margin


# --- JSON and the command line --------------------------------------------------------------


def test_summary_json_shape(lesson: ma.Design) -> None:
    summary = margin_summary([lesson], gamma_factors=(0.25, 1.0))
    document = json.loads(json.dumps(summary.to_dict(), allow_nan=False))
    assert {"criterion", "resolution", "laws", "ideal", "gamma_sweep"} <= set(document)
    entry = document["laws"]["gradient"]
    assert isinstance(entry["delay_margin"], float)
    assert len(entry["gain_margin"]) == 2 and all(
        isinstance(v, float) for v in entry["gain_margin"]
    )
    assert isinstance(entry["bandwidth_margin"], float)
    assert document["resolution"]["delay_s"] == lesson.simulation.dt
    assert "2 x the nominal" in document["criterion"]["description"]
    assert document["ideal"]["gain_margin"] == [0.0, None]
    sweep = document["gamma_sweep"]
    assert sweep["gamma_factors"] == [0.25, 1.0]
    assert [e["gamma_factor"] for e in sweep["laws"]["gradient"]] == [0.25, 1.0]
    assert sweep["laws"]["gradient"][1]["delay_margin"] == entry["delay_margin"]


def test_cli_json(capsys) -> None:
    code = main(["margins", "--laws", "gradient", "--gamma-factors", "1", "--json"])
    out, _ = capsys.readouterr()
    assert code == 0
    document = json.loads(out)
    assert set(document["laws"]) == {"gradient"}
    assert document["laws"]["gradient"]["delay_margin"] > 0


def test_cli_text(capsys) -> None:
    code = main(["margins", "--laws", "gradient", "--gamma-factors", "1", "4", "--ratio", "1.1"])
    out, _ = capsys.readouterr()
    assert code == 0
    assert "criterion: a run fails when it goes non-finite" in out
    assert "ideal loop (Kx*, Kr*, exact cancellation)" in out
    assert "delay margin (s) as Gamma grows" in out


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--peak-factor", "1"], "--peak-factor: expected a finite number > 1"),
        (["--ratio", "3"], "--ratio: expected a finite number in (1, 2]"),
        (["--laws", "gradiant"], "did you mean 'gradient'"),
        (["--gamma-factors", "0"], "--gamma-factors: expected a finite number in (0, 1e+06]"),
    ],
)
def test_cli_refuses_bad_input(args: list[str], message: str, capsys) -> None:
    with pytest.raises(SystemExit) as raised:
        code = main(["margins", *args])
        raise SystemExit(code)
    _, err = capsys.readouterr()
    assert raised.value.code == 2
    assert message in err
    assert len(err.strip().splitlines()) <= 2


def test_laws_that_cannot_run_are_left_out_by_default_and_refused_by_name(lesson) -> None:
    from mrac_analysis.experiments.margins import margin_laws

    designs, skipped = margin_laws(lesson)
    assert designs[0] is lesson
    names = [d.law.name for d in designs]
    assert len(names) == len(set(names)) and "concurrent-learning" in names
    assert "mit" in skipped and "direct form" in skipped["mit"]
    with pytest.raises(ScenarioError, match="direct form"):
        margin_laws(lesson, ["mit"])
