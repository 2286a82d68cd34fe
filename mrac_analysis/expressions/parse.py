"""The whitelist parser: scenario text to a sympy expression, node by node, never evaluated.

Every constant sub-expression is also evaluated in floating point while it is built, so that
division by zero, overflow and complex values are reported at the node that causes them.
"""

from __future__ import annotations

import ast
import math
import reprlib
import warnings
from collections.abc import Collection, Mapping

import sympy

from ..exceptions import ScenarioError
from ..schema import suggestion
from .vocabulary import (
    _ADDITIVE,
    _FUNCTION_TABLE,
    _MAX_EXACT_BITS,
    _MULTIPLICATIVE,
    _NONZERO_MANTISSA,
    _OPERATORS,
    _REJECTED,
    CONSTANTS,
    FUNCTIONS,
    MAX_DEPTH,
    MAX_EXPONENT,
    MAX_INT_DIGITS,
    MAX_NODES,
    MAX_TEXT_LENGTH,
    _character_problem,
    _quote,
)

__all__ = ["parse_expression"]

_Built = tuple[sympy.Expr, float | None]
"""A built sub-expression and, when it is constant, its float value."""


def parse_expression(
    text: str,
    *,
    key: str,
    symbols: Mapping[str, sympy.Symbol],
    allowed: Collection[str] | None = None,
    rule: str = "",
) -> sympy.Expr:
    """Parse a scenario expression into a sympy expression, without evaluating any text.

    Parameters
    ----------
    text : str
        The expression, e.g. ``"theta1*sin(x1) + theta2*x1*x2 + u"`` (the lesson plant's
        ``x2_dot``, section 9) or ``"0.8*sin(0.7*t) + 0.35*sin(1.9*t)"`` (its command ``r``).
    key : str
        Scenario key path named in every error message (e.g. ``"plant.equations[1]"``).
    symbols : Mapping[str, sympy.Symbol]
        The names the expression may use (states, input, parameters and, if the caller allows
        it, ``"t"``) and the symbols they stand for.
    allowed : collection of str, optional
        The names of ``symbols`` this expression may use (default: all of them). A name outside
        it is an error wherever it appears, even where its term vanishes (``0*x1``,
        ``1e-400*x1``, ``x1 - x1``): the check is on the text as written, before any folding.
    rule : str
        The sentence saying what ``allowed`` means, for that error (e.g. "the command may
        depend on time 't' only").

    Returns
    -------
    sympy.Expr
        The expression: ``a/b`` is built as ``a*b**-1``, so integer ratios are exact rationals;
        float literals are 53-bit floats; every free symbol is a value of ``symbols``.

    Raises
    ------
    ScenarioError
        If ``text`` is not a string, is empty, longer than :data:`MAX_TEXT_LENGTH`, contains a
        non-ASCII or control character, is not one expression, uses anything outside the
        whitelist, nests deeper than :data:`MAX_DEPTH` or has more than :data:`MAX_NODES`
        nodes, has an exponent that is not a numeric literal or exceeds :data:`MAX_EXPONENT`,
        an integer literal of more than :data:`MAX_INT_DIGITS` digits, or a value that is
        infinite, undefined or complex (``1e400``, ``1/0``, ``log(0)``, ``sqrt(-1)``); or if a
        name in ``symbols`` is a function or constant name.
    TypeError
        If a value of ``symbols`` is not a :class:`sympy.Symbol`.
    """
    if not isinstance(text, str):
        raise ScenarioError(
            f"{key}: an expression must be a string, got {type(text).__name__} {reprlib.repr(text)}"
        )
    reserved = sorted(set(symbols) & {*FUNCTIONS, *CONSTANTS})
    if reserved:
        raise ScenarioError(f"{key}: the declared names {reserved} are function or constant names")
    if not all(isinstance(symbol, sympy.Symbol) for symbol in symbols.values()):
        raise TypeError(f"parse_expression: the values of symbols must be sympy.Symbol ({key})")
    builder = _Builder(text, key, symbols)
    if len(text) > MAX_TEXT_LENGTH:
        raise builder.fail(f"has {len(text)} characters, more than the limit of {MAX_TEXT_LENGTH}")
    char_problem = _character_problem(text, "column")
    if char_problem is not None:
        raise builder.fail(char_problem)
    if not text.strip():
        raise builder.fail("is empty")
    if "#" in text:
        # Python would silently drop everything after it as a comment.
        raise builder.fail(f"contains '#' at column {text.index('#') + 1}, which is not allowed")
    try:
        with warnings.catch_warnings():
            # Python warns about oddities such as '1if'; the error below, or none, is the answer.
            warnings.simplefilter("ignore", SyntaxWarning)
            warnings.simplefilter("ignore", DeprecationWarning)
            tree = ast.parse(text, mode="eval")
    except SyntaxError as error:
        column = f" at column {error.offset}" if error.offset else ""
        raise builder.fail(f"is not a single valid expression ({error.msg}{column})") from None
    except (RecursionError, MemoryError):
        raise builder.fail(
            "is too deeply nested or too long for Python's parser "
            f"(the limits are {MAX_DEPTH} levels and {MAX_NODES} nodes)"
        ) from None
    builder.check_size(tree.body)
    expr = builder.build(tree.body)[0]
    stray = sorted(builder.used - set(symbols if allowed is None else allowed))
    if stray:
        raise ScenarioError(
            f"{key}: {rule or 'uses names it may not use'}, but {_quote(text)} uses "
            f"{', '.join(stray)}"
        )
    for atom in expr.atoms():
        if atom in (sympy.zoo, sympy.nan, sympy.oo, -sympy.oo, sympy.I):
            raise builder.fail(f"is undefined, infinite or complex (it simplifies to {atom})")
        if not _is_finite(atom):
            raise builder.fail("makes a constant outside the float range")
    return expr


