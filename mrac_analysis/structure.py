"""Structure analysis: from plant equations to ``xdot = A x + b [u + h(x) + theta^T phi(x)]``.

Lesson sections 2-3 and problems 1 and 6: a plant is usable by the lesson's MRAC when

* the input enters affinely through a constant vector ``b`` (the input gain is known),
* every unknown parameter enters linearly, multiplying a known function of the state (section 2),
* every parameter term and every known nonlinearity acts through ``b`` (matched, section 3).

:func:`analyse_structure` performs this decomposition symbolically and raises a specific
:class:`~mrac_analysis.exceptions.StructureError` subclass, naming the offending term, otherwise.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import sympy

from .exceptions import NotLinearInParametersError, StructureError, UnmatchedUncertaintyError
from .matched_inputs import as_matched_plant
from .matched_plant import MatchedPlant, as_float, exact_number, is_zero, same_function
from .structure_direct import analyse_direct
from .structure_inputs import analyse_inputs

__all__ = ["MatchedPlant", "analyse_structure", "as_float", "exact_number", "same_function"]


def analyse_structure(
    states: Sequence[sympy.Symbol],
    input_symbol: sympy.Symbol | Sequence[sympy.Symbol],
    parameters: Mapping[sympy.Symbol, float],
    equations: Sequence[sympy.Expr],
    *,
    key: str = "plant.equations",
    bounds: Mapping[sympy.Symbol, tuple[float, float]] | None = None,
    time: sympy.Symbol | None = None,
) -> MatchedPlant:
    """Decompose plant equations into the lesson's matched linear-in-parameters form.

    When the input gain holds an unknown parameter the plant is decomposed in the direct form
    instead (:func:`mrac_analysis.structure_direct.analyse_direct`, which needs ``bounds`` to
    know the gain's sign); ``time`` is the symbol of known time-varying terms ``h(x, t)``.

    Parameters
    ----------
    states : sequence of sympy.Symbol
        The state symbols ``x1 .. xn``.
    input_symbol : sympy.Symbol or sequence of sympy.Symbol
        The control input ``u``; with several inputs the plant is analysed in the direct form
        of :mod:`mrac_analysis.structure_inputs`.
    parameters : mapping of sympy.Symbol to float
        Unknown parameters and their true values.
    equations : sequence of sympy.Expr
        ``xdot_i = equations[i]``, in the states, the input and the parameters only.
    key : str
        Scenario key used in error messages.

    Returns
    -------
    MatchedPlant

    Raises
    ------
    NotLinearInParametersError
        A parameter appears inside a nonlinear function, or two parameters multiply (section 2.1).
    UnmatchedUncertaintyError
        A parameter or known nonlinearity acts in a state the input does not reach (problem 6).
    StructureError
        The input enters nonlinearly or through a state-dependent gain, or does not enter at all.
    """
    xs = tuple(states)
    if not isinstance(input_symbol, sympy.Symbol):
        inputs = tuple(input_symbol)
        if len(inputs) > 1:
            analysis = analyse_inputs(
                xs,
                inputs,
                parameters,
                equations,
                bounds=bounds or {},
                time=time if time is not None else sympy.Symbol("t", real=True),
                key=key,
            )
            return as_matched_plant(analysis, equations, parameters, bounds or {})
        input_symbol = inputs[0]
    u = input_symbol
    thetas = tuple(parameters)
    n = len(xs)
    if len(equations) != n:
        raise StructureError(
            f"{key}: {len(equations)} equations for {n} states; give one per state"
        )
    state_set, theta_set = set(xs), set(thetas)

    gains = [sympy.diff(f, u) for f in equations]
    if any(g.free_symbols & theta_set for g in gains) and all(
        not (g.free_symbols & (state_set | {u})) for g in gains
    ):
        return analyse_direct(
            xs,
            u,
            parameters,
            equations,
            gains,
            bounds=bounds or {},
            time=time if time is not None else sympy.Symbol("t", real=True),
            key=key,
        )
    b = np.zeros(n)
    remainders: list[sympy.Expr] = []
    for i, f in enumerate(equations):
        where = f"{key}[{i}] (d{xs[i]}/dt = {f})"
        gain = sympy.diff(f, u)
        if u in gain.free_symbols:
            raise StructureError(
                f"{where}: the input {u} enters nonlinearly ({gain} = d/d{u}); "
                "the lesson's MRAC needs xdot = ... + b u with constant b"
            )
        if gain.free_symbols & state_set:
            raise StructureError(
                f"{where}: the input gain {gain} depends on the state; "
                "the lesson's MRAC needs a constant input vector b"
            )
        if gain.free_symbols & theta_set:
            raise StructureError(
                f"{where}: the input gain {gain} depends on an unknown parameter and the "
                "state; the direct form needs a constant B times an unknown gain"
            )
        b[i] = as_float(gain, f"{where}: input gain")
        remainders.append(sympy.expand(f - gain * u))
    if not np.any(b):
        raise StructureError(
            f"{key}: the input {u} appears in no equation; nothing can be controlled"
        )
    driven = [i for i in range(n) if b[i] != 0.0]
    # Divide by the exact gain so b = 1 keeps phi = sin(x1) rather than 1.0*sin(x1).
    b_exact = [exact_number(float(v)) for v in b]

    # Linear in the parameters: every term is (known function) * (at most one parameter).
    regressor_rows: list[list[sympy.Expr]] = [[sympy.S.Zero] * len(thetas) for _ in range(n)]
    known: list[sympy.Expr] = []
    for i, g in enumerate(remainders):
        for term in sympy.Add.make_args(g):
            present = [th for th in thetas if term.has(th)]
            if not present:
                continue
            if len(present) > 1:
                raise NotLinearInParametersError(
                    f"{key}[{i}]: term {term} multiplies the unknown parameters "
                    f"{', '.join(map(str, present))}; reparameterise with one parameter for the "
                    "product (lesson section 2.1, overparameterisation)"
                )
            th = present[0]
            coefficient = sympy.diff(term, th)
            if coefficient.has(th):
                raise NotLinearInParametersError(
                    f"{key}[{i}]: term {term} is not linear in {th}; unknown parameters must "
                    "multiply known functions of the state (reparameterise, e.g. use a basis "
                    "expansion, lesson section 2.1)"
                )
            regressor_rows[i][thetas.index(th)] += coefficient
        known.append(sympy.expand(g.subs({th: 0 for th in thetas})))

    regressor: list[sympy.Expr] = []
    for j, th in enumerate(thetas):
        for i in range(n):
            if b[i] == 0.0 and not is_zero(regressor_rows[i][j], xs):
                raise UnmatchedUncertaintyError(
                    f"{key}[{i}]: parameter {th} acts in d{xs[i]}/dt, which the input {u} does "
                    "not reach (unmatched uncertainty, lesson problem 6); use adaptive "
                    "backstepping or a coordinate change"
                )
        candidates = [(i, sympy.expand(regressor_rows[i][j] / b_exact[i])) for i in driven]
        common = same_function(candidates, xs)
        if common is None:
            raise UnmatchedUncertaintyError(
                f"{key}: parameter {th} enters the driven states in a direction different from "
                f"b = {b.tolist()}; it is not matched"
            )
        if common == 0:
            raise StructureError(f"{key}: parameter {th} does not appear in any equation")
        if common.free_symbols - state_set:
            raise StructureError(
                f"{key}: the regressor of {th} is {common}, which depends on "
                f"{sorted(map(str, common.free_symbols - state_set))}"
            )
        regressor.append(common)

    A = np.zeros((n, n))
    nonlinear: list[tuple[int, sympy.Expr]] = []
    for i, g0 in enumerate(known):
        rest = sympy.S.Zero
        for term in sympy.Add.make_args(g0):
            coeff_state = [x for x in xs if term.has(x)]
            if len(coeff_state) == 1:
                x = coeff_state[0]
                c = sympy.diff(term, x)
                if not c.free_symbols and sympy.expand(term - c * x) == 0:
                    A[i, xs.index(x)] += as_float(c, f"{key}[{i}]: coefficient of {x}")
                    continue
            rest += term
        if rest != 0:
            if b[i] == 0.0:
                raise UnmatchedUncertaintyError(
                    f"{key}[{i}]: the known term {rest} acts in d{xs[i]}/dt, which the input {u} "
                    "does not reach (unmatched; the control law cannot cancel it, problem 6)"
                )
            nonlinear.append((i, rest))
    h: sympy.Expr = sympy.S.Zero
    if nonlinear:
        by_row = {i: term for i, term in nonlinear}
        candidates = [(i, sympy.expand(by_row.get(i, sympy.S.Zero) / b_exact[i])) for i in driven]
        common = same_function(candidates, xs)
        if common is None:
            raise UnmatchedUncertaintyError(
                f"{key}: the known nonlinear terms {[str(t) for _, t in nonlinear]} do not act "
                f"along b = {b.tolist()}; they are not matched"
            )
        h = common

    theta = np.array([float(parameters[th]) for th in thetas], dtype=np.float64)
    return MatchedPlant(
        states=xs,
        input=u,
        parameters=thetas,
        equations=tuple(equations),
        A=A,
        b=b,
        h=h,
        regressor=tuple(regressor),
        theta=theta,
        bounds=tuple((bounds or {}).get(th, (-np.inf, np.inf)) for th in thetas),
    )
