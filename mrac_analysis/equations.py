"""The closed loop's equations as sympy expressions, built once from a Design's data.

The report typesets these and the tests check them against the lesson; nothing else writes them
again. The symbols: ``x1..xn`` and the parameters are the plant's own (with its assumptions),
``r`` the command, ``e1..en`` the tracking error, ``<theta_i>_hat`` the estimate.

- :func:`control_law_terms` / :func:`control_law`: ``u = kx*^T x + kr* r - h(x) - thetahat^T
  phi(x)`` (lesson section 3);
- :func:`adaptation_signal`: ``sigma_e = e^T P b`` (section 5; ``e^T P B sgn(Lambda)`` in the
  direct form, whose estimate ``[Theta; kx; kr]`` multiplies the regressor ``[Phi; -x; -r]``);
- :func:`adaptive_law`: ``thetahat_dot``, the design's law's own update
  (:meth:`~mrac_analysis.laws.AdaptiveLaw.rate`; for the gradient law ``Gamma phi(x) e^T P b``).
"""

from __future__ import annotations

from collections.abc import Sequence
from fractions import Fraction
from typing import TYPE_CHECKING, Any

import sympy

from .laws.base import LawSymbols
from .structure import exact_number

if TYPE_CHECKING:
    from .design import Design

__all__ = [
    "adaptation_signal",
    "adaptive_law",
    "control_law",
    "control_law_terms",
    "estimate_symbols",
    "tracking_error_symbols",
]


def estimate_symbols(design: Design) -> tuple[sympy.Symbol, ...]:
    """``thetahat_i`` as symbols ``<theta_i>_hat`` (``theta1_hat``, ...)."""
    return tuple(sympy.Symbol(f"{th.name}_hat") for th in design.plant.parameters)


def tracking_error_symbols(design: Design) -> tuple[sympy.Symbol, ...]:
    """``e_i = x_i - xm_i`` as symbols ``e1..en``."""
    return tuple(sympy.Symbol(f"e{i + 1}") for i in range(design.plant.n_states))


def control_law_terms(design: Design, channel: int = 0) -> tuple[sympy.Expr, ...]:
    """The terms of ``u = kx^T x + kr r - h(x) - thetahat^T phi(x)`` in the lesson's order
    (section 3), zero terms left out; ``thetahat_i`` are symbols ``<theta_i>_hat``. With
    several inputs, those of input ``channel``."""
    plant = design.plant
    if plant.is_direct:
        return _direct_control_law_terms(design, channel)
    r = sympy.Symbol("r")
    kx = [exact_number(float(k)) for k in design.gains.kx]
    terms = [k * x for k, x in zip(kx, plant.states, strict=True)]
    terms += [exact_number(float(design.gains.kr)) * r, -plant.h]
    terms += [-h * phi for h, phi in zip(estimate_symbols(design), plant.regressor, strict=True)]
    return tuple(term for term in terms if term != 0)


def _direct_control_law_terms(design: Design, channel: int) -> tuple[sympy.Expr, ...]:
    """``u = kx_hat^T x + kr_hat r - h(x, t) - Theta_hat^T Phi(x)``: the direct form's estimate
    ``[Theta; kx; kr]`` times its regressor ``[Phi; -x; -r]``, in the lesson's term order (of
    input ``channel``: its block of the estimate and its known term)."""
    plant = design.plant
    width = len(plant.regressor)
    hats = estimate_symbols(design)[channel * width : (channel + 1) * width]
    products = [-h * phi for h, phi in zip(hats, plant.regressor, strict=True)]
    _, start, stop = plant.block("theta")
    known = plant.h[channel] if plant.n_inputs > 1 else plant.h
    ordered = [*products[stop:], -known, *products[start:stop]]
    return tuple(term for term in ordered if term != 0)


def control_law(design: Design) -> sympy.Expr:
    """``u = kx^T x + kr r - h(x) - thetahat^T phi(x)`` with ``thetahat_i`` symbols."""
    return sympy.Add(*control_law_terms(design))


def _exact(value: Any) -> Any:
    return (
        sympy.Rational(value.numerator, value.denominator) if isinstance(value, Fraction) else value
    )


def _exact_matrix(values: Any) -> sympy.Matrix:
    """Fractions as rationals (an exact ``P``), floats as they are."""
    return sympy.Matrix([[_exact(v) for v in row] for row in values])


def adaptation_signal(design: Design, P: Sequence[Sequence[Any]] | None = None) -> sympy.Expr:
    """``sigma_e = e^T P b`` in the symbols ``e1..en`` (lesson section 5).

    Parameters
    ----------
    design : Design
    P : matrix, optional
        The Lyapunov matrix; rows of :class:`fractions.Fraction` give exact rationals (e.g. a
        certificate's ``P_exact``). Default: the design's floating-point ``P``.
    """
    p_mat = _exact_matrix(design.P.tolist() if P is None else P)
    b = sympy.Matrix([exact_number(float(v)) for v in design.plant.sigma_direction])
    e = sympy.Matrix([tracking_error_symbols(design)])
    return (e * p_mat * b)[0, 0]


def adaptive_law(design: Design, sigma: sympy.Expr | None = None) -> tuple[sympy.Expr, ...]:
    """``thetahat_dot``, one expression per parameter: the design's adaptive law's own update
    (:meth:`~mrac_analysis.laws.AdaptiveLaw.rate`) with the design's ``Gamma`` and regressor.

    Parameters
    ----------
    design : Design
    sigma : sympy.Expr, optional
        What stands for ``e^T P b``: a symbol (the report prints ``sigma_e``) or the expression
        of :func:`adaptation_signal` (the default).
    """
    plant = design.plant
    gamma = sympy.Matrix([[exact_number(float(v)) for v in row] for row in design.gamma])
    symbols = LawSymbols(
        theta_hat=sympy.Matrix(estimate_symbols(design)),
        phi=sympy.Matrix(plant.regressor),
        sigma=adaptation_signal(design) if sigma is None else sigma,
        gamma=gamma,
        e=sympy.Matrix(tracking_error_symbols(design)),
    )
    return tuple(design.law.rate(symbols))