class _Builder:
    """Build a sympy expression from the AST of one text, checking every node."""

    def __init__(self, text: str, key: str, symbols: Mapping[str, sympy.Symbol]) -> None:
        self.text = text
        self.key = key
        self.symbols = symbols
        self.used: set[str] = set()

    def fail(self, problem: str) -> ScenarioError:
        names = ", ".join(self.symbols) if self.symbols else "(none declared)"
        return ScenarioError(
            f"{self.key}: {_quote(self.text)} {problem}; expressions may use numbers, the names "
            f"{names}, the constant pi, + - * / and ** with a numeric literal exponent of "
            f"magnitude at most {MAX_EXPONENT}, and the functions {', '.join(FUNCTIONS)} "
            "with one argument each"
        )

    def at(self, node: ast.expr, token: str | None = None, column: int | None = None) -> str:
        """Quote the source of ``node`` (or ``token``) and say where it is."""
        source = token if token is not None else ast.get_source_segment(self.text, node) or ""
        line = f"line {node.lineno}, " if "\n" in self.text else ""
        column = node.col_offset if column is None else column
        return f"{_quote(source)} at {line}column {column + 1}"

    def check_size(self, root: ast.expr) -> None:
        """Reject trees deeper than MAX_DEPTH or with more than MAX_NODES nodes, iteratively."""
        count = 0
        stack = [(root, 1)]
        while stack:
            node, depth = stack.pop()
            count += 1
            if count > MAX_NODES:
                raise self.fail(f"has more than {MAX_NODES} nodes, the limit")
            if depth > MAX_DEPTH:
                raise self.fail(f"nests more than {MAX_DEPTH} levels deep ({self.at(node)})")
            for child in ast.iter_child_nodes(node):
                if isinstance(child, ast.expr):
                    stack.append((child, depth if _continues_chain(node, child) else depth + 1))

    def checked(self, expr: sympy.Expr, value: float | complex | None, node: ast.expr) -> _Built:
        """Check the sympy result and float value of ``node``."""
        if expr in (sympy.zoo, sympy.nan, sympy.oo, -sympy.oo):
            raise self.fail(f"is undefined or infinite in {self.at(node)} (sympy gives {expr})")
        if expr.is_Number:
            if expr.is_Rational and _bits(expr) > _MAX_EXACT_BITS:
                raise self.fail(f"makes an exact constant too large in {self.at(node)}")
            try:
                value = float(expr)
            except OverflowError:
                value = math.inf
        elif not all(_is_finite(part) for part in (expr.as_coeff_Add()[0], expr.as_coeff_Mul()[0])):
            # sympy folds float terms out of exp(x1 + 1e300); a function of such a number
            # would ask mpmath for thousands of digits, so stop here.
            raise self.fail(f"makes a constant outside the float range in {self.at(node)}")
        if isinstance(value, complex):
            raise self.fail(f"has a complex value in {self.at(node)}")
        if value is not None and not math.isfinite(value):
            raise self.fail(f"overflows a float in {self.at(node)}")
        return expr, value

    def build(self, node: ast.expr) -> _Built:
        if isinstance(node, ast.Constant):
            return self.number(node)
        if isinstance(node, ast.Name):
            return self.name(node)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.UAdd):
            return self.build(node.operand)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            expr, value = self.build(node.operand)
            return self.checked(-expr, None if value is None else -value, node)
        if isinstance(node, ast.BinOp) and isinstance(node.op, _ADDITIVE):
            return self.sum(node)
        if isinstance(node, ast.BinOp) and isinstance(node.op, _MULTIPLICATIVE):
            return self.product(node)
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow):
            return self.power(node)
        if isinstance(node, ast.BinOp | ast.UnaryOp):
            token = _OPERATORS.get(type(node.op), type(node.op).__name__)
            return self.reject(f"the operator {token!r} ({self.at(node)})")
        if isinstance(node, ast.Call):
            return self.call(node)
        if isinstance(node, ast.Attribute):
            line = self.text.splitlines()[(node.end_lineno or node.lineno) - 1]
            column = line.rfind(".", 0, (node.end_col_offset or 0) - len(node.attr))
            return self.reject(f"attribute access ({self.at(node, '.' + node.attr, column)})")
        what = _REJECTED.get(type(node), f"the construct {type(node).__name__}")
        return self.reject(f"{what} ({self.at(node)})")

    def reject(self, what: str) -> _Built:
        raise self.fail(f"uses {what}, which is not allowed")

    def number(self, node: ast.Constant) -> _Built:
        value = node.value
        if isinstance(value, bool) or not isinstance(value, int | float):
            kinds = {bool: "a boolean", str: "a string", bytes: "a bytes literal"}
            kind = kinds.get(type(value), f"the {type(value).__name__} literal")
            return self.reject(f"{kind} ({self.at(node)})")
        if isinstance(value, int):
            if abs(value) >= 10**MAX_INT_DIGITS:
                raise self.fail(
                    f"has an integer literal with more than {MAX_INT_DIGITS} digits "
                    f"({self.at(node)}); write large numbers as floats such as 1.5e20"
                )
            return sympy.Integer(value), float(value)
        if not math.isfinite(value):
            raise self.fail(f"has a float literal that overflows to infinity ({self.at(node)})")
        if value == 0.0 and _NONZERO_MANTISSA.match(ast.get_source_segment(self.text, node) or ""):
            raise self.fail(
                f"has a float literal that underflows to zero ({self.at(node)}); the smallest "
                "positive float is about 5e-324"
            )
        return sympy.Float(value), value

    def name(self, node: ast.Name) -> _Built:
        if node.id in self.symbols:
            self.used.add(node.id)
            return self.symbols[node.id], None
        if node.id in CONSTANTS:
            return CONSTANTS[node.id], float(CONSTANTS[node.id])
        if node.id in FUNCTIONS:
            raise self.fail(f"uses the function {self.at(node)} without calling it")
        raise self.fail(f"uses the undeclared name {self.at(node)}{self.suggest(node.id)}")

    def suggest(self, name: str) -> str:
        choices = [*self.symbols, *FUNCTIONS, *CONSTANTS]
        return suggestion(name, choices, style="()")

    def sum(self, node: ast.BinOp) -> _Built:
        terms: list[sympy.Expr] = []
        total: float | None = 0.0
        for op, operand in _chain(node, _ADDITIVE):
            expr, value = self.build(operand)
            if isinstance(op, ast.Sub):
                expr, value = -expr, None if value is None else -value
            terms.append(expr)
            total = None if total is None or value is None else total + value
        return self.checked(sympy.Add(*terms), total, node)

    def product(self, node: ast.BinOp) -> _Built:
        factors: list[sympy.Expr] = []
        total: float | None = 1.0
        for op, operand in _chain(node, _MULTIPLICATIVE):
            expr, value = self.build(operand)
            if isinstance(op, ast.Div):
                if value == 0.0:
                    raise self.fail(f"divides by zero ({self.at(operand)} is zero)")
                expr, value = self.raise_to(expr, value, -1, operand)
            factors.append(expr)
            total = None if total is None or value is None else total * value
            if total is not None and not math.isfinite(total):
                raise self.fail(f"overflows a float in {self.at(node)}")
        return self.checked(sympy.Mul(*factors), total, node)

    def power(self, node: ast.BinOp) -> _Built:
        literal, negative = node.right, False
        if isinstance(literal, ast.UnaryOp) and isinstance(literal.op, ast.USub | ast.UAdd):
            negative = isinstance(literal.op, ast.USub)
            literal = literal.operand
        if not isinstance(literal, ast.Constant) or not isinstance(literal.value, int | float):
            raise self.fail(
                f"has the exponent {self.at(node.right)}, which is not a numeric literal; "
                "for a variable power a**b write exp(b*log(a))"
            )
        self.number(literal)  # rejects booleans, long integers and infinities
        exponent = float(-literal.value if negative else literal.value)
        if abs(exponent) > MAX_EXPONENT:
            raise self.fail(
                f"has the exponent {self.at(node.right)}, larger in magnitude than the limit "
                f"{MAX_EXPONENT}"
            )
        base, value = self.build(node.left)
        power = int(exponent) if exponent.is_integer() else exponent
        return self.raise_to(base, value, power, node)

    def raise_to(
        self, base: sympy.Expr, value: float | None, power: float, node: ast.expr
    ) -> _Built:
        coefficient = base.as_coeff_Mul()[0]
        if (
            isinstance(power, int)
            and coefficient.is_Rational
            and _bits(coefficient) * abs(power) > _MAX_EXACT_BITS
        ):
            raise self.fail(f"makes an exact constant too large in {self.at(node)}")
        if coefficient.is_Float and power * math.log2(abs(float(coefficient)) or 1.0) > 1024:
            raise self.fail(f"makes a constant outside the float range in {self.at(node)}")
        result_value: float | complex | None = None
        if value is not None:
            try:
                result_value = value**power
            except ZeroDivisionError:
                raise self.fail(f"raises zero to a negative power in {self.at(node)}") from None
            except OverflowError:
                result_value = math.inf
        exponent = sympy.Integer(power) if isinstance(power, int) else sympy.Float(power)
        result = sympy.Pow(base, exponent)
        for factor in sympy.Mul.make_args(result):
            if factor.is_Pow and factor.exp.is_Number and abs(factor.exp) > MAX_EXPONENT:
                raise self.fail(
                    f"combines powers into the exponent {factor.exp} in {self.at(node)}, larger "
                    f"in magnitude than the limit {MAX_EXPONENT}"
                )
        return self.checked(result, result_value, node)

    def call(self, node: ast.Call) -> _Built:
        function = node.func
        if isinstance(function, ast.Attribute):
            return self.build(function)
        parenthesised = isinstance(function, ast.Name) and (
            function.col_offset != node.col_offset or function.lineno != node.lineno
        )
        if not isinstance(function, ast.Name) or parenthesised:
            return self.reject(f"a call of something other than a function name ({self.at(node)})")
        if function.id not in FUNCTIONS:
            raise self.fail(
                f"calls {self.at(function)}, which is not an allowed function"
                f"{self.suggest(function.id)}"
            )
        if node.keywords or len(node.args) != 1 or isinstance(node.args[0], ast.Starred):
            raise self.fail(f"calls {function.id}() without exactly one argument ({self.at(node)})")
        argument, value = self.build(node.args[0])
        result_value = None
        if value is not None:
            try:
                result_value = _FUNCTION_TABLE[function.id][1](value)
            except OverflowError:
                result_value = math.inf
            except ValueError:
                raise self.fail(f"is undefined or complex in {self.at(node)}") from None
        return self.checked(FUNCTIONS[function.id](argument), result_value, node)


