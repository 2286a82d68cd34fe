"""The scenario's values below the loader: text and command expressions.

Here, not in :mod:`mrac_analysis.scenario`, so that the ``[experiments]`` options (the
excitation study's commands) are parsed by the same rule as ``[command] r`` without importing the
loader that checks them.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import sympy

from .design import TIME
from .exceptions import ScenarioError
from .expressions import parse_expression
from .validation import as_number, describe

__all__ = ["command_expression", "expression_text", "string"]


def string(value: Any, *, key: str) -> str:
    if not isinstance(value, str):
        raise ScenarioError(f"{key}: expected a string, got {describe(value)}")
    return value


def expression_text(value: Any, *, key: str) -> str:
    """Expressions are strings; plain numbers are accepted and written as their repr."""
    if isinstance(value, bool):
        raise ScenarioError(f"{key}: expected an expression string, got {describe(value)}")
    if isinstance(value, (int, float)):
        return repr(as_number(value, key=key))
    return string(value, key=key)


def command_expression(value: Any, *, key: str, symbols: Mapping[str, sympy.Symbol]) -> sympy.Expr:
    """A command ``r(t)``: an expression (or a plain number) of time ``t`` only.

    ``symbols`` are the names the scenario defines (so that a state in a command is reported as
    "depends on time only", not as an unknown name).
    """
    return parse_expression(
        expression_text(value, key=key),
        key=key,
        symbols=symbols,
        allowed=(TIME.name,),
        rule="the command may depend on time 't' only",
    )
