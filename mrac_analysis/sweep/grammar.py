"""The text grammar of sweep values: ``KEY=V1,V2,...`` grids and ``KEY=uniform(a,b)`` draws.

Nothing is evaluated: values are numbers, booleans, (nested) lists or strings, read by hand.
"""

from __future__ import annotations

import re
from typing import Any

from ..exceptions import ScenarioError
from ..validation import quote
from .distributions import DISTRIBUTIONS, Distribution

__all__ = [
    "MAX_INT_DIGITS",
    "MAX_VALUE_DEPTH",
    "parse_distribution",
    "parse_grid",
    "parse_value",
    "parse_vary",
]

_KEY = re.compile(r"[A-Za-z_][\w-]*(\.[A-Za-z_][\w-]*)*(\[\d+\])?")
_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")
_INTEGER = re.compile(r"[+-]?\d+")
_DISTRIBUTION = re.compile(r"\s*([a-z]+)\s*\((.*)\)\s*")
MAX_VALUE_DEPTH = 8
"""Deepest nesting of lists in a ``--grid`` value (a matrix needs two levels)."""
MAX_INT_DIGITS = 30
"""Most digits of an integer in a ``--grid`` value (Python refuses to convert > 4300)."""


def _split_top_level(text: str, where: str) -> list[str]:
    """Split on commas outside brackets, parentheses and quotes."""
    parts: list[str] = []
    depth = 0
    quote = ""
    start = 0
    for i, char in enumerate(text):
        if quote:
            if char == quote:
                quote = ""
        elif char in "\"'":
            quote = char
        elif char in "[(":
            depth += 1
        elif char in "])":
            depth -= 1
            if depth < 0:
                raise ScenarioError(f"{where}: unbalanced {char!r} at column {i + 1}")
        elif char == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    if quote or depth:
        raise ScenarioError(f"{where}: unclosed {'quote' if quote else 'bracket'}")
    parts.append(text[start:])
    return parts


def parse_value(text: str, *, where: str = "value") -> Any:
    """One grid value: a number, ``true``/``false``, a ``[list, ...]``, or a string.

    Strings may be quoted (``"0.5*sin(t)"``); unquoted text that is not a number is a string
    too (``gradient``). Lists nest at most :data:`MAX_VALUE_DEPTH` deep. Nothing is evaluated.
    """
    return _parse_value(text, where, depth=0)


def _parse_value(text: str, where: str, *, depth: int) -> Any:
    token = text.strip()
    if not token:
        raise ScenarioError(f"{where}: empty value")
    if token.startswith("["):
        if depth >= MAX_VALUE_DEPTH:
            raise ScenarioError(
                f"{where}: lists nest more than {MAX_VALUE_DEPTH} deep; scenario values are "
                "numbers, lists of numbers or matrices such as [[8,0],[0,8]]"
            )
        if not token.endswith("]"):
            raise ScenarioError(f"{where}: list {quote(token)} does not end with ']'")
        inner = token[1:-1].strip()
        if not inner:
            return []
        return [
            _parse_value(item, where, depth=depth + 1) for item in _split_top_level(inner, where)
        ]
    if token in ("true", "false"):
        return token == "true"
    if _INTEGER.fullmatch(token):
        if len(token.lstrip("+-")) > MAX_INT_DIGITS:
            raise ScenarioError(
                f"{where}: the integer {quote(token)} has more than {MAX_INT_DIGITS} digits; "
                "write large numbers as floats such as 1.5e20"
            )
        return int(token)
    if _NUMBER.fullmatch(token):
        return float(token)
    if len(token) >= 2 and token[0] == token[-1] and token[0] in "\"'":
        return token[1:-1]
    return token


def _split_assignment(text: str, option: str) -> tuple[str, str]:
    key, equals, rest = text.partition("=")
    key = key.strip()
    if not equals or not rest.strip():
        raise ScenarioError(f"{option} {quote(text)}: expected KEY=VALUES")
    if not _KEY.fullmatch(key):
        raise ScenarioError(
            f"{option} {quote(text)}: {quote(key)} is not a dotted scenario key such as "
            "adaptation.gamma"
        )
    return key, rest


def parse_grid(text: str) -> tuple[str, list[Any]]:
    """``"KEY=V1,V2,..."`` → ``(KEY, [V1, V2, ...])`` (values by :func:`parse_value`)."""
    key, rest = _split_assignment(text, "--grid")
    where = f"--grid {key}"
    values = [parse_value(item, where=where) for item in _split_top_level(rest, where)]
    return key, values


def _number(text: str, where: str) -> float:
    token = text.strip()
    if not _NUMBER.fullmatch(token):
        raise ScenarioError(f"{where}: {quote(token)} is not a number")
    return float(token)


def parse_distribution(text: str, *, where: str = "distribution") -> Distribution:
    """``"uniform(a,b)"`` or ``"normal(m,s)"`` → a :class:`Distribution`."""
    match = _DISTRIBUTION.fullmatch(text)
    if match is None or match.group(1) not in DISTRIBUTIONS:
        raise ScenarioError(
            f"{where}: {quote(text.strip())} is not a distribution; use uniform(a,b) or normal(m,s)"
        )
    name, inner = match.groups()
    args = [_number(item, where) for item in _split_top_level(inner, where)]
    if len(args) != 2:
        raise ScenarioError(f"{where}: {name}() takes 2 numbers, got {len(args)}")
    try:
        return DISTRIBUTIONS[name](*args)
    except ScenarioError as exc:
        raise ScenarioError(f"{where}: {exc}") from None


def parse_vary(text: str) -> tuple[str, Distribution]:
    """``"KEY=uniform(a,b)"`` or ``"KEY=normal(m,s)"`` → ``(KEY, distribution)``."""
    key, rest = _split_assignment(text, "--vary")
    return key, parse_distribution(rest, where=f"--vary {key}")
