"""Safe parsing of scenario expressions into sympy, and printing them as numba source or mathtext.

Scenario files come from strangers, so their strings (``"theta1*sin(x1) + theta2*x1*x2 + u"``,
``"0.8*sin(0.7*t) + 0.35*sin(1.9*t)"``) never reach ``eval``, ``exec``, ``sympify``,
``parse_expr`` or ``lambdify``. They are parsed with :func:`ast.parse` and the sympy tree is
built node by node from a whitelist: numeric literals, declared names, ``pi``, ``+ - * / **``
with a literal exponent, and one-argument calls of the functions in :data:`FUNCTIONS`.

Every constant sub-expression is also evaluated in floating point while it is built, so that
division by zero, overflow and complex values are reported at the node that causes them, and
sympy is never asked for a huge exact number or a function of an out-of-range float.
"""

from __future__ import annotations

import ast
import keyword
import math
import re
import reprlib
import unicodedata
import warnings
from collections.abc import Callable, Collection, Mapping
from types import MappingProxyType

import sympy

from mrac_analysis.exceptions import ScenarioError
from mrac_analysis.schema import closest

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

MAX_TEXT_LENGTH = 10_000
"""Longest accepted expression text, in characters."""
MAX_DEPTH = 100
"""Deepest accepted nesting of sub-expressions (a chain ``a + b - c`` counts as one level)."""
MAX_NODES = 2_000
"""Largest accepted number of expression nodes (names, numbers, operations, calls)."""
MAX_EXPONENT = 64
"""Largest magnitude of a ``**`` exponent, which must be a numeric literal."""
MAX_INT_DIGITS = 15
"""Most digits in an integer literal."""
MAX_NAME_LENGTH = 64
"""Longest accepted user-declared name."""
_MAX_EXACT_BITS = 4096  # exact rationals this large are far outside float range anyway
_QUOTE_LENGTH = 80
# A float literal whose digits before the exponent are not all zero (1e-400, 0.5e-999, 1_0e-400).
_NONZERO_MANTISSA = re.compile(r"[0-9_.]*[1-9]")


def _float_sign(value: float) -> float:
    return float(value > 0.0) - float(value < 0.0)


_FunctionRow = tuple[Callable[[sympy.Expr], sympy.Expr], Callable[[float], float], str]
# One row per allowed function: its sympy function, its float twin for folding constants, and
# how to_numba_source writes it (sqrt is printed from the power it becomes).
_FUNCTION_TABLE: Mapping[str, _FunctionRow] = {
    "sin": (sympy.sin, math.sin, "math.sin({})"),
    "cos": (sympy.cos, math.cos, "math.cos({})"),
    "tan": (sympy.tan, math.tan, "math.tan({})"),
    "exp": (sympy.exp, math.exp, "math.exp({})"),
    "log": (sympy.log, math.log, "math.log({})"),
    "sqrt": (sympy.sqrt, math.sqrt, "math.sqrt({})"),
    "abs": (sympy.Abs, abs, "abs({})"),
    "tanh": (sympy.tanh, math.tanh, "math.tanh({})"),
    "sign": (sympy.sign, _float_sign, "math.tanh(({}) * 1e300 * 1e300)"),
}
FUNCTIONS: Mapping[str, Callable[[sympy.Expr], sympy.Expr]] = MappingProxyType(
    {name: row[0] for name, row in _FUNCTION_TABLE.items()}
)
"""The functions a scenario expression may call, each with exactly one positional argument."""

CONSTANTS: Mapping[str, sympy.Expr] = MappingProxyType({"pi": sympy.pi})
"""The named constants a scenario expression may use."""

RESERVED_NAMES: frozenset[str] = frozenset([*FUNCTIONS, *CONSTANTS, *keyword.kwlist])
"""Names that cannot be declared as states, inputs or parameters (``t`` is left to the caller)."""

