"""The structure analysis of several inputs (issue 13):
``xdot = A x + B Lambda (u + h + Theta^T Phi)``.

Every expected number is computed here independently from the equations as written (numpy
solves of the matching equations on the rows B reaches, the model's coefficients read off by
hand), never from the analysis itself; tolerances are stated where floats are compared.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy

from mrac_analysis.exceptions import MatchingError, StructureError, UnmatchedUncertaintyError
from mrac_analysis.structure_direct import analyse_direct
from mrac_analysis.structure_inputs import analyse_inputs, matching_gains

T = sympy.Symbol("t", real=True)
beta, p, r = sympy.symbols("beta p r", real=True)
da, dr = sympy.symbols("da dr", real=True)
Lb, Nb, l1, l2, k1 = sympy.symbols("Lb Nb l1 l2 k1", real=True)

# A lateral-directional aircraft model (sideslip, roll rate, yaw rate; aileron, rudder) with
# unknown roll and yaw stiffness Lb, Nb, control effectiveness Lambda = diag(l1, l2) =
# diag(0.7, 0.5) and a nonlinear roll damping term k1 |beta| p.
TRUE = {Lb: -8.0, Nb: 3.0, l1: 0.7, l2: 0.5, k1: 0.4}
BOUNDS = {l1: (0.1, 2.0), l2: (0.1, 2.0)}
EQUATIONS = [
    sympy.sympify("-0.3*beta + 0.05*p - r", locals={"beta": beta, "p": p, "r": r}),
    Lb * beta - 2 * p + sympy.Rational(1, 2) * r + k1 * abs(beta) * p + 10 * l1 * da + 2 * l2 * dr,
    Nb * beta - sympy.Rational(1, 20) * p - sympy.Rational(2, 5) * r - l1 * da / 2 - 3 * l2 * dr,
]
B_TRUE = np.array([[0.0, 0.0], [10.0, 2.0], [-0.5, -3.0]])
A_TRUE = np.array([[-0.3, 0.05, -1.0], [-8.0, -2.0, 0.5], [3.0, -0.05, -0.4]])


def _aircraft(**changes):
    equations = changes.pop("equations", EQUATIONS)
    bounds = changes.pop("bounds", BOUNDS)
    return analyse_inputs((beta, p, r), (da, dr), TRUE, equations, bounds=bounds, time=T)


def test_the_aircraft_model_is_decomposed_into_B_Lambda_A_and_Theta():
    plant = _aircraft()
    # B and Lambda read off the equations by hand; A's entries are exact decimals (1e-15:
    # one rounding of a float conversion).
    np.testing.assert_array_equal(plant.B, B_TRUE)
    np.testing.assert_array_equal(plant.Lambda, [0.7, 0.5])
    np.testing.assert_array_equal(plant.signs, [1.0, 1.0])
    np.testing.assert_allclose(plant.A, A_TRUE, rtol=1e-15, atol=1e-15)
    assert plant.unknown_A.tolist() == [
        [False, False, False],
        [True, False, False],
        [True, False, False],
    ]
    assert plant.gains == (l1, l2)
    assert plant.h == (0, 0)
    assert plant.Phi == (abs(beta) * p,)
    # Theta*: B Lambda Theta*^T Phi = [0, k1 |beta| p, 0], solved on the two rows B reaches.
    expected = np.linalg.solve(B_TRUE[1:] * [0.7, 0.5], [0.4, 0.0])
    np.testing.assert_allclose(plant.Theta[0], expected, rtol=1e-14)
    assert plant.adapted == ("theta", "kx", "kr")


def test_the_ideal_gains_solve_the_matching_equations():
    plant = _aircraft()
    Am = np.array([[-0.3, 0.05, -1.0], [-1.0, -4.0, 0.0], [2.0, 0.0, -3.0]])
    Bm = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 3.0]])
    Kx, Kr = matching_gains(plant.A, plant.B * plant.Lambda, Am, Bm)
    # Independently: (B Lambda)_R Kx^T = (Am - A)_R on the reached rows R = (p, r); the beta
    # row matches by construction. 1e-12: two 2x2 solves of entries of order 10.
    BL = B_TRUE[1:] * [0.7, 0.5]
    np.testing.assert_allclose(Kx.T, np.linalg.solve(BL, (Am - A_TRUE)[1:]), rtol=1e-12)
    np.testing.assert_allclose(Kr.T, np.linalg.solve(BL, Bm[1:]), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(A_TRUE + B_TRUE * [0.7, 0.5] @ Kx.T, Am, atol=1e-12)
    bad_Am = Am.copy()
    bad_Am[0, 0] = -1.0  # the sideslip row no input reaches
    with pytest.raises(MatchingError, match=r"reference_model.A: .*rows \[0\]"):
        matching_gains(plant.A, plant.B * plant.Lambda, bad_Am, Bm)
    with pytest.raises(MatchingError, match=r"reference_model\.B"):
        matching_gains(
            plant.A, plant.B * plant.Lambda, Am, np.array([[1.0, 0.0], [4.0, 0.0], [0.0, 3.0]])
        )


def test_one_input_gives_what_the_one_input_analysis_gives_on_wing_rock():
    phi_, p_, u = sympy.symbols("phi p u", real=True)
    L, t1, t2, t3, t4, t5 = sympy.symbols("L_delta theta1 theta2 theta3 theta4 theta5", real=True)
    values = {L: 3.0, t1: 0.2314, t2: 0.6918, t3: -0.6245, t4: 0.0095, t5: 0.0214}
    equations = [
        p_,
        L * (u + t1 * phi_ + t2 * p_ + t3 * abs(phi_) * p_ + t4 * abs(p_) * p_ + t5 * phi_**3),
    ]
    bounds = {L: (0.5, np.inf)}
    multi = analyse_inputs((phi_, p_), (u,), values, equations, bounds=bounds, time=T)
    gains = [sympy.diff(f, u) for f in equations]
    single = analyse_direct(
        (phi_, p_), u, values, equations, gains, bounds=bounds, time=sympy.Symbol("t", real=True)
    )
    np.testing.assert_array_equal(multi.A, single.A)
    np.testing.assert_array_equal(multi.B[:, 0], single.b)
    assert multi.Lambda[0] == single.Lambda
    assert multi.Phi == tuple(single.regressor[: single.n_theta])
    # The published coefficients theta3..theta5 (L&W's wing rock), exact decimals.
    np.testing.assert_array_equal(multi.Theta[:, 0], [-0.6245, 0.0095, 0.0214])


def test_a_known_input_column_has_unit_gain_and_known_terms_go_to_h():
    x1, x2, u1, u2, a, g = sympy.symbols("x1 x2 u1 u2 a g", real=True)
    equations = [u1 + sympy.sin(x1), g * (u2 + a * x1**3) + g * sympy.cos(T)]
    plant = analyse_inputs(
        (x1, x2), (u1, u2), {a: 2.0, g: 4.0}, equations, bounds={g: (1.0, 10.0)}, time=T
    )
    assert plant.gains == (None, g)
    np.testing.assert_array_equal(plant.Lambda, [1.0, 4.0])
    # Column 1 is known: sin(x1) is its h; column 2: g cos(t) is g h_2, a x1^3 has ideal a.
    assert plant.h == (sympy.sin(x1), sympy.cos(T))
    assert plant.Phi == (x1**3,)
    np.testing.assert_array_equal(plant.Theta, [[0.0, 2.0]])


@pytest.mark.parametrize(
    ("equations", "bounds", "error", "message"),
    [
        (None, {l1: (-1.0, 2.0), l2: (0.1, 2.0)}, StructureError, r"plant.parameters.l1: .*sign"),
        (
            [EQUATIONS[0] + Nb * beta, EQUATIONS[1], EQUATIONS[2]],
            None,
            UnmatchedUncertaintyError,
            r"\[0\].*Nb acts in dbeta/dt, which no input reaches",
        ),
        (
            [EQUATIONS[0], EQUATIONS[1], EQUATIONS[1]],
            None,
            StructureError,
            "rank 1 < 2 inputs",
        ),
        (
            [EQUATIONS[0], EQUATIONS[1] + Lb * l1 * da, EQUATIONS[2]],
            None,
            StructureError,
            "holds 2 unknown parameters",
        ),
        (
            [EQUATIONS[0], EQUATIONS[1], EQUATIONS[2] + sympy.sin(Nb * beta)],
            None,
            Exception,
            "not linear",
        ),
    ],
)
def test_refusals_name_the_key_and_the_reason(equations, bounds, error, message):
    with pytest.raises(error, match=message):
        _aircraft(equations=equations or EQUATIONS, bounds=bounds or BOUNDS)


def test_a_nonlinear_term_outside_the_range_of_B_is_unmatched():
    x1, x2, x3, u1, u2, g = sympy.symbols("x1 x2 x3 u1 u2 g", real=True)
    # B = [[1, 0], [0, 1], [1, 1]]: x1^2 in row 1 alone leaves the range (row 3 would need it).
    equations = [g * u1 + x1**2, u2, g * u1 + u2]
    with pytest.raises(UnmatchedUncertaintyError, match="range of B"):
        analyse_inputs((x1, x2, x3), (u1, u2), {g: 2.0}, equations, bounds={g: (1.0, 3.0)}, time=T)
