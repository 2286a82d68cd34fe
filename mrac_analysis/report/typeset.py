"""Typesetting the symbolic model for the title page: mathtext of sums in a given order, hats
over the estimated parameters, dots over the states, and rationals from floats."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import sympy

from ..expressions import to_mathtext

__all__ = ["dotted", "hat_names", "ordered_sum", "rational"]


def hat_names(parameters: Sequence[sympy.Symbol]) -> dict[sympy.Symbol, str]:
    out = {}
    for symbol in parameters:
        base = to_mathtext(symbol)
        out[sympy.Symbol(f"{symbol.name}_hat")] = (
            r"\hat{"
            + base.split("_", 1)[0]
            + "}"
            + ("_" + base.split("_", 1)[1] if "_" in base else "")
        )
    return out


def dotted(latex: str) -> str:
    """``\\dot`` over the base of ``x_{1}`` or ``\\hat{\\theta}_{1}``, not over the subscript."""
    base, sep, sub = latex.partition("_")
    return rf"\dot{{{base}}}{sep}{sub}"


def ordered_sum(terms: Sequence[sympy.Expr], names: Mapping[sympy.Symbol, str]) -> str:
    """Mathtext of ``terms`` added in the given order (sympy would sort them)."""
    text = ""
    for term in terms:
        piece = to_mathtext(term, names).strip()
        if not text:
            text = "-" + piece[1:].lstrip() if piece.startswith("-") else piece
        elif piece.startswith("-"):
            text += " - " + piece[1:].lstrip()
        else:
            text += " + " + piece
    return text or "0"


def rational(value: float) -> sympy.Expr:
    return sympy.nsimplify(float(value), rational=True)
