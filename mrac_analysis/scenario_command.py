"""The ``[command]`` table: a formula of ``t``, one per input with several inputs, or a tabulated
command (:mod:`mrac_analysis.command_table`)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import sympy

from .command_table import CommandTable, table_from_command
from .design import TIME
from .exceptions import ScenarioError
from .expressions import parse_expression
from .validation import describe, expression_text, required

__all__ = ["command_expression", "command_from_table"]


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


def command_from_table(
    table: Mapping[str, Any], *, symbols: Mapping[str, sympy.Symbol], n_inputs: int = 1
) -> tuple[sympy.Expr, CommandTable | None]:
    """The checked ``[command]`` table: ``(r(t), None)`` for a formula, ``(table(t), table)`` for
    a tabulated command (``table(t)`` is a placeholder the kernel never prints). With several
    inputs ``r`` is a list of one formula per input (one formula alone is every input's),
    returned as a column matrix."""
    if n_inputs > 1:
        if "t" in table or "table" in table:
            raise ScenarioError(
                f"command: a tabulated command drives one input; this plant has {n_inputs} "
                f"inputs: give r as a list of {n_inputs} formulas of t"
            )
        listed = required("command", table, "r")
        if not isinstance(listed, list):
            listed = [listed] * n_inputs  # one formula: the same command for every input
        if len(listed) != n_inputs:
            raise ScenarioError(
                f"command.r: the plant has {n_inputs} inputs, so r is a list of {n_inputs} "
                f"formulas of t (one command per input), got {describe(listed)}"
            )
        return sympy.ImmutableMatrix(
            [
                command_expression(v, key=f"command.r[{k}]", symbols=symbols)
                for k, v in enumerate(listed)
            ]
        ), None
    tabulated = table_from_command(table)
    if tabulated is not None:
        return sympy.Function("table")(TIME), tabulated
    return command_expression(
        required("command", table, "r"), key="command.r", symbols=symbols
    ), None
