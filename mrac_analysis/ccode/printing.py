"""C99 text of the symbolic model's expressions, in the kernel's evaluation order.

:func:`to_c_source` prints an expression the way :func:`~mrac_analysis.expressions.to_numba_source`
prints it for the kernel (the same sum and product order, exact rationals as ``(p.0/q.0)``,
integer powers by the binary exponentiation numba expands them to), so the generated C computes
the regressor and the known terms with the kernel's operations; :class:`CPrinter` also records
the vocabulary helpers (``sign``, ``step``, ``square``, ``sawtooth``) an expression needs, which
:func:`helper_functions` then defines (a static function that is not called would fail
``-Wall -Werror``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import sympy

from ..expressions.vocabulary import FUNCTIONS

__all__ = ["CPrinter", "c_number", "helper_functions", "to_c_source"]

_ADD, _MUL, _UNARY, _POW, _ATOM = range(5)
_EXACT_FLOAT_INT = 2**53
_TWO_PI = 2.0 * math.pi
# The libm functions the vocabulary maps to (single precision: the same name with "f").
_LIBM = {sympy.sin: "sin", sympy.cos: "cos", sympy.tan: "tan", sympy.exp: "exp"}
_LIBM |= {sympy.log: "log", sympy.Abs: "fabs", sympy.tanh: "tanh"}
_HELPERS = {
    FUNCTIONS["sign"]: "sign",
    FUNCTIONS["step"]: "step",
    FUNCTIONS["square"]: "square",
    FUNCTIONS["sawtooth"]: "sawtooth",
}


def c_number(value: float, single: bool = False) -> str:
    """``value`` as a C literal that reads back as the same double (``repr``), or as the float
    nearest to it with an ``f`` suffix."""
    if not math.isfinite(value):
        raise ValueError(f"C code: the constant {value!r} is not finite")
    text = repr(float(value))
    if "." not in text and "e" not in text:
        text += ".0"
    if "e" in text and "." not in text.split("e")[0]:
        mantissa, exponent = text.split("e")
        text = f"{mantissa}.0e{exponent}"
    return f"{text}f" if single else text


class CPrinter:
    """Prints expressions as C99 for ``double`` (or ``float`` with ``single``), recording the
    helpers used in :attr:`helpers` and the symbols read in :attr:`symbols`."""

    def __init__(self, names: Mapping[sympy.Symbol, str], prefix: str, single: bool = False):
        self.names = names
        self.prefix = prefix
        self.single = single
        self.helpers: set[str] = set()
        self.symbols: set[sympy.Symbol] = set()

    def number(self, value: float) -> str:
        return c_number(value, self.single)

    def libm(self, name: str) -> str:
        return f"{name}f" if self.single else name

    def print(self, expr: sympy.Expr) -> str:
        expr = sympy.sympify(expr)
        missing = sorted(str(s) for s in expr.free_symbols - set(self.names))
        if missing:
            raise ValueError(f"C code: no value for the symbols {missing} in {expr}")
        self.symbols |= expr.free_symbols
        return self._print(expr)[0]

    def _wrap(self, printed: tuple[str, int], precedence: int) -> str:
        source, own = printed
        return source if own >= precedence else f"({source})"

    def _number(self, number: sympy.Expr) -> tuple[str, int]:
        if (
            number.is_Rational
            and not number.is_Integer
            and abs(number.p) <= _EXACT_FLOAT_INT
            and number.q <= _EXACT_FLOAT_INT
        ):
            return f"({self.number(float(number.p))}/{self.number(float(number.q))})", _ATOM
        value = float(number)
        text = self.number(value)
        return (text, _ATOM) if value >= 0 else (f"({text})", _ATOM)

    def _print(self, expr: sympy.Expr) -> tuple[str, int]:
        if expr.is_Symbol:
            return self.names[expr], _ATOM
        if expr is sympy.pi:
            return self.number(math.pi), _ATOM
        if expr is sympy.E:
            return self.number(math.e), _ATOM
        if expr.is_Number:
            return self._number(expr)
        if expr.is_Add:
            parts: list[str] = []
            for term in expr.args:
                if parts and term.could_extract_minus_sign():
                    parts.append(f"- {self._wrap(self._print(-term), _MUL)}")
                else:
                    parts.append(("+ " if parts else "") + self._wrap(self._print(term), _MUL))
            return " ".join(parts), _ADD
        if expr.is_Mul:
            return self._product(expr)
        if expr.is_Pow:
            return self._power(expr.base, expr.exp)
        if expr.is_Function and len(expr.args) == 1:
            argument = self._print(expr.args[0])[0]
            if type(expr) in _LIBM:
                return f"{self.libm(_LIBM[type(expr)])}({argument})", _ATOM
            if type(expr) is sympy.cot:
                return f"({self.number(1.0)}/{self.libm('tan')}({argument}))", _ATOM
            helper = _HELPERS.get(type(expr))
            if helper is not None:
                self.helpers.add(helper)
                return f"{self.prefix}_{helper}({argument})", _ATOM
        raise ValueError(f"C code: cannot print {type(expr).__name__} in {expr}")

    def _product(self, expr: sympy.Expr) -> tuple[str, int]:
        coefficient, rest = expr.as_coeff_Mul()
        if coefficient == -1:
            return f"-{self._wrap(self._print(rest), _POW)}", _UNARY
        numerator: list[str] = []
        denominator: list[sympy.Expr] = []
        for factor in sympy.Mul.make_args(expr):
            if factor.is_Pow and factor.exp.is_Number and factor.exp < 0:
                denominator.append(sympy.Pow(factor.base, -factor.exp))
            else:
                numerator.append(self._wrap(self._print(factor), _MUL))
        source = "*".join(numerator) if numerator else self.number(1.0)
        if denominator:
            source += f"/({'*'.join(self._wrap(self._print(f), _MUL) for f in denominator)})"
        return source, _MUL

    def _integer_power(self, base: str, exponent: int) -> tuple[str, int]:
        """``base**exponent`` as numba evaluates a literal integer power: binary exponentiation
        ``r *= a`` for each set bit, ``a *= a`` between bits, ``r`` starting from 1."""
        if exponent == 0:
            return self.number(1.0), _ATOM
        result: str | None = None
        square = base
        while True:
            if exponent & 1:
                result = square if result is None else f"{result}*{square}"
            exponent >>= 1
            if not exponent:
                break
            square = f"({square}*{square})"
        assert result is not None
        return (f"({result})", _ATOM) if "*" in result else (result, _ATOM)

    def _power(self, base: sympy.Expr, exponent: sympy.Expr) -> tuple[str, int]:
        pow_ = self.libm("pow")
        if not exponent.is_Number:
            return f"{pow_}({self._print(base)[0]}, {self._print(exponent)[0]})", _ATOM
        if exponent < 0:
            return f"{self.number(1.0)}/({self._power(base, -exponent)[0]})", _MUL
        printed = self._wrap(self._print(base), _ATOM)
        if exponent.is_Integer or (exponent.is_Float and float(exponent).is_integer()):
            return self._integer_power(printed, int(exponent))
        if float(exponent) == 0.5:
            return f"{self.libm('sqrt')}({self._print(base)[0]})", _ATOM
        if exponent.is_Rational and exponent.q == 2:
            root = f"{self.libm('sqrt')}({self._print(base)[0]})"
            return self._integer_power(root, int(exponent.p))
        return f"{pow_}({printed}, {self._number(exponent)[0]})", _ATOM


def to_c_source(
    expr: sympy.Expr, names: Mapping[sympy.Symbol, str], *, prefix: str = "mrac"
) -> str:
    """``expr`` as a C99 ``double`` expression (see :class:`CPrinter`)."""
    return CPrinter(names, prefix).print(expr)


def helper_functions(helpers: set[str], prefix: str, single: bool = False) -> list[str]:
    """The static C functions for the vocabulary helpers in ``helpers``, each evaluating its
    argument once with the kernel's IEEE semantics (``sign``: +-1 and +-0 at zero; ``square``
    and ``sawtooth``: Python's float ``%`` by 2 pi, the remainder taking the divisor's sign)."""
    real = "float" if single else "double"

    def num(value: float) -> str:
        return c_number(value, single)

    fmod = "fmodf" if single else "fmod"
    two_pi, pi, zero, one = num(_TWO_PI), num(math.pi), num(0.0), num(1.0)
    lines: list[str] = []
    if helpers & {"square", "sawtooth"}:
        lines += [
            f"static {real} {prefix}_mod2pi({real} a)",
            "{",
            f"    {real} m = {fmod}(a, {two_pi});",
            f"    if (m != {zero}) {{",
            f"        if (m < {zero}) {{",
            f"            m += {two_pi};",
            "        }",
            "    } else {",
            f"        m = {zero};",
            "    }",
            "    return m;",
            "}",
            "",
        ]
    bodies = {
        "sign": f"return a > {zero} ? {one} : (a < {zero} ? -{one} : a);",
        "step": f"return a < {zero} ? {zero} : {one};",
        "square": f"return {prefix}_mod2pi(a) < {pi} ? {one} : -{one};",
        "sawtooth": f"return {prefix}_mod2pi(a) / {pi} - {one};",
    }
    for name in ("sign", "step", "square", "sawtooth"):
        if name in helpers:
            lines += [
                f"static {real} {prefix}_{name}({real} a)",
                "{",
                f"    {bodies[name]}",
                "}",
                "",
            ]
    return lines
