"""The lesson companion (issue 15): each of lesson section 14's seven answers, computed by the
library, against the solution the lesson states, typed here from the lesson's text.

The symbolic answers are compared as sympy identities (exact: a difference that expands or
cancels to 0), never as strings. Problems 5 and 7 come from the studies' runs; problem 7's
numbers are compared with an RK4 of the lesson's closed loop written in this file.
"""

from __future__ import annotations

import math
from fractions import Fraction
from types import SimpleNamespace

import numpy as np
import pytest
import sympy

import mrac_analysis as ma
from mrac_analysis.certificates.lyapunov import design_lyapunov
from mrac_analysis.companion import (
    error_model,
    gain_problem,
    lesson_problems,
    lyapunov_cancellation,
    lyapunov_solution,
    regressor_problem,
    unmatched_problem,
    zero_command_problem,
)
from mrac_analysis.exceptions import ScenarioError, UnmatchedUncertaintyError
from mrac_analysis.experiments import excitation_study, gain_sweep
from mrac_analysis.experiments.companion import COMPANION, lesson_companion
from mrac_analysis.experiments.config import experiments_config, left_out
from mrac_analysis.experiments.registry import ExperimentsConfig, StudyContext

S = sympy.Symbol


def _vector(name: str) -> sympy.Matrix:
    return sympy.Matrix([S(f"{name}1"), S(f"{name}2")])


@pytest.fixture(scope="module")
def lesson() -> ma.Design:
    return ma.load_scenario()


@pytest.fixture(scope="module")
def P_exact(lesson: ma.Design):
    return design_lyapunov(lesson).P_exact


def test_problem_1_regressor_is_the_lessons(lesson: ma.Design) -> None:
    answer = regressor_problem(lesson)
    theta, phi = answer.values["theta"], answer.values["phi"]
    by_name = {s.name: s for s in (*answer.values["plant"].states, *theta)}
    x1, x2, a, b = (by_name[n] for n in ("x1", "x2", "a", "b"))
    # The lesson: theta = [a, b], phi = [-sin x1, -x2|x2|], theta^T phi = -a sin x1 - b x2|x2|.
    assert [s.name for s in theta] == ["a", "b"]
    product = sum((t * p for t, p in zip(theta, phi, strict=True)), sympy.S.Zero)
    assert sympy.simplify(product - (-a * sympy.sin(x1) - b * x2 * sympy.Abs(x2))) == 0
    assert sympy.simplify(phi[0] + sympy.sin(x1)) == 0
    assert sympy.simplify(phi[1] + x2 * sympy.Abs(x2)) == 0
    assert answer.agrees is True
    assert "phi(x) = [-sin(x1), -x2*|x2|]^T" in " ".join(line.text for line in answer.lines)


def test_problem_2_error_model_is_an_identity(lesson: ma.Design) -> None:
    answer = error_model(lesson)
    e, b, phi = _vector("e"), _vector("b"), _vector("phi")
    A = sympy.Matrix(2, 2, lambda i, j: S(f"a{i + 1}{j + 1}"))
    Am = A + b * _vector("kx").T  # matching: A + b kx*^T = Am
    tilde = _vector("thetahat") - _vector("theta")
    lesson_model = Am * e - b * (tilde.T * phi)[0, 0]
    assert all(sympy.expand(v) == 0 for v in answer.values["edot"] - lesson_model)
    # The lesson's numbers: e2dot = -4 e1 - 3 e2 - thetatilde1 sin x1 - thetatilde2 x1 x2.
    x1, x2 = lesson.plant.states
    t1, t2 = S("theta1_tilde"), S("theta2_tilde")
    expected = [e[1], -4 * e[0] - 3 * e[1] - t1 * sympy.sin(x1) - t2 * x1 * x2]
    got = answer.values["edot_lesson"]
    assert all(sympy.expand(g - w) == 0 for g, w in zip(got, expected, strict=True))
    assert answer.agrees is True


def test_problem_3_cancellation_leaves_minus_eQe(lesson: ma.Design, P_exact) -> None:
    answer = lyapunov_cancellation(lesson, P_exact)
    e, b, phi = _vector("e"), _vector("b"), _vector("phi")
    P = sympy.Matrix([[S("p11"), S("p12")], [S("p12"), S("p22")]])
    G = sympy.Matrix([[S("g11"), S("g12")], [S("g12"), S("g22")]])
    Am = sympy.Matrix(2, 2, lambda i, j: S(f"m{i + 1}{j + 1}"))
    Q = -(Am.T * P + P * Am)
    # The lesson's law: thetahat_dot = Gamma phi e^T P b.
    law = G * phi * (e.T * P * b)[0, 0]
    assert all(sympy.expand(v) == 0 for v in answer.values["law"] - law)
    assert all(sympy.expand(v) == 0 for v in answer.values["library_law"] - law)
    Vdot = answer.values["Vdot"]
    w = _vector("w")
    eQe = (e.T * Q * e)[0, 0]
    assert sympy.cancel(Vdot.subs(dict(zip(w, law, strict=True))) + eQe) == 0
    # The check can fail: twice the law leaves the cross term.
    assert sympy.cancel(Vdot.subs(dict(zip(w, 2 * law, strict=True))) + eQe) != 0
    assert answer.values["residual"] == 0 and answer.agrees is True


