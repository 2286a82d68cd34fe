"""Safe parsing of scenario expressions into sympy, and printing them as numba source or mathtext.

Scenario files come from strangers, so their strings (``"theta1*sin(x1) + theta2*x1*x2 + u"``,
``"0.8*sin(0.7*t) + 0.35*sin(1.9*t)"``) never reach ``eval``, ``exec``, ``sympify``,
``parse_expr`` or ``lambdify``. They are parsed with :func:`ast.parse` and the sympy tree is
built node by node from a whitelist: numeric literals, declared names, ``pi``, ``+ - * / **``
with a literal exponent, and one-argument calls of the functions in :data:`FUNCTIONS`.

Every constant sub-expression is also evaluated in floating point while it is built, so that
division by zero, overflow and complex values are reported at the node that causes them, and
sympy is never asked for a huge exact number or a function of an out-of-range float.

The package's rooms: :mod:`.vocabulary` (limits, functions, names), :mod:`.parse` (the
whitelist parser) and :mod:`.printing` (numba source and mathtext).
"""

from __future__ import annotations

from .parse import parse_expression
from .printing import to_mathtext, to_numba_source
from .vocabulary import (
    CONSTANTS,
    FUNCTIONS,
    MAX_DEPTH,
    MAX_EXPONENT,
    MAX_INT_DIGITS,
    MAX_NAME_LENGTH,
    MAX_NODES,
    MAX_TEXT_LENGTH,
    RESERVED_NAMES,
    check_identifier,
)

__all__ = [
    "CONSTANTS",
    "FUNCTIONS",
    "MAX_DEPTH",
    "MAX_EXPONENT",
    "MAX_INT_DIGITS",
    "MAX_NAME_LENGTH",
    "MAX_NODES",
    "MAX_TEXT_LENGTH",
    "RESERVED_NAMES",
    "check_identifier",
    "parse_expression",
    "to_mathtext",
    "to_numba_source",
]