_REJECTED: Mapping[type[ast.AST], str] = {
    ast.Attribute: "attribute access",
    ast.Subscript: "subscripting",
    ast.Lambda: "a lambda",
    ast.IfExp: "a conditional expression (... if ... else ...)",
    ast.Compare: "a comparison",
    ast.BoolOp: "a boolean operator (and/or)",
    ast.NamedExpr: "an assignment expression (:=)",
    ast.JoinedStr: "an f-string",
    ast.ListComp: "a comprehension",
    ast.SetComp: "a comprehension",
    ast.DictComp: "a comprehension",
    ast.GeneratorExp: "a comprehension",
    ast.Tuple: "a tuple",
    ast.List: "a list",
    ast.Dict: "a dict",
    ast.Set: "a set",
    ast.Starred: "starred unpacking",
}
_OPERATORS: Mapping[type[ast.AST], str] = {
    ast.Mod: "%",
    ast.FloorDiv: "//",
    ast.MatMult: "@",
    ast.LShift: "<<",
    ast.RShift: ">>",
    ast.BitOr: "|",
    ast.BitXor: "^",
    ast.BitAnd: "&",
    ast.Not: "not",
    ast.Invert: "~",
}
_ADDITIVE = (ast.Add, ast.Sub)
_MULTIPLICATIVE = (ast.Mult, ast.Div)

_Built = tuple[sympy.Expr, float | None]
"""A built sub-expression and, when it is constant, its float value."""


def _quote(text: str) -> str:
    """Quote ``text`` for an error message, truncated to about 80 characters."""
    return repr(text if len(text) <= _QUOTE_LENGTH else text[: _QUOTE_LENGTH - 1] + "…")


def _character_problem(text: str, where: str) -> str | None:
    """Describe the first non-ASCII or control character of ``text``, or return None."""
    for position, char in enumerate(text, start=1):
        if char.isascii() and (char.isprintable() or char in "\t\n\r"):
            continue
        name = unicodedata.name(char, "")
        label = f"U+{ord(char):04X}" + (f" ({name})" if name else "")
        if char.isprintable() and not char.isspace():
            label = f"{char!r} {label}"
        kind = "control" if char.isascii() else "non-ASCII"
        problem = f"contains the {kind} character {label} at {where} {position}"
        folded = unicodedata.normalize("NFKC", char)
        if folded != char and folded.isascii() and folded.isprintable():
            problem += f", which Python would silently read as {folded!r}"
        if name.startswith("GREEK SMALL LETTER "):
            problem += f" (spell it {name.rsplit(' ', 1)[-1].lower()!r})"
        return problem + "; only ASCII letters, digits, spaces and operators are allowed"
    return None


def check_identifier(name: str, *, key: str) -> str:
    """Validate a user-declared name (a state, input or parameter name).

    Parameters
    ----------
    name : str
        The declared name, e.g. ``"x1"``, ``"theta_1"`` or ``"u"``.
    key : str
        Scenario key path of the declaration, named in the error message.

    Returns
    -------
    str
        ``name``, unchanged.

    Raises
    ------
    ScenarioError
        If ``name`` is not a string, is empty, longer than :data:`MAX_NAME_LENGTH`, contains a
        non-ASCII character (Python would NFKC-normalise ``ｓｉｎ`` to ``sin``), is not a Python
        identifier, starts with ``_``, or is in :data:`RESERVED_NAMES`.
    """
    if not isinstance(name, str):
        raise ScenarioError(
            f"{key}: a name must be a string, got {type(name).__name__} {reprlib.repr(name)}"
        )
    if not name:
        problem = "is empty"
    elif len(name) > MAX_NAME_LENGTH:
        problem = f"has {len(name)} characters, more than the limit of {MAX_NAME_LENGTH}"
    elif (char_problem := _character_problem(name, "position")) is not None:
        problem = char_problem
    elif not name.isidentifier():
        problem = "is not an identifier (letters, digits and '_', not starting with a digit)"
    elif name.startswith("_"):
        problem = "starts with '_', which is reserved"
    elif keyword.iskeyword(name):
        problem = "is a Python keyword"
    elif name in FUNCTIONS:
        problem = f"is the name of the function {name}()"
    elif name in CONSTANTS:
        problem = f"is the name of the constant {name}"
    else:
        return name
    raise ScenarioError(
        f"{key}: the name {_quote(name)} {problem}; names must be ASCII identifiers of at most "
        f"{MAX_NAME_LENGTH} characters, not starting with '_' and not one of "
        f"{', '.join([*FUNCTIONS, *CONSTANTS])} or a Python keyword, such as x1, theta_1 or u"
    )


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
        match = closest(name, choices)
        return f" (did you mean {match!r}?)" if match else ""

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


