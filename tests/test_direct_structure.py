"""The direct form's structure analysis, schema and kernel (issue 13), one input.

Expected numbers are closed forms of the matching equations (``A + B Lambda kx*^T = Am``,
``B Lambda kr* = bm``) or an independent ``solve_ivp`` (DOP853, rtol 1e-11) of the equations as
written in Lavretsky & Wise (2013, ch. 9) and python-control's ``mrac_siso_mit.py``, compared
at a tolerance well above its error and far below the signals (1e-7 at dt = 1e-3 where RK4's
global error is ~1e-9; kinks of ``abs`` are integrated by both without special care).
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import mrac_analysis as ma
from mrac_analysis.exceptions import (
    NotLinearInParametersError,
    ScenarioError,
    StructureError,
    UnmatchedUncertaintyError,
)
from mrac_analysis.scenario import design_with

FIRST_ORDER = {
    "name": "first-order-direct",
    "plant": {
        "states": ["x"],
        "inputs": ["u"],
        "parameters": {"a": -1.0, "b": {"value": 0.5, "min": 0.05}},
        "equations": ["a*x + b*u"],
    },
    "reference_model": {"A": [[-2]], "B": [[2]]},
    "command": {"r": "sin(0.7*t) + 0.5"},
    "adaptation": {"gamma_x": [4], "gamma_r": [3], "Q": [[4]]},
    "simulation": {"dt": 0.001, "t_final": 10.0},
}

WING_ROCK = {
    "name": "wing-rock-unknown-L",
    "plant": {
        "states": ["x1", "x2"],
        "input": "u",
        "parameters": {
            "L": {"value": 3.0, "min": 0.5},
            "w1": 0.2314,
            "w2": 0.6918,
            "w3": -0.6245,
            "w4": 0.0095,
            "w5": 0.0214,
            "c": 0.7,
        },
        "equations": [
            "x2",
            "L*(u + w1*x1 + w2*x2 + w3*abs(x1)*x2 + w4*abs(x2)*x2 + w5*x1**3) + c*sin(x1)",
        ],
        "initial_state": [0.5, 0.0],
    },
    "reference_model": {"A": [[0, 1], [-4, -2.8]], "B": [0, 4]},
    "command": {"r": "sin(0.5*t)"},
    "adaptation": {"gamma": [10, 10, 10, 10], "gamma_x": [5, 5], "gamma_r": 5},
    "simulation": {"dt": 0.001, "t_final": 8.0},
}


def _doc(base, **changes):
    doc = copy.deepcopy(base)
    for dotted, value in changes.items():
        node = doc
        *head, leaf = dotted.split("__")
        for part in head:
            node = node.setdefault(part, {})
        node[leaf] = value
    return doc


def test_first_order_decomposition_and_ideal_gains() -> None:
    design = ma.load_scenario(FIRST_ORDER)
    plant = design.structure
    assert plant.form == "direct" and str(plant.input_gain) == "b"
    assert plant.Lambda == 0.5 and plant.gain_sign == 1.0
    np.testing.assert_array_equal(plant.b, [1.0])
    np.testing.assert_array_equal(plant.A, [[-1.0]])
    assert plant.adapted == ("kx", "kr")
    # closed form: kx* = (am - a)/b, kr* = bm/b (python-control's mrac_siso_lyapunov.py)
    assert design.gains.kx[0] == pytest.approx((-2 - -1) / 0.5, rel=1e-15)
    assert design.gains.kr == pytest.approx(2 / 0.5, rel=1e-15)
    np.testing.assert_array_equal(plant.theta, [design.gains.kx[0], design.gains.kr])
    np.testing.assert_array_equal(design.gamma, np.diag([4.0, 3.0]))


def test_wing_rock_terms_are_sorted_by_what_multiplies_them() -> None:
    design = ma.load_scenario(WING_ROCK)
    plant = design.structure
    # L*w1*x1, L*w2*x2 are unknown entries of A (absorbed by kx); c*sin(x1) without L is a
    # Theta entry c/L; the nonlinear L*w_k terms are Theta entries w_k.
    assert plant.theta_names == ("w3", "w4", "w5", "c_over_L")
    assert [str(phi) for phi in plant.regressor] == [
        "x2*Abs(x1)",
        "x2*Abs(x2)",
        "x1**3",
        "sin(x1)",
        "-x1",
        "-x2",
        "-r",
    ]
    np.testing.assert_allclose(plant.theta[:4], [-0.6245, 0.0095, 0.0214, 0.7 / 3.0], rtol=1e-15)
    np.testing.assert_allclose(plant.A, [[0, 1], [3 * 0.2314, 3 * 0.6918]], rtol=1e-15)
    # A + B L kx*^T = Am row 2: 3 (w1 + kx1) = -4, 3 (w2 + kx2) = -2.8; B L kr* = 4
    np.testing.assert_allclose(design.gains.kx, [-4 / 3 - 0.2314, -2.8 / 3 - 0.6918], rtol=1e-13)
    assert design.gains.kr == pytest.approx(4 / 3, rel=1e-14)


def _wing_rock_reference(design, t_eval):
    """The closed loop written out from the equations, sharing nothing with the kernel."""
    L, w1, w2, w3, w4, w5, c = 3.0, 0.2314, 0.6918, -0.6245, 0.0095, 0.0214, 0.7
    P = design.P
    Am = np.array([[0, 1], [-4, -2.8]])
    bm = np.array([0, 4.0])

    def rhs(t, z):
        x, xm, th, kx, kr = z[:2], z[2:4], z[4:8], z[8:10], z[10]
        r = np.sin(0.5 * t)
        x1, x2 = x
        phi = np.array([x2 * abs(x1), x2 * abs(x2), x1**3, np.sin(x1)])
        u = kx @ x + kr * r - th @ phi
        sigma = (x - xm) @ P @ np.array([0.0, 1.0])
        dx = [
            x2,
            L * (u + w1 * x1 + w2 * x2 + w3 * abs(x1) * x2 + w4 * abs(x2) * x2 + w5 * x1**3)
            + c * np.sin(x1),
        ]
        return [*dx, *(Am @ xm + bm * r), *(10 * phi * sigma), *(-5 * x * sigma), -5 * r * sigma]

    z0 = [0.5, 0.0] + [0.0] * 9
    return solve_ivp(
        rhs, (0, t_eval[-1]), z0, t_eval=t_eval, method="DOP853", rtol=1e-11, atol=1e-12
    ).y


def test_wing_rock_run_matches_an_independent_integration() -> None:
    design = ma.load_scenario(WING_ROCK)
    run = ma.simulate(design)
    every = slice(None, None, 50)
    y = _wing_rock_reference(design, run.t[every])
    np.testing.assert_allclose(run.x[every], y[:2].T, atol=1e-7)
    np.testing.assert_allclose(run.theta_hat[every], y[4:8].T, atol=1e-7)
    np.testing.assert_allclose(run.kx_hat[every], y[8:10].T, atol=1e-7)
    np.testing.assert_allclose(run.kr_hat[every], y[10], atol=1e-7)
    # the CSV appends the gains, the estimate holds all three blocks
    assert run.columns[-3:] == ["kx_hat1", "kx_hat2", "kr_hat"]
    np.testing.assert_array_equal(run.estimate[:, 4:6], run.kx_hat)
    # V = e^T P e + |L| w~^T Gamma^-1 w~ never increases under the gradient law (to rounding)
    assert np.max(np.diff(run.V)) <= 1e-9 * run.V[0]


def test_mit_rule_is_python_controls_equations() -> None:
    """python-control examples/mrac_siso_mit.py: x1' = Am x1 + Am r, kr' = -gam x1 e sgnB,
    x3' = Am x3 + Am x, kx' = -gam x3 e sgnB with e = xm - x, here with gam = 1 and P B = 1."""
    doc = _doc(
        FIRST_ORDER,
        adaptation={"law": "mit", "filter_pole": 2, "gamma_x": [1], "gamma_r": [1], "Q": [[4]]},
    )
    run = ma.simulate(ma.load_scenario(doc))
    A, B, Am, Bm, gam = -1.0, 0.5, -2.0, 2.0, 1.0

    def rhs(t, z):
        x, xm, x1, kr, x3, kx = z
        r = np.sin(0.7 * t) + 0.5
        e = xm - x
        return [
            A * x + B * (kx * x + kr * r),
            Am * xm + Bm * r,
            Am * x1 + Am * r,
            -gam * x1 * e,
            Am * x3 + Am * x,
            -gam * x3 * e,
        ]

    y = solve_ivp(rhs, (0, 10), [0.0] * 6, t_eval=run.t, method="DOP853", rtol=1e-11, atol=1e-12).y
    np.testing.assert_allclose(run.x[:, 0], y[0], atol=1e-9)
    np.testing.assert_allclose(run.kr_hat, y[3], atol=1e-9)
    np.testing.assert_allclose(run.kx_hat[:, 0], y[5], atol=1e-9)


def test_a_matched_disturbance_enters_with_the_unknown_gain() -> None:
    doc = _doc(FIRST_ORDER, uncertainty={"matched": "0.3*sin(2*t)"})
    run = ma.simulate(ma.load_scenario(doc))
    P = 1.0  # -2 P - 2 P = -4

    def rhs(t, z):
        x, xm, kx, kr = z
        r = np.sin(0.7 * t) + 0.5
        u = kx * x + kr * r
        s = (x - xm) * P
        return [-x + 0.5 * (u + 0.3 * np.sin(2 * t)), -2 * xm + 2 * r, -4 * x * s, -3 * r * s]

    y = solve_ivp(rhs, (0, 10), [0.0] * 4, t_eval=run.t, method="DOP853", rtol=1e-11, atol=1e-12).y
    np.testing.assert_allclose(run.x[:, 0], y[0], atol=1e-9)
    np.testing.assert_allclose(run.kr_hat, y[3], atol=1e-9)


def test_a_known_time_varying_term_is_cancelled() -> None:
    doc = _doc(FIRST_ORDER, plant__equations=["a*x + b*(u + 2*cos(3*t))"])
    design = ma.load_scenario(doc)
    assert str(design.structure.h) == "2*cos(3*t)"
    run = ma.simulate(design)
    # with h cancelled exactly, the loop is the first-order loop without it
    reference = ma.simulate(ma.load_scenario(FIRST_ORDER))
    np.testing.assert_allclose(run.x, reference.x, atol=1e-12)


@pytest.mark.parametrize(
    "changes, error, message",
    [
        (
            {"plant__parameters": {"a": -1.0, "b": 0.5}},
            StructureError,
            r"plant\.parameters\.b: multiplies the input u, so its sign must be known",
        ),
        (
            {"plant__parameters": {"a": -1.0, "b": {"value": 0.5, "min": -1, "max": 1}}},
            StructureError,
            "its sign must be known",
        ),
        (
            {"plant__parameters": {"a": -1.0, "b": {"value": 0.5, "min": 0.6}}},
            ScenarioError,
            r"plant\.parameters\.b: the true value 0\.5 lies outside the declared bounds",
        ),
        (
            {"plant__parameters": {"a": -1.0, "b": {"value": 0.5, "low": 0.1}}},
            ScenarioError,
            r"plant\.parameters\.b.*low",
        ),
        (
            {
                "plant__parameters": {"a": -1.0, "b": {"value": 0.5, "min": 0.1}, "c": 1.0},
                "plant__equations": ["a*x + b*c*u"],
            },
            StructureError,
            "one unknown parameter",
        ),
        (
            # Several inputs are analysed (issue 13); one that no equation uses controls nothing.
            {"plant__inputs": ["u", "v"]},
            StructureError,
            "the input v appears in no equation",
        ),
        (
            {"adaptation": {"gamma_x": [4]}},
            ScenarioError,
            r"adaptation\.gamma_r: required",
        ),
        (
            {"adaptation": {"gamma_x": [4], "gamma_r": [4], "gamma": [1]}},
            ScenarioError,
            r"adaptation\.gamma: the plant has no nonlinear term",
        ),
        (
            {"plant__equations": ["a*x*sin(t) + b*u"]},
            StructureError,
            "time t may appear only in known terms",
        ),
    ],
)
def test_refusals_name_the_key(changes, error, message) -> None:
    with pytest.raises(error, match=message):
        ma.load_scenario(_doc(FIRST_ORDER, **changes))


def test_unknown_entry_of_A_where_the_input_does_not_reach() -> None:
    doc = _doc(
        WING_ROCK,
        plant__equations=["x2 + w1*x1", "L*(u + w3*abs(x1)*x2) + c*sin(x1)"],
    )
    with pytest.raises(UnmatchedUncertaintyError, match="an unknown entry of A in a row B"):
        ma.load_scenario(doc)


def test_the_gain_twice_is_not_linear() -> None:
    doc = _doc(FIRST_ORDER, plant__equations=["a*x + b*u + b**2*x"])
    with pytest.raises(NotLinearInParametersError, match="not linear in the input gain b"):
        ma.load_scenario(doc)


def test_direct_keys_on_a_known_gain_plant_are_refused() -> None:
    lesson = ma.load_scenario()
    with pytest.raises(ScenarioError, match=r"adaptation\.gamma_x: only for a plant whose input"):
        design_with(lesson, {"adaptation.gamma_x": [1, 1]})
    with pytest.raises(ScenarioError, match="law 'mit' adapts the state and command gains"):
        design_with(lesson, {"adaptation.law": "mit", "adaptation.filter_pole": 2})


def test_an_edit_of_a_bounded_parameter_keeps_its_bounds() -> None:
    design = ma.load_scenario(FIRST_ORDER)
    edited = design_with(design, {"plant.parameters.b": 0.25})
    assert edited.document["plant"]["parameters"]["b"] == {"value": 0.25, "min": 0.05}
    assert edited.gains.kr == pytest.approx(2 / 0.25, rel=1e-15)
    with pytest.raises(ScenarioError, match="outside the declared bounds"):
        design_with(design, {"plant.parameters.b": -0.25})


def test_sweep_over_the_gain_rebuilds_the_ideal_gains() -> None:
    design = ma.load_scenario(_doc(FIRST_ORDER, simulation={"dt": 0.001, "t_final": 2.0}))
    from mrac_analysis.sweep import sweep

    table = sweep(design, grid={"plant.parameters.b": [0.25, 1.0]})
    rows = list(table.rows)
    assert len(rows) == 2
    for value in (0.25, 1.0):
        single = ma.simulate(design_with(design, {"plant.parameters.b": value}))
        assert any(
            abs(row["final_parameter_error"] - single.metrics().final_parameter_error) == 0.0
            for row in rows
        ), value


def test_projection_defaults_to_the_box_the_declared_bounds_imply() -> None:
    """kx* = (-2 - a)/b and kr* = 2/b over a in [-2, 0], b in [0.25, 1]: kx* in [-8, 0],
    kr* in [2, 8], widened to contain the initial estimate kr(0) = 1 (closed form)."""
    doc = _doc(
        FIRST_ORDER,
        plant__parameters={
            "a": {"value": -1.0, "min": -2.0, "max": 0.0},
            "b": {"value": 0.5, "min": 0.25, "max": 1.0},
        },
        adaptation={"law": "projection", "gamma_x": [4], "gamma_r": [3], "initial_kr": 1.0},
    )
    design = ma.load_scenario(doc)
    assert design.law.lower == pytest.approx((-8.0, 1.0), rel=1e-15)
    assert design.law.upper == pytest.approx((0.0, 8.0), rel=1e-15)
    from mrac_analysis.laws import LAWS

    box = LAWS["projection"].comparison_options(design)
    assert box == {"lower": [-8.0, 1.0], "upper": [0.0, 8.0]}
    # a known input gain: the declared box itself; unbounded: the old ball from the true theta
    lesson = ma.load_scenario()
    bounded = design_with(
        lesson,
        {
            "plant.parameters.theta1": {"value": 1.2, "min": 0.0, "max": 2.0},
            "plant.parameters.theta2": {"value": -0.4, "min": -1.0, "max": 0.0},
        },
    )
    assert LAWS["projection"].comparison_options(bounded) == {
        "lower": [0.0, -1.0],
        "upper": [2.0, 0.0],
    }
    assert "bound" in LAWS["projection"].comparison_options(lesson)


@pytest.mark.parametrize("command", ["step(t - 0.5)", "2*square(pi*t) + sawtooth(pi*t)"])
def test_jumps_on_the_grid_are_integrated_exactly(command) -> None:
    """xm' = -2 xm + 2 r for a piecewise command: each RK4 step sees one smooth piece (its last
    stage reads the left limit at a jump that ends it), so the reference model matches the
    closed form to RK4's error on smooth pieces (~1e-12 here, against dt/3 = 3e-4 when the last
    stage reads the value after the jump)."""
    doc = _doc(FIRST_ORDER, command={"r": command}, simulation={"dt": 0.001, "t_final": 3.0})
    run = ma.simulate(ma.load_scenario(doc))
    t = run.t
    if command.startswith("step"):
        exact = np.where(t < 0.5, 0.0, 1.0 - np.exp(-2.0 * (t - 0.5)))
    else:
        # on [k, k+1): square(pi t) = +1, -1, +1 and sawtooth(pi t) = t - 1, t - 1, t - 3, so
        # r = a_k + t with a = (1, -3, -1); xm' = -2 xm + 2 (a + t) has the particular solution
        # a + t - 1/2, and each piece starts from the previous one's end value
        exact = np.empty_like(t)
        start = 0.0
        for k, a in enumerate((1.0, -3.0, -1.0)):
            mask = (t >= k) & (t < k + 1) if k < 2 else t >= k
            particular = a + t[mask] - 0.5
            exact[mask] = particular + (start - (a + k - 0.5)) * np.exp(-2.0 * (t[mask] - k))
            start = a + k + 0.5 + (start - (a + k - 0.5)) * np.exp(-2.0)
    np.testing.assert_allclose(run.xm[:, 0], exact, atol=1e-9)