def test_problem_4_P_is_the_lessons_exactly(lesson: ma.Design, P_exact) -> None:
    answer = lyapunov_solution(lesson, P_exact)
    F = Fraction
    lesson_P = [[F(29, 24), F(1, 8)], [F(1, 8), F(5, 24)]]
    assert answer.values["P"] == sympy.Matrix(lesson_P)
    assert [list(row) for row in P_exact] == lesson_P
    # The lesson's equations: -8 p12 = -1, p11 - 3 p12 - 4 p22 = 0, 2 p12 - 6 p22 = -1.
    p11, p12, p22 = S("p11"), S("p12"), S("p22")
    stated = {-8 * p12 + 1, p11 - 3 * p12 - 4 * p22, 2 * p12 - 6 * p22 + 1}
    got = {sympy.expand(eq.lhs - eq.rhs) for eq in answer.values["equations"]}
    assert got == stated
    assert answer.agrees is True


def test_problem_6_is_refused_naming_the_unmatched_row(lesson: ma.Design) -> None:
    answer = unmatched_problem(lesson)
    error = answer.values["error"]
    assert isinstance(error, UnmatchedUncertaintyError)
    assert "plant.equations[0]" in str(error) and "dx1/dt" in str(error)
    assert f'"{error}"' in [line.text for line in answer.lines]  # the library's own message
    assert answer.agrees is True


def _lesson_rk4(gamma: float, *, dt: float = 1e-3, t_final: float = 20.0) -> tuple[float, ...]:
    """The lesson's closed loop (section 9) by classic RK4, written from the lesson's text:
    peak ||e||, final ||e|| and peak |u| over the samples t = 0, dt, ..., t_final."""
    th1, th2 = 1.2, -0.4
    P = np.array([[29 / 24, 1 / 8], [1 / 8, 5 / 24]])

    def r(t: float) -> float:
        return 0.8 * math.sin(0.7 * t) + 0.35 * math.sin(1.9 * t)

    def control(t: float, z: np.ndarray) -> tuple[float, float]:
        x1, x2, m1, m2, h1, h2 = z
        u = -4 * x1 - 3 * x2 + 4 * r(t) - (h1 * math.sin(x1) + h2 * x1 * x2)
        sigma = (x1 - m1) * P[0, 1] + (x2 - m2) * P[1, 1]  # e^T P b, b = [0, 1]
        return u, sigma

    def rhs(t: float, z: np.ndarray) -> np.ndarray:
        x1, x2, m1, m2, _, _ = z
        u, sigma = control(t, z)
        return np.array(
            [
                x2,
                th1 * math.sin(x1) + th2 * x1 * x2 + u,
                m2,
                -4 * m1 - 3 * m2 + 4 * r(t),
                gamma * math.sin(x1) * sigma,
                gamma * x1 * x2 * sigma,
            ]
        )

    z = np.array([0.8, -0.3, 0.0, 0.0, 0.0, 0.0])
    steps = round(t_final / dt)
    peak_e = peak_u = 0.0
    for k in range(steps + 1):
        t = k * dt
        peak_e = max(peak_e, math.hypot(z[0] - z[2], z[1] - z[3]))
        peak_u = max(peak_u, abs(control(t, z)[0]))
        if k == steps:
            break
        k1 = rhs(t, z)
        k2 = rhs(t + dt / 2, z + dt / 2 * k1)
        k3 = rhs(t + dt / 2, z + dt / 2 * k2)
        k4 = rhs(t + dt, z + dt * k3)
        z = z + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return peak_e, math.hypot(z[0] - z[2], z[1] - z[3]), peak_u


@pytest.fixture(scope="module")
def answers(lesson: ma.Design):
    return lesson_companion(lesson)


@pytest.mark.slow
def test_problem_7_numbers_match_an_independent_rk4(answers) -> None:
    answer = answers[6]
    assert answer.number == 7
    rows = answer.values["rows"]
    assert list(rows) == ["diag(2, 2)", "diag(8, 8)", "diag(30, 30)"]
    for label, gamma in zip(rows, (2.0, 8.0, 30.0), strict=True):
        peak_e, final_e, peak_u = _lesson_rk4(gamma)
        # Same method, step and samples: the two differ only by floating-point rounding over
        # 20000 steps (measured below 1e-12 relative); 1e-9 leaves room for summation order.
        assert rows[label]["peak_tracking_error"] == pytest.approx(peak_e, rel=1e-9)
        assert rows[label]["final_tracking_error"] == pytest.approx(final_e, rel=1e-9)
        assert rows[label]["peak_control"] == pytest.approx(peak_u, rel=1e-9)


