"""The closed loop's equations in sympy (:mod:`mrac_analysis.equations`), checked against the
lesson's stated formulas, and each law's sympy rate checked against its numba update.

Expected values are typed from the lesson text (Chapter 18, Lesson 2, section 7): ``u = -4 x1 -
3 x2 + 4 r - thetahat1 sin x1 - thetahat2 x1 x2``, ``P = [[29/24, 1/8], [1/8, 5/24]]`` for
``Q = I``, ``e^T P b = e1/8 + 5 e2/24`` and ``thetahat_i_dot = gamma_i phi_i (e1/8 + 5 e2/24)``
with ``Gamma = diag(8, 8)``.
"""

from __future__ import annotations

from fractions import Fraction
from typing import Any

import numpy as np
import pytest
import sympy
from sympy.core.function import AppliedUndef
from test_laws import call, random_inputs, seed

import mrac_analysis as ma
from mrac_analysis.equations import (
    adaptation_signal,
    adaptive_law,
    control_law,
    control_law_terms,
    estimate_symbols,
    tracking_error_symbols,
)
from mrac_analysis.laws import LAWS, LawSymbols, law_from_options
from mrac_analysis.structure import exact_number

LESSON_P = ((Fraction(29, 24), Fraction(1, 8)), (Fraction(1, 8), Fraction(5, 24)))


def _named(expr: sympy.Expr) -> dict[str, sympy.Symbol]:
    return {s.name: s for s in expr.free_symbols}


def test_control_law_is_the_lessons(lesson: ma.Design) -> None:
    u = control_law(lesson)
    s = _named(u)
    x1, x2, r, t1, t2 = (s[n] for n in ("x1", "x2", "r", "theta1_hat", "theta2_hat"))
    stated = -4 * x1 - 3 * x2 + 4 * r - t1 * sympy.sin(x1) - t2 * x1 * x2
    assert sympy.simplify(u - stated) == 0
    assert sympy.Add(*control_law_terms(lesson)) == u
    assert lesson.control_law() == u  # Design's method is this function


def test_adaptation_signal_is_the_lessons(lesson: ma.Design) -> None:
    e1, e2 = tracking_error_symbols(lesson)
    stated = sympy.Rational(1, 8) * e1 + sympy.Rational(5, 24) * e2
    assert sympy.simplify(adaptation_signal(lesson, LESSON_P) - stated) == 0
    # The design's floating-point P: the same to rounding (scipy's Lyapunov solve).
    floating = sympy.expand(adaptation_signal(lesson) - stated)
    assert all(abs(float(c)) < 1e-12 for c in floating.as_coefficients_dict().values())


def test_gradient_adaptive_law_is_the_lessons(lesson: ma.Design) -> None:
    e1, e2 = tracking_error_symbols(lesson)
    sigma = sympy.Rational(1, 8) * e1 + sympy.Rational(5, 24) * e2
    rates = adaptive_law(lesson, sigma)
    s = _named(sympy.Add(*rates))
    x1, x2 = s["x1"], s["x2"]
    stated = (8 * sympy.sin(x1) * sigma, 8 * x1 * x2 * sigma)
    assert [sympy.simplify(a - b) for a, b in zip(rates, stated, strict=True)] == [0, 0]
    # Default sigma: adaptation_signal with the design's P.
    assert adaptive_law(lesson) == adaptive_law(lesson, adaptation_signal(lesson))
    assert [h.name for h in estimate_symbols(lesson)] == ["theta1_hat", "theta2_hat"]


def _dead_zone_scale(norm: float, width: float, *, smooth: bool) -> float:
    """Peterson & Narendra's switch, or the Lavretsky-Wise ramp 0 at d to 1 at 2 d."""
    if not smooth:
        return 0.0 if norm < width else 1.0
    return min(1.0, max(0.0, norm / width - 1.0))


def _switching_weight(norm: float, m0: float, *, smooth: bool) -> float:
    """Ioannou & Kokotovic's switching sigma: 0 up to M0, linear to 1 at 2 M0."""
    return min(1.0, max(0.0, norm / m0 - 1.0))


OPERATORS = {"mu": _dead_zone_scale, "w": _switching_weight}
"""The named scalar operators of the laws' rates, defined from their references."""

LAW_EXAMPLES = [
    pytest.param(name, options, id=f"{name}-{i}")
    for name, cls in LAWS.items()
    for i, options in enumerate(cls.examples(3))
]


