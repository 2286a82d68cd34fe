"""Structure analysis of the direct form with several inputs (Lavretsky & Wise 2013, ch. 9-10).

``xdot = A x + B Lambda (u + h(x, t) + Theta^T Phi(x))`` with ``u`` of length ``m``, ``B``
(``n x m``) known with full column rank, ``Lambda = diag(lambda_1 .. lambda_m)`` whose entries
are unknown parameters of known sign (or known: a column without a parameter has
``lambda_j = 1``), ``A`` with unknown entries, ``h`` (``m`` known functions) and ``Theta``
(``k x m``) on a shared regressor ``Phi`` (``k`` known functions).

The analysis, from the declared equations:

1. each input column ``d f / d u_j`` must be a known vector times at most one parameter: that
   parameter is ``lambda_j``, the vector is ``B[:, j]``;
2. each term of each row is linear in one state (an entry of ``A``: unknown when it holds a
   parameter, then absorbed by ``Kx``) or nonlinear (the matched remainder ``d_i(x)``); a row
   ``B`` does not reach may hold known linear terms only;
3. the remainder must lie in the range of ``B``: ``c = B_R^{-1} d_R`` on ``m`` rows ``R`` where
   ``B`` is invertible, and ``B c = d`` on every row (else the uncertainty is unmatched);
4. ``c_j = lambda_j (h_j + Theta_j^T Phi)`` is sorted term by term as in the one-input form:
   ``lambda_j`` times a known function is part of ``h_j``; a parameter ``p`` times a function
   ``g`` is the entry of ``Theta_j`` on ``g`` with ideal value ``p`` (when it also holds
   ``lambda_j``) or ``p / lambda_j``; a known function without ``lambda_j`` has ideal value
   ``1 / lambda_j``.

The ideal ``Kx*``, ``Kr*`` then solve ``A + B Lambda Kx*^T = Am`` and ``B Lambda Kr*^T = Bm``
(:func:`matching_gains`). With one input the library's design uses
:func:`mrac_analysis.structure_direct.analyse_direct`; this module is the analysis the design of
several inputs builds on (``tests/test_structure_inputs.py`` checks both agree on one input).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import sympy

from ._typing import Float1D, Float2D
from .exceptions import (
    MatchingError,
    NotLinearInParametersError,
    StructureError,
    UnmatchedUncertaintyError,
)
from .matched_plant import as_float, exact_number, is_zero
from .structure_direct import linear_in_one_state

__all__ = [
    "MultiInputPlant",
    "analyse_inputs",
    "matching_gains",
]

Bounds = Mapping[sympy.Symbol, tuple[float, float]]

_MATCH_RTOL = 1e-9
"""Relative residual above which a matching equation is refused (far above the rounding of a
least-squares solve of a well-conditioned ``B``, far below any real mismatch)."""


@dataclass(frozen=True, eq=False)
class MultiInputPlant:
    """A plant in the direct form with ``m`` inputs (see the module docstring).

    Attributes
    ----------
    states, inputs : tuple of sympy.Symbol
        ``x`` (length ``n``) and ``u`` (length ``m``).
    A : ndarray (n, n)
        The true plant matrix; ``unknown_A`` marks the entries that hold a parameter.
    B : ndarray (n, m)
        The known input matrix.
    gains : tuple of (sympy.Symbol or None)
        ``lambda_j``'s parameter, None for a known column (``lambda_j = 1``).
    Lambda, signs : ndarray (m,)
        True ``lambda_j`` and their declared signs.
    h : tuple of sympy.Expr
        The known terms ``h_j(x, t)`` cancelled by the control.
    Phi : tuple of sympy.Expr
        The shared regressor of ``Theta`` (``k`` entries).
    Theta : ndarray (k, m)
        Ideal ``Theta*`` from the true parameters; ``Theta_symbolic`` the same as expressions.
    A_symbolic : tuple of tuple of sympy.Expr
        ``A`` in the parameters (for the box of the ideal estimate over declared bounds).
    """

    states: tuple[sympy.Symbol, ...]
    inputs: tuple[sympy.Symbol, ...]
    A: Float2D
    unknown_A: np.ndarray
    B: Float2D
    gains: tuple[sympy.Symbol | None, ...]
    Lambda: Float1D
    signs: Float1D
    h: tuple[sympy.Expr, ...]
    Phi: tuple[sympy.Expr, ...]
    Theta: Float2D
    Theta_symbolic: tuple[tuple[sympy.Expr, ...], ...]
    A_symbolic: tuple[tuple[sympy.Expr, ...], ...] = ()

    @property
    def n_inputs(self) -> int:
        """Number of inputs ``m``."""
        return len(self.inputs)

    @property
    def adapted(self) -> tuple[str, ...]:
        """What adapts: ``theta`` (when ``Phi`` is not empty), ``kx``, ``kr``."""
        return (("theta",) if self.Phi else ()) + ("kx", "kr")


def _column_gain(
    column: Sequence[sympy.Expr],
    j: int,
    u: sympy.Symbol,
    params: Sequence[sympy.Symbol],
    states: Sequence[sympy.Symbol],
    key: str,
) -> tuple[sympy.Symbol | None, list[float]]:
    """``(lambda_j, B[:, j])`` of one input column ``d f / d u_j``."""
    for i, g in enumerate(column):
        if g.free_symbols & (set(states) | {u}):
            raise StructureError(
                f"{key}[{i}]: the gain of the input {u} is {g}, which depends on the state or the "
                "input; the direct form needs a constant B times an unknown diagonal Lambda"
            )
    found = sorted({p for g in column for p in g.free_symbols if p in params}, key=str)
    if len(found) > 1:
        raise StructureError(
            f"{key}: the gain of the input {u} holds {len(found)} unknown parameters "
            f"{[str(p) for p in found]}; it must be a known column of B times one parameter "
            "(Lambda diagonal): reparameterise with one parameter per input"
        )
    lam = found[0] if found else None
    B = []
    for i, g in enumerate(column):
        ratio = sympy.simplify(g / lam) if lam is not None else g
        if ratio.free_symbols:
            raise StructureError(
                f"{key}[{i}]: the gain {g} of the input {u} is not a known constant times {lam} "
                "(Lambda must be a diagonal scaling of a known B)"
            )
        B.append(as_float(ratio, f"{key}[{i}]: gain of {u}" + (f" / {lam}" if lam else "")))
    if not any(B):
        raise StructureError(f"{key}: the input {u} appears in no equation; it controls nothing")
    del j
    return lam, B


def _pivot_rows(B: sympy.Matrix) -> list[int]:
    """``m`` rows of ``B`` forming an invertible block (the first such rows, in order)."""
    rows: list[int] = []
    for i in range(B.rows):
        trial = [*rows, i]
        if B.extract(trial, list(range(B.cols))).rank() == len(trial):
            rows = trial
        if len(rows) == B.cols:
            break
    return rows


def analyse_inputs(
    states: Sequence[sympy.Symbol],
    inputs: Sequence[sympy.Symbol],
    parameters: Mapping[sympy.Symbol, float],
    equations: Sequence[sympy.Expr],
    *,
    bounds: Bounds,
    time: sympy.Symbol,
    key: str = "plant.equations",
    parameter_key: str = "plant.parameters",
) -> MultiInputPlant:
    """The direct form of a plant with several inputs (see the module docstring).

    Raises
    ------
    StructureError
        An input column is not a known vector times one parameter, a gain's sign is not
        declared, ``B`` lacks full column rank, or ``t`` appears outside ``h``.
    UnmatchedUncertaintyError
        An unknown or nonlinear term acts outside the range of ``B``.
    NotLinearInParametersError
        A term is not linear in the parameters.
    """
    xs, us, thetas = tuple(states), tuple(inputs), tuple(parameters)
    n, m = len(xs), len(us)
    if len(equations) != n:
        raise StructureError(
            f"{key}: {len(equations)} equations for {n} states; give one per state"
        )
    values = {p: float(v) for p, v in parameters.items()}
    expanded = [sympy.expand(f) for f in equations]
    gains_sym: list[sympy.Symbol | None] = []
    columns: list[list[float]] = []
    for j, u in enumerate(us):
        column = [sympy.diff(f, u) for f in expanded]
        lam, b = _column_gain(column, j, u, thetas, xs, key)
        if lam is not None:
            lo, hi = bounds.get(lam, (-np.inf, np.inf))
            if not (lo > 0 or hi < 0):
                value = values[lam]
                raise StructureError(
                    f"{parameter_key}.{lam}: multiplies the input {u}, so its sign must be known "
                    f"(the adaptive gains' directions depend on it); declare it as {lam} = "
                    f"{{ value = {value:g}, {'min' if value > 0 else 'max'} = ... }} with "
                    f"{'min > 0' if value > 0 else 'max < 0'}"
                )
        gains_sym.append(lam)
        columns.append(b)
    B = np.array(columns, dtype=np.float64).T
    B_exact = sympy.Matrix(n, m, lambda i, j: exact_number(float(B[i, j])))
    if B_exact.rank() < m:
        raise StructureError(
            f"{key}: the input matrix B = {B.tolist()} has rank {B_exact.rank()} < {m} inputs; "
            "two inputs act in the same direction (combine them into one input)"
        )
    lam_values = np.array([values[g] if g is not None else 1.0 for g in gains_sym])
    signs = np.sign(lam_values)
    driven = [i for i in range(n) if any(B[i])]

    A = np.zeros((n, n))
    A_symbolic = [[sympy.S.Zero] * n for _ in range(n)]
    unknown_A = np.zeros((n, n), dtype=bool)
    remainder = [sympy.S.Zero] * n
    for i, f in enumerate(expanded):
        where = f"{key}[{i}] (d{xs[i]}/dt = {equations[i]})"
        rest_of_row = sympy.expand(f - sum((sympy.diff(f, u) * u for u in us), sympy.S.Zero))
        for term in sympy.Add.make_args(rest_of_row):
            if term == 0:
                continue
            present = [th for th in thetas if term.has(th)]
            known_part = term.subs({th: 1 for th in present})
            coefficient = sympy.expand(term / known_part)
            if (
                coefficient.free_symbols - set(present)
                or any(sympy.degree(coefficient, th) != 1 for th in present)
                or not is_zero(term - coefficient * known_part, [*xs, *thetas, time])
            ):
                raise NotLinearInParametersError(
                    f"{where}: term {term} is not linear in the parameters "
                    f"{', '.join(map(str, present))}; unknown parameters must multiply known "
                    "functions of the state"
                )
            linear = linear_in_one_state(known_part, xs)
            if linear is not None and present and i not in driven:
                raise UnmatchedUncertaintyError(
                    f"{where}: the unknown parameter {', '.join(map(str, present))} acts in "
                    f"d{xs[i]}/dt, which no input reaches (an unknown entry of A in a row B does "
                    "not reach, lesson problem 6): Kx cannot cancel it"
                )
            if linear is not None:
                value = linear[1] * float(coefficient.subs(values))
                A[i, linear[0]] += value
                A_symbolic[i][linear[0]] += exact_number(linear[1]) * coefficient
                unknown_A[i, linear[0]] |= bool(present)
                continue
            if i not in driven:
                what = (
                    "the unknown parameter " + ", ".join(map(str, present))
                    if present
                    else (f"the known term {term}")
                )
                raise UnmatchedUncertaintyError(
                    f"{where}: {what} acts in d{xs[i]}/dt, which no input reaches (unmatched, "
                    "lesson problem 6): the control law cannot cancel it"
                )
            remainder[i] += term

    rows = _pivot_rows(B_exact)
    c = B_exact.extract(rows, list(range(m))).inv() * sympy.Matrix([remainder[i] for i in rows])
    c = c.applyfunc(sympy.expand)
    symbols = list(xs) + list(thetas) + [time]
    for i in driven:
        mismatch = sum((B_exact[i, j] * c[j] for j in range(m)), sympy.S.Zero) - remainder[i]
        if not is_zero(mismatch, symbols):
            raise UnmatchedUncertaintyError(
                f"{key}[{i}] (d{xs[i]}/dt = {equations[i]}): the nonlinear terms do not lie in "
                f"the range of B = {B.tolist()} (B Lambda (h + Theta^T Phi) cannot produce them); "
                "they are not matched"
            )

    h: list[sympy.Expr] = []
    entries: list[dict[sympy.Expr, sympy.Expr]] = []
    for j, u in enumerate(us):
        lam = gains_sym[j]
        known = sympy.S.Zero
        by_function: dict[sympy.Expr, sympy.Expr] = {}
        for term in sympy.Add.make_args(c[j]):
            if term == 0:
                continue
            present = [th for th in thetas if term.has(th)]
            with_gain = lam is not None and lam in present
            others = [th for th in present if th != lam]
            function = term.subs({th: 1 for th in present})
            numeric, core = function.as_coeff_Mul()
            if with_gain and not others:
                known += sympy.expand(term / lam)
                continue
            if time in core.free_symbols:
                raise StructureError(
                    f"{key}: time t may appear only in known terms of the input {u} (h(x, t)); "
                    f"the term {term} is not"
                )
            if lam is None:
                if not present:
                    known += term
                    continue
                ideal: sympy.Expr = numeric * sympy.Mul(*present)
            elif with_gain:
                ideal = numeric * sympy.Mul(*others)
            else:
                ideal = numeric * sympy.Mul(*present) / lam
            by_function[core] = by_function.get(core, sympy.S.Zero) + ideal
        h.append(known)
        entries.append(by_function)
    # Phi in the order of the parameters that multiply it (as the one-input analysis orders
    # Theta), the functions of known terms divided by an unknown gain last.
    order = {th: k for k, th in enumerate(thetas) if th not in gains_sym}
    keyed: list[tuple[int, sympy.Expr]] = []
    for by_function in entries:
        for core, ideal_value in by_function.items():
            rank = min(
                (order[s] for s in ideal_value.free_symbols if s in order), default=len(order)
            )
            for k, (other_rank, other) in enumerate(keyed):
                if is_zero(core - other, symbols):
                    keyed[k] = (min(rank, other_rank), other)
                    break
            else:
                keyed.append((rank, core))
    Phi = [core for _, core in sorted(keyed, key=lambda item: item[0])]
    Theta_symbolic = tuple(
        tuple(
            sum(
                (v for core, v in entries[j].items() if is_zero(core - phi, symbols)),
                sympy.S.Zero,
            )
            for j in range(m)
        )
        for phi in Phi
    )
    Theta = np.array(
        [[float(sympy.N(v.subs(values), 17)) for v in row] for row in Theta_symbolic],
        dtype=np.float64,
    ).reshape(len(Phi), m)
    return MultiInputPlant(
        states=xs,
        inputs=us,
        A=A,
        unknown_A=unknown_A,
        B=B,
        gains=tuple(gains_sym),
        Lambda=lam_values,
        signs=signs,
        h=tuple(h),
        Phi=tuple(Phi),
        Theta=Theta,
        Theta_symbolic=Theta_symbolic,
        A_symbolic=tuple(tuple(row) for row in A_symbolic),
    )


def matching_gains(A: Float2D, BL: Float2D, Am: Float2D, Bm: Float2D) -> tuple[Float2D, Float2D]:
    """The ideal ``Kx*`` (``n x m``) and ``Kr*`` (``m x m``): ``A + B Lambda Kx*^T = Am`` and
    ``B Lambda Kr*^T = Bm`` (``BL`` is ``B Lambda``), solved in the least-squares sense and
    checked to hold.

    Raises
    ------
    MatchingError
        Naming the rows where ``Am - A`` or ``Bm`` leaves the range of ``B``.
    """
    BL = np.asarray(BL, dtype=np.float64)
    Am = np.asarray(Am, dtype=np.float64)
    Bm = np.asarray(Bm, dtype=np.float64).reshape(BL.shape[0], -1)
    out = []
    for target, what, gain in ((Am - A, "A", "Kx"), (Bm, "B", "Kr")):
        solution, *_ = np.linalg.lstsq(BL, target, rcond=None)
        residual = BL @ solution - target
        scale = max(1.0, float(np.abs(target).max(initial=0.0)))
        bad = [i for i in range(target.shape[0]) if np.abs(residual[i]).max() > _MATCH_RTOL * scale]
        if bad:
            raise MatchingError(
                f"reference_model.{what}: no {gain} solves the matching equation (the reference "
                f"model may differ from the plant only in the range of B); rows {bad} are off by "
                f"{[float(np.abs(residual[i]).max()) for i in bad]}"
            )
        out.append(np.asarray(solution.T, dtype=np.float64))
    return out[0], out[1]