def _is_finite(number: sympy.Basic) -> bool:
    """Whether a float atom is a finite double that has not underflowed to zero.

    Exact rationals are bounded separately, by their bit length.
    """
    if not number.is_Float:
        return True
    value = float(number)
    return math.isfinite(value) and (value != 0.0 or number.is_zero)


def _bits(number: sympy.Rational) -> int:
    return max(int(number.p).bit_length(), int(number.q).bit_length())


def _continues_chain(parent: ast.AST, child: ast.AST) -> bool:
    """Whether ``child`` is the left operand of ``parent`` in one ``+ -`` or ``* /`` chain."""
    if (
        not (isinstance(parent, ast.BinOp) and isinstance(child, ast.BinOp))
        or parent.left is not child
    ):
        return False
    return any(
        isinstance(parent.op, kind) and isinstance(child.op, kind)
        for kind in (_ADDITIVE, _MULTIPLICATIVE)
    )


def _chain(
    node: ast.BinOp, kinds: tuple[type[ast.operator], ...]
) -> list[tuple[ast.AST, ast.expr]]:
    """Flatten ``a + b - c`` into ``[(+, a), (+, b), (-, c)]`` without recursion.

    Building the chain as one ``sympy.Add`` (or ``Mul``) keeps long sums linear in time; folding
    them pairwise is quadratic in sympy.
    """
    operands: list[tuple[ast.AST, ast.expr]] = []
    current: ast.expr = node
    while isinstance(current, ast.BinOp) and isinstance(current.op, kinds):
        operands.append((current.op, current.right))
        current = current.left
    operands.append((kinds[0](), current))
    return operands[::-1]