@pytest.mark.parametrize(("name", "options"), LAW_EXAMPLES)
def test_rate_is_the_update(name: str, options: dict) -> None:
    """The report prints ``rate``; where it is plain algebra (no named operator such as
    ``Proj`` or the dead zone's ``mu``) it must evaluate to what the numba update computes."""
    p = 3
    law = law_from_options(name, options)
    theta_s = sympy.Matrix(sympy.symbols(f"t1:{p + 1}"))
    phi_s = sympy.Matrix(sympy.symbols(f"f1:{p + 1}"))
    e_s = sympy.Matrix(sympy.symbols("e1:3"))
    sigma_s = sympy.Symbol("s")
    rng = np.random.default_rng(seed("rate", name, repr(options)))
    theta, phi, _, sigma, gamma = random_inputs(rng, p)
    e = rng.normal(size=2)
    gamma_s = sympy.Matrix([[exact_number(float(v)) for v in row] for row in gamma])
    rate = law.rate(LawSymbols(theta_hat=theta_s, phi=phi_s, sigma=sigma_s, gamma=gamma_s, e=e_s))
    assert rate.shape == (p, 1)
    operators = {f.func.__name__ for expr in rate for f in expr.atoms(AppliedUndef)}
    if operators - set(OPERATORS):
        pytest.skip(f"{law.describe()}: its rate names the operator {sorted(operators)}")
    values = {sigma_s: exact_number(sigma)}
    values.update({s: exact_number(float(v)) for s, v in zip(theta_s, theta, strict=True)})
    values.update({s: exact_number(float(v)) for s, v in zip(phi_s, phi, strict=True)})
    values.update({s: exact_number(float(v)) for s, v in zip(e_s, e, strict=True)})
    smooth = bool(getattr(law, "smooth", False))

    def defined(call: sympy.Expr) -> sympy.Expr:
        args = [float(a) for a in call.args]
        return sympy.Float(OPERATORS[call.func.__name__](*args, smooth=smooth), 30)

    evaluated = [expr.subs(values) for expr in rate]
    evaluated = [expr.replace(lambda a: isinstance(a, AppliedUndef), defined) for expr in evaluated]
    expected = np.array([float(expr) for expr in evaluated])
    got = call(law, theta, phi, e, sigma, gamma, law.pack(p))
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12 * np.max(np.abs(expected)))


def test_title_page_prints_the_laws_own_rate(lesson: ma.Design) -> None:
    """The title page asks the law for its update: sigma-modification's leakage ``-s Gamma
    thetahat`` (here ``-8/10 thetahat_i`` for ``s = 0.1``, ``Gamma = 8 I``) appears there, the
    gradient page keeps the lesson's boxed law."""
    from types import SimpleNamespace

    from mrac_analysis.report.pages.title import title_page
    from mrac_analysis.scenario import design_with

    certificates: Any = SimpleNamespace(lyapunov=ma.lyapunov_certificate(lesson))
    lines = {}
    designs = {
        "gradient": lesson,
        "sigma": design_with(lesson, {"adaptation.law": "sigma", "adaptation.sigma": 0.1}),
    }
    for law, design in designs.items():
        figure = title_page(design, certificates, {})
        lines[law] = [t.get_text() for t in figure.texts if t.get_text().startswith(r"$\dot{\hat")]
    assert lines["gradient"] == [
        r"$\dot{\hat{\theta}}_{1} = 8 \sigma_e \sin{\left(x_{1} \right)}$",
        r"$\dot{\hat{\theta}}_{2} = 8 \sigma_e x_{1} x_{2}$",
    ]
    assert lines["sigma"] == [
        r"$\dot{\hat{\theta}}_{1} = 8 \sigma_e \sin{\left(x_{1} \right)}"
        r" - \frac{4 \hat{\theta}_{1}}{5}$",
        r"$\dot{\hat{\theta}}_{2} = 8 \sigma_e x_{1} x_{2} - \frac{4 \hat{\theta}_{2}}{5}$",
    ]


@pytest.mark.parametrize("name", [n for n, cls in LAWS.items() if cls.option_specs])
def test_docs_show_each_laws_option_table(name: str) -> None:
    """docs/laws.md prints the table the law's declarations give (edit the Option, not the doc)."""
    from pathlib import Path

    from mrac_analysis.laws.options import options_table

    docs = (Path(__file__).parents[1] / "docs" / "laws.md").read_text(encoding="utf-8")
    assert f"`{name}`:\n\n{options_table(LAWS[name].option_specs)}\n" in docs