def test_problem_5_zero_command_keeps_a_parameter_error(answers, lesson: ma.Design) -> None:
    answer = answers[4]
    assert answer.number == 5
    values = answer.values
    assert values["phi0"] == [0, 0] and values["law0"] == [0, 0]  # phi(0) = 0: no adaptation
    assert values["persistently_exciting"] is False
    assert values["pe_alpha"] < values["pe_threshold"]
    # e -> 0 (the run settles to rounding level) while ||thetatilde|| does not.
    assert values["final_tracking_error"] < 1e-8
    assert values["final_parameter_error"] > 0.5 * values["initial_parameter_error"]
    assert values["initial_parameter_error"] == pytest.approx(math.hypot(1.2, -0.4), rel=1e-15)
    assert answer.agrees is True


def test_all_seven_answers_in_order_and_printable(answers) -> None:
    assert [a.number for a in answers] == [1, 2, 3, 4, 5, 6, 7]
    assert all(a.agrees is True for a in answers if a.number != 7)
    assert answers[6].agrees is None  # the lesson gives guidance for problem 7, not a value
    text = "\n".join(map(str, answers))
    assert "Problem 4" in text and "29/24" in text and "UnmatchedUncertaintyError" in text


def test_missing_tables_say_so(lesson: ma.Design, P_exact) -> None:
    answers = lesson_problems(lesson, {}, P_exact=P_exact)
    assert answers[4].agrees is None and "not available" in answers[4].lines[-1].text
    assert answers[6].agrees is None and "not available" in answers[6].lines[0].text
    short = gain_sweep(lesson, [[2, 2], [8, 8]], keep_trajectories=False)
    assert "not available" in gain_problem(short).lines[0].text  # not problem 7's gains
    assert zero_command_problem(lesson, None).agrees is None


def test_the_study_applies_only_to_the_lesson(lesson: ma.Design) -> None:
    other = ma.load_scenario("pc-mrac-siso-lyapunov")
    assert "companion" in left_out(other)
    assert "companion" not in experiments_config(other).run
    assert COMPANION.applies(lesson, ExperimentsConfig()) is None
    assert "companion" in experiments_config(lesson).run
    context = StudyContext(nominal=None, certificates=None)  # type: ignore[arg-type]
    with pytest.raises(ScenarioError, match="lesson"):
        COMPANION.run(other, ExperimentsConfig(), context)
    with pytest.raises(ScenarioError, match="lesson"):
        lesson_companion(other)


def test_the_study_reuses_the_reports_runs(lesson: ma.Design, P_exact) -> None:
    context = StudyContext(
        nominal=None,  # type: ignore[arg-type]
        certificates=SimpleNamespace(lyapunov=SimpleNamespace(P_exact=P_exact)),  # type: ignore[arg-type]
    )
    table = COMPANION.run(lesson, ExperimentsConfig(), context)
    assert dict(table.meta["tables"]) == {}  # the report's excitation and gain sweep serve
    assert table.rows == ()  # summary.csv gains no rows
    assert [a.number for a in table.meta["symbolic"]] == [1, 2, 3, 4, 6]
    assert COMPANION.designs(lesson, ExperimentsConfig(), None) == []
    alone = ExperimentsConfig(run=("nominal", "companion"))
    assert len(COMPANION.designs(lesson, alone, None)) == 1  # the zero command's kernel
    other_gains = ExperimentsConfig(gammas=((1, 1), (8, 8)))
    from mrac_analysis.experiments.companion import _runs_lesson_gains

    assert not _runs_lesson_gains(lesson, other_gains)
    assert _runs_lesson_gains(lesson, ExperimentsConfig())


def test_excitation_table_is_the_one_problem_5_reads(lesson: ma.Design) -> None:
    table = excitation_study(lesson, keep_trajectories=False)
    answer = zero_command_problem(lesson, table)
    row = next(r for r in table.rows if r["run"] == "zero")
    assert answer.values["final_parameter_error"] == row["final_parameter_error"]
    assert answer.values["pe_threshold"] == table.meta["certificates"]["zero"].threshold
    # Issue 15's "PE on paper": the excitation page's table shows each row's threshold.
    from mrac_analysis.report.pages.excitation import zero_command_page

    figure = zero_command_page(table)
    cells = {
        (r, c): cell.get_text().get_text()
        for ax in figure.axes
        for drawn in ax.tables
        for (r, c), cell in drawn.get_celld().items()
    }
    header = [text for (r, c), text in sorted(cells.items()) if r == 0]
    column = header.index("threshold")
    for r, row in enumerate(table.rows, start=1):
        threshold = table.meta["certificates"][row["run"]].threshold
        assert cells[(r, column)] == f"{threshold:.4g}"
