"""Structure analysis of the direct form: an unknown input gain (Lavretsky & Wise 2013, ch. 9-10).

``xdot = A x + B Lambda (u + h(x, t) + Theta^T Phi(x))`` with ``B`` known, ``Lambda`` an unknown
scalar of known sign (one input) and ``A`` with unknown entries in the rows ``B`` reaches. The
controller ``u = kx^T x + kr r - h(x, t) - Theta^T Phi(x)`` adapts ``kx``, ``kr`` and ``Theta``;
in the library's one estimator that is the gradient law on the augmented regressor
``omega = [Phi(x); -x; -r]`` with ``u = -h - thetahat^T omega`` and ``sigma = e^T P B sgn(Lambda)``
(:func:`analyse_direct`), so every law, certificate and study applies to it unchanged.

Each term of a driven row's right-hand side (after ``Lambda_i u``) is sorted by what multiplies
it: a parameter times a state is an unknown entry of ``A`` (absorbed by ``kx``), the input gain
times a known function is part of ``h`` (cancelled), anything else unknown times a known
nonlinear function is a ``Theta`` entry whose regressor is that function divided by ``B_i``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import sympy

from .exceptions import NotLinearInParametersError, StructureError, UnmatchedUncertaintyError
from .matched_plant import MatchedPlant, as_float, exact_number, same_function

__all__ = ["COMMAND", "analyse_direct", "linear_in_one_state", "with_ideal_gains"]

COMMAND = sympy.Symbol("r", real=True, finite=True)
"""The command symbol of the augmented regressor ``[Phi; -x; -r]`` (its extra assumption keeps
it distinct from a plant symbol a scenario might also call ``r``)."""

Bounds = Mapping[sympy.Symbol, tuple[float, float]]


def _gain_factor(
    gains: Sequence[sympy.Expr], driven: Sequence[int], params: Sequence[sympy.Symbol], key: str
) -> tuple[sympy.Symbol, list[float]]:
    """The one unknown parameter ``lambda`` of the input column and the known ``B = g / lambda``."""
    found = sorted({p for i in driven for p in gains[i].free_symbols if p in params}, key=str)
    if len(found) != 1:
        raise StructureError(
            f"{key}: the input gain {[str(gains[i]) for i in driven]} must be a known vector "
            "times one unknown parameter (Lambda, a diagonal scaling of a known B); it has "
            f"{len(found)} unknown factors {[str(p) for p in found]}: reparameterise with one "
            "parameter for the input gain"
        )
    lam = found[0]
    B = []
    for i in range(len(gains)):
        if i not in driven:
            B.append(0.0)
            continue
        ratio = sympy.simplify(gains[i] / lam)
        if ratio.free_symbols:
            raise StructureError(
                f"{key}[{i}]: the input gain {gains[i]} is not a known constant times {lam} "
                "(Lambda must be a diagonal scaling of a known B); reparameterise with one "
                "parameter for the input gain"
            )
        B.append(as_float(ratio, f"{key}[{i}]: input gain / {lam}"))
    return lam, B


def linear_in_one_state(
    expr: sympy.Expr, states: Sequence[sympy.Symbol]
) -> tuple[int, float] | None:
    """``(j, c)`` when ``expr == c * x_j`` with a constant ``c``, else None."""
    present = [x for x in states if expr.has(x)]
    if len(present) != 1:
        return None
    x = present[0]
    c = sympy.diff(expr, x)
    if c.free_symbols or sympy.expand(expr - c * x) != 0:
        return None
    return states.index(x), float(sympy.N(c, 17))


def analyse_direct(
    states: Sequence[sympy.Symbol],
    input_symbol: sympy.Symbol,
    parameters: Mapping[sympy.Symbol, float],
    equations: Sequence[sympy.Expr],
    gains: Sequence[sympy.Expr],
    *,
    bounds: Bounds,
    time: sympy.Symbol,
    key: str = "plant.equations",
    parameter_key: str = "plant.parameters",
) -> MatchedPlant:
    """The direct form of a plant whose input gain holds an unknown parameter (one input).

    ``gains[i] = d f_i / du`` (constant in the states). Returns a :class:`MatchedPlant` with
    ``form == "direct"``: ``parameters`` / ``regressor`` are the estimate's symbols and
    ``[Phi; -x; -r]``, ``theta`` their ideal values with the ``kx``, ``kr`` blocks still zero
    (:func:`with_ideal_gains` fills them once the reference model is known), ``A`` the true
    plant matrix, ``b`` the known ``B`` and ``input_gain`` / ``Lambda`` the unknown factor.

    Raises
    ------
    StructureError
        The input gain is not a known vector times one parameter, or its sign is not declared
        (``min > 0`` or ``max < 0``).
    UnmatchedUncertaintyError
        An unknown parameter (an unknown entry of ``A``) or a known nonlinear term acts in a row
        the input does not reach.
    NotLinearInParametersError
        A term multiplies two unknown parameters besides the input gain, or the gain twice.
    """
    xs = tuple(states)
    u = input_symbol
    thetas = tuple(parameters)
    n = len(xs)
    driven = [i for i in range(n) if gains[i] != 0]
    lam, B = _gain_factor(gains, driven, thetas, key)
    lo, hi = bounds.get(lam, (-np.inf, np.inf))
    if not (lo > 0 or hi < 0):
        value = float(parameters[lam])
        raise StructureError(
            f"{parameter_key}.{lam}: multiplies the input {u}, so its sign must be known "
            f"(the adaptive gains' directions depend on it); declare it as {lam} = "
            f"{{ value = {value:g}, {'min' if value > 0 else 'max'} = ... }} with "
            f"{'min > 0' if value > 0 else 'max < 0'}"
        )
    sign = 1.0 if lo > 0 else -1.0
    values = {p: float(v) for p, v in parameters.items()}
    lam_value = values[lam]
    b_exact = [exact_number(v) for v in B]

    A = np.zeros((n, n))
    A_symbolic: list[list[sympy.Expr]] = [[sympy.S.Zero] * n for _ in range(n)]
    unknown_a = np.zeros((n, n), dtype=bool)
    groups: dict[tuple[sympy.Symbol | None, bool], dict[int, sympy.Expr]] = {}
    known: dict[int, sympy.Expr] = {}
    for i, f in enumerate(equations):
        where = f"{key}[{i}] (d{xs[i]}/dt = {f})"
        for term in sympy.Add.make_args(sympy.expand(f - gains[i] * u)):
            present = [th for th in thetas if term.has(th)]
            with_gain = lam in present
            others = [th for th in present if th != lam]
            rest = term
            if with_gain:
                if sympy.degree(term, lam) != 1:
                    raise NotLinearInParametersError(
                        f"{where}: term {term} is not linear in the input gain {lam}"
                    )
                rest = sympy.expand(term / lam)
            if len(others) > 1:
                raise NotLinearInParametersError(
                    f"{key}[{i}]: term {term} multiplies the unknown parameters "
                    f"{', '.join(map(str, others))}; reparameterise with one parameter for the "
                    "product (lesson section 2.1)"
                )
            parameter = others[0] if others else None
            function = rest
            if parameter is not None:
                function = sympy.diff(rest, parameter)
                if function.has(parameter):
                    raise NotLinearInParametersError(
                        f"{where}: term {term} is not linear in {parameter}; unknown parameters "
                        "must multiply known functions of the state"
                    )
            unknown = parameter is not None or with_gain
            linear = linear_in_one_state(function, xs)
            if i not in driven:
                if unknown:
                    raise UnmatchedUncertaintyError(
                        f"{where}: the unknown parameter {parameter or lam} acts in d{xs[i]}/dt, "
                        f"which the input {u} does not reach (an unknown entry of A in a row B "
                        "does not reach, lesson problem 6): kx cannot cancel it"
                    )
                if linear is None:
                    raise UnmatchedUncertaintyError(
                        f"{where}: the known term {term} acts in d{xs[i]}/dt, which the input "
                        f"{u} does not reach (unmatched; the control law cannot cancel it)"
                    )
                A[i, linear[0]] += linear[1]
                A_symbolic[i][linear[0]] += exact_number(linear[1])
                continue
            if time in function.free_symbols and (parameter is not None or not with_gain):
                raise StructureError(
                    f"{where}: time t may appear only in known terms multiplied by the input gain "
                    f"{lam} (h(x, t) in Lambda (u + h)); the term {term} is not"
                )
            if linear is not None:
                coefficient = linear[1]
                symbolic: sympy.Expr = exact_number(linear[1])
                if parameter is not None:
                    coefficient *= values[parameter]
                    symbolic *= parameter
                if with_gain:
                    coefficient *= lam_value
                    symbolic *= lam
                A_symbolic[i][linear[0]] += symbolic
                A[i, linear[0]] += coefficient
                unknown_a[i, linear[0]] |= unknown
                continue
            scaled = sympy.expand(function / b_exact[i])
            if parameter is None and with_gain:
                known[i] = known.get(i, sympy.S.Zero) + scaled
            else:
                rows = groups.setdefault((parameter, with_gain), {})
                rows[i] = rows.get(i, sympy.S.Zero) + scaled

    h: sympy.Expr = sympy.S.Zero
    if known:
        candidates = [(i, known.get(i, sympy.S.Zero)) for i in driven]
        common = same_function(candidates, xs)
        if common is None:
            raise UnmatchedUncertaintyError(
                f"{key}: the known terms {[str(v) for v in known.values()]} do not act along "
                f"B = {B}; they are not matched"
            )
        h = common

    names: list[sympy.Symbol] = []
    regressor: list[sympy.Expr] = []
    ideal: list[float] = []
    ideal_symbolic: list[sympy.Expr] = []
    order = {p: k for k, p in enumerate(thetas)}
    for (parameter, with_gain), rows in sorted(
        groups.items(), key=lambda item: (order.get(item[0][0], len(thetas)), not item[0][1])
    ):
        candidates = [(i, rows.get(i, sympy.S.Zero)) for i in driven]
        common = same_function(candidates, xs)
        label = str(parameter) if parameter is not None else "1"
        if common is None:
            raise UnmatchedUncertaintyError(
                f"{key}: the terms of {label} enter the driven states in a direction different "
                f"from B = {B}; they are not matched"
            )
        if common.free_symbols - set(xs):
            raise StructureError(
                f"{key}: the regressor of {label} is {common}, which depends on "
                f"{sorted(map(str, common.free_symbols - set(xs)))}"
            )
        value = 1.0 if parameter is None else values[parameter]
        symbol = sympy.S.One if parameter is None else parameter
        if with_gain:
            names.append(sympy.Symbol(label, real=True))
            ideal.append(value)
            ideal_symbolic.append(symbol)
        else:
            names.append(sympy.Symbol(f"{label if parameter else 'one'}_over_{lam}", real=True))
            ideal.append(value / lam_value)
            ideal_symbolic.append(symbol / lam)
        regressor.append(common)

    names += [sympy.Symbol(f"kx_{x}", real=True) for x in xs]
    names.append(sympy.Symbol("kr", real=True))
    regressor += [-x for x in xs]
    regressor.append(-COMMAND)
    p_phi = len(ideal)
    blocks = (("theta", 0, p_phi), ("kx", p_phi, p_phi + n), ("kr", p_phi + n, p_phi + n + 1))
    theta = np.array([*ideal, *([0.0] * (n + 1))], dtype=np.float64)
    return MatchedPlant(
        states=xs,
        input=u,
        parameters=tuple(names),
        equations=tuple(equations),
        A=A,
        b=np.array(B, dtype=np.float64),
        h=h,
        regressor=tuple(regressor),
        theta=theta,
        form="direct",
        declared_parameters=thetas,
        declared_values=np.array([values[p] for p in thetas], dtype=np.float64),
        input_gain=lam,
        Lambda=lam_value,
        gain_sign=sign,
        blocks=blocks,
        unknown_A=unknown_a,
        bounds=tuple(bounds.get(p, (-np.inf, np.inf)) for p in thetas),
        symbolic_A=tuple(tuple(row) for row in A_symbolic),
        symbolic_theta=tuple(ideal_symbolic),
    )


def with_ideal_gains(plant: MatchedPlant, kx: np.ndarray, kr: float) -> MatchedPlant:
    """``plant`` (direct form) with the ideal ``kx*``, ``kr*`` in its ``theta`` blocks."""
    import dataclasses

    theta = np.array(plant.theta, dtype=np.float64)
    _, start, stop = plant.block("kx")
    theta[start:stop] = kx
    theta[plant.block("kr")[1]] = kr
    return dataclasses.replace(plant, theta=theta)