_ADD, _MUL, _UNARY, _POW, _ATOM = range(5)
_SOURCE_TEMPLATES: Mapping[object, str] = {
    function: template for function, _, template in _FUNCTION_TABLE.values()
} | {sympy.cot: "(1.0/math.tan({}))"}
_EXACT_FLOAT_INT = 2**53
_ATOMIC_NAME = re.compile(r"[A-Za-z_]\w*(\[\d+\])?")


def to_numba_source(expr: sympy.Expr, names: Mapping[sympy.Symbol, str]) -> str:
    """Print ``expr`` as a scalar Python expression that numba compiles in nopython mode.

    The source uses only ``math.<function>``, ``abs``, arithmetic and float literals; it needs
    ``import math`` in the module that compiles it.

    Parameters
    ----------
    expr : sympy.Expr
        A real expression, typically from :func:`parse_expression` or derived from one.
    names : Mapping[sympy.Symbol, str]
        Source text for each free symbol, e.g. ``{x1: "x[0]", theta1: "theta[0]", t: "t"}``.

    Returns
    -------
    str
        The source. Floats are printed with :func:`repr` (``float(printed) == value``), exact
        rationals as ``(29.0/24.0)``, integer powers as ``x**2`` with an int exponent, square
        roots as ``math.sqrt``, negative powers as ``1.0/(...)``, ``pi`` as ``math.pi``.
        ``sign(a)`` is printed as ``math.tanh((a) * 1e300 * 1e300)``: exactly +1.0 or -1.0 for
        every nonzero ``a`` (subnormals and infinities included) and ±0.0 at zero. It evaluates
        ``a`` once, so nested signs do not double the source per level, but it relies on IEEE
        evaluation order (do not compile it with ``fastmath=True``), and pure-Python evaluation
        with numpy scalars warns about the intended overflow.

    Raises
    ------
    ValueError
        If a free symbol of ``expr`` is missing from ``names``, or ``expr`` contains something
        that cannot be printed (an infinity, a complex number, an unsupported function).
    """
    missing = sorted(str(symbol) for symbol in expr.free_symbols - set(names))
    if missing:
        raise ValueError(f"to_numba_source: no source name given for the symbols {missing}")
    return _print(expr, names)[0]


def _wrap(printed: tuple[str, int], precedence: int) -> str:
    source, own = printed
    return source if own >= precedence else f"({source})"


def _print_number(number: sympy.Expr) -> tuple[str, int]:
    if (
        number.is_Rational
        and not number.is_Integer
        and abs(number.p) <= _EXACT_FLOAT_INT
        and number.q <= _EXACT_FLOAT_INT
    ):
        return f"({float(number.p)!r}/{float(number.q)!r})", _ATOM
    value = float(number)
    if not math.isfinite(value):
        raise ValueError(f"to_numba_source: the constant {number!s} is not a finite float")
    return (repr(value), _ATOM) if value >= 0 else (f"({value!r})", _ATOM)


def _print(expr: sympy.Expr, names: Mapping[sympy.Symbol, str]) -> tuple[str, int]:
    if expr.is_Symbol:
        name = names[expr]
        return name, _ATOM if _ATOMIC_NAME.fullmatch(name) else _ADD
    if expr is sympy.pi:
        return "math.pi", _ATOM
    if expr is sympy.E:
        return "math.e", _ATOM
    if expr.is_Number:
        return _print_number(expr)
    if expr.is_Add:
        parts: list[str] = []
        for term in expr.args:
            if parts and term.could_extract_minus_sign():
                parts.append(f"- {_wrap(_print(-term, names), _MUL)}")
            else:
                parts.append(("+ " if parts else "") + _wrap(_print(term, names), _MUL))
        return " ".join(parts), _ADD
    if expr.is_Mul:
        return _print_product(expr, names)
    if expr.is_Pow:
        return _print_power(expr.base, expr.exp, names)
    if expr.is_Function and len(expr.args) == 1:
        template = _SOURCE_TEMPLATES.get(type(expr))
        if template is not None:
            return template.format(_print(expr.args[0], names)[0]), _ATOM
    raise ValueError(f"to_numba_source: cannot print {type(expr).__name__} in {expr}")


def _print_product(expr: sympy.Expr, names: Mapping[sympy.Symbol, str]) -> tuple[str, int]:
    coefficient, rest = expr.as_coeff_Mul()
    if coefficient == -1:
        return f"-{_wrap(_print(rest, names), _POW)}", _UNARY
    numerator: list[str] = []
    denominator: list[sympy.Expr] = []
    for factor in sympy.Mul.make_args(expr):
        if factor.is_Pow and factor.exp.is_Number and factor.exp < 0:
            denominator.append(sympy.Pow(factor.base, -factor.exp))
        else:
            numerator.append(_wrap(_print(factor, names), _MUL))
    source = "*".join(numerator) if numerator else "1.0"
    if denominator:
        source += f"/({'*'.join(_wrap(_print(f, names), _MUL) for f in denominator)})"
    return source, _MUL


def _print_power(
    base: sympy.Expr, exponent: sympy.Expr, names: Mapping[sympy.Symbol, str]
) -> tuple[str, int]:
    if not exponent.is_Number:
        return f"{_wrap(_print(base, names), _ATOM)}**{_wrap(_print(exponent, names), _ATOM)}", _POW
    if exponent < 0:
        return f"1.0/({_print_power(base, -exponent, names)[0]})", _MUL
    printed_base = _print(base, names)
    if exponent.is_Integer or (exponent.is_Float and float(exponent).is_integer()):
        return f"{_wrap(printed_base, _ATOM)}**{int(exponent)}", _POW
    if float(exponent) == 0.5:
        return f"math.sqrt({printed_base[0]})", _ATOM
    if exponent.is_Rational and exponent.q == 2:
        return f"math.sqrt({printed_base[0]})**{int(exponent.p)}", _POW
    return f"{_wrap(printed_base, _ATOM)}**{_print_number(exponent)[0]}", _POW


_GREEK_LETTERS = """alpha beta gamma delta epsilon zeta eta theta iota kappa lambda mu nu xi pi rho
sigma tau upsilon phi chi psi omega Gamma Delta Theta Lambda Xi Pi Sigma Upsilon Phi Psi Omega"""
_GREEK = frozenset(_GREEK_LETTERS.split())


def _default_latex_name(name: str) -> str:
    """LaTeX for a declared name: ``x1 -> x_{1}``, ``theta2 -> \\theta_{2}``, ``xm1 -> x_{m1}``."""
    head, underscore, tail = name.partition("_")
    if not underscore:
        match = re.fullmatch(r"([A-Za-z]+)(\d*)", name)
        if match is None:
            return rf"\mathrm{{{name}}}"
        letters, digits = match.groups()
        if letters in _GREEK or len(letters) == 1:
            head, tail = letters, digits
        elif digits:
            head, tail = letters[0], letters[1:] + digits
        else:
            return rf"\mathrm{{{letters}}}"
    if head in _GREEK:
        head = "\\" + head
    elif len(head) > 1:
        head = rf"\mathrm{{{head}}}"
    return f"{head}_{{{tail.replace('_', ',')}}}" if tail else head


def to_mathtext(expr: sympy.Expr, names: Mapping[sympy.Symbol, str] | None = None) -> str:
    """Return LaTeX for ``expr`` that matplotlib's mathtext renders without a TeX installation.

    Parameters
    ----------
    expr : sympy.Expr
        The expression to typeset.
    names : Mapping[sympy.Symbol, str], optional
        LaTeX for some or all symbols (e.g. ``{theta1: r"\\hat\\theta_{1}"}``). Any other symbol
        is typeset from its name: ``x1 -> x_{1}``, ``theta2 -> \\theta_{2}``,
        ``xm1 -> x_{m1}``, ``theta_hat_1 -> \\theta_{hat,1}``, ``u -> u``.

    Returns
    -------
    str
        The LaTeX, without surrounding ``$``; ``\\operatorname{f}`` is replaced by
        ``\\mathrm{f}`` (e.g. ``\\mathrm{sign}``), which every mathtext version supports.
    """
    given = dict(names or {})
    symbol_names = {
        symbol: given.get(symbol, _default_latex_name(str(symbol))) for symbol in expr.free_symbols
    }
    latex = sympy.latex(expr, symbol_names=symbol_names)
    return re.sub(r"\\operatorname\{(\w+)\}", r"\\mathrm{\1}", latex)
