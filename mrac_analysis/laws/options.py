"""Declarative options of an adaptive law: one :class:`Option` per ``[adaptation]`` key.

A law lists its options once (``AdaptiveLaw.option_specs``); validation in ``from_options``, the
float vector of ``pack``, ``settings`` and the option table of ``docs/laws.md`` all derive from
that list. Every message names ``adaptation.<option>`` (the experiments re-key it to their own
table), what was expected and what was received.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exceptions import ScenarioError
from ..validation import describe, quote

__all__ = [
    "CHOICE",
    "FLAG",
    "NONNEGATIVE",
    "POSITIVE",
    "UNIT_INTERVAL",
    "VECTOR",
    "Option",
    "options_table",
    "require_nonnegative",
    "require_positive",
    "validation_order",
]

NONNEGATIVE = ">= 0"
POSITIVE = "> 0"
UNIT_INTERVAL = "in (0, 1]"
FLAG = "true or false"
VECTOR = "a list of numbers"
CHOICE = "one of"
RULES = (NONNEGATIVE, POSITIVE, UNIT_INTERVAL, FLAG, VECTOR, CHOICE)
"""The validation rules an option can declare."""


def _number(name: str, value: Any, law: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ScenarioError(
            f"adaptation.{name}: law '{law}' expects a number, got {describe(value)}"
        )
    try:
        out = float(value)
    except OverflowError:
        out = math.inf
    if not math.isfinite(out):
        raise ScenarioError(
            f"adaptation.{name}: must be finite for law '{law}', got {quote(value)}"
        )
    return out


def require_nonnegative(name: str, value: Any, law: str) -> float:
    """Validate a finite number ``>= 0``; the error names ``adaptation.<name>``."""
    out = _number(name, value, law)
    if out < 0:
        raise ScenarioError(f"adaptation.{name}: must be >= 0 for law '{law}', got {quote(value)}")
    return out


def require_positive(name: str, value: Any, law: str) -> float:
    """Validate a finite number ``> 0``; the error names ``adaptation.<name>``."""
    out = _number(name, value, law)
    if out <= 0:
        raise ScenarioError(f"adaptation.{name}: must be > 0 for law '{law}', got {quote(value)}")
    return out


def _unit_interval(name: str, value: Any, law: str) -> float:
    out = require_positive(name, value, law)
    if out > 1.0:
        raise ScenarioError(f"adaptation.{name}: must be in (0, 1] for law '{law}', got {value!r}")
    return out


def _flag(name: str, value: Any, law: str) -> bool:
    if not isinstance(value, bool):
        raise ScenarioError(
            f"adaptation.{name}: law '{law}' expects true or false, got {describe(value)}"
        )
    return value


def _vector(name: str, value: Any, law: str) -> tuple[float, ...]:
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        raise ScenarioError(
            f"adaptation.{name}: law '{law}' expects a list of numbers, got {describe(value)}"
        )
    items = list(value)
    if not items:
        raise ScenarioError(f"adaptation.{name}: law '{law}' expects a non-empty list")
    out = []
    for k, item in enumerate(items):
        if isinstance(item, (bool, np.bool_)) or not isinstance(
            item, (int, float, np.integer, np.floating)
        ):
            raise ScenarioError(
                f"adaptation.{name}[{k}]: law '{law}' expects a number, got {describe(item)}"
            )
        if not math.isfinite(float(item)):
            raise ScenarioError(
                f"adaptation.{name}[{k}]: must be finite for law '{law}', got {item!r}"
            )
        out.append(float(item))
    return tuple(out)


_VALIDATORS: Mapping[str, Callable[[str, Any, str], Any]] = {
    NONNEGATIVE: require_nonnegative,
    POSITIVE: require_positive,
    UNIT_INTERVAL: _unit_interval,
    FLAG: _flag,
    VECTOR: _vector,
}


@dataclass(frozen=True)
class Option:
    """One ``[adaptation]`` option of a law.

    Attributes
    ----------
    name : str
        The key, e.g. ``"sigma"``; also the attribute of the built law.
    doc : str
        One line for the documentation table.
    rule : str
        ``">= 0"``, ``"> 0"``, ``"in (0, 1]"`` (finite numbers), ``"true or false"``,
        ``"a list of numbers"`` or ``"one of"`` (with :attr:`choices`).
    default : Any
        The attribute's value when the option is absent (None: no value).
    required : str
        For an option that must be given: the noun of the message ``law 'x' requires
        <required> <name> <rule>`` (e.g. ``"a leakage"``). Empty: optional.
    choices : tuple of str
        The accepted strings of a ``"one of"`` option, in the order :meth:`packed` numbers them.
    when : (str, Any), optional
        ``(other option, value)``: the option only applies while that option has that value (it
        is validated after it).
    missing : str
        Message when :attr:`when` holds and the option is absent (empty: it then defaults).
    unused : str
        Message when the option is given but :attr:`when` does not hold; ``{value!r}`` is what
        was given and ``{other}`` / ``{other!r}`` the other option's value.
    check : callable, optional
        ``check(values, law)`` after the option is validated, with the values validated so far
        (a cross-check such as ``lower < upper``); raises :class:`ScenarioError`.
    """

    name: str
    doc: str
    rule: str = NONNEGATIVE
    default: Any = None
    required: str = ""
    choices: tuple[str, ...] = ()
    when: tuple[str, Any] | None = None
    missing: str = ""
    unused: str = ""
    check: Callable[[Mapping[str, Any], str], None] | None = None

    def __post_init__(self) -> None:
        if self.rule not in RULES:
            raise ValueError(f"option {self.name!r}: unknown rule {self.rule!r}; rules: {RULES}")
        if (self.rule == CHOICE) != bool(self.choices):
            raise ValueError(f"option {self.name!r}: choices go with rule {CHOICE!r} only")

    def validate(self, value: Any, law: str) -> Any:
        """The validated value (a float, bool, str or tuple of floats), or ScenarioError."""
        if self.rule == CHOICE:
            if isinstance(value, str) and value in self.choices:
                return value
            expected = " or ".join(
                [", ".join(repr(c) for c in self.choices[:-1]), repr(self.choices[-1])]
                if len(self.choices) > 1
                else [repr(self.choices[0])]
            )
            raise ScenarioError(
                f"adaptation.{self.name}: law '{law}' expects {expected}, got {value!r}"
            )
        return _VALIDATORS[self.rule](self.name, value, law)

    def resolve(self, given: Mapping[str, Any], values: Mapping[str, Any], law: str) -> Any:
        """This option's value from the ``given`` options (None: absent) and the ``values``
        validated before it, or ScenarioError."""
        value = given.get(self.name)
        if self.when is not None:
            other = values[self.when[0]]
            if other != self.when[1]:
                if value is not None:
                    raise ScenarioError(
                        f"adaptation.{self.name}: " + self.unused.format(value=value, other=other)
                    )
                return self.default
            if value is None and self.missing:
                raise ScenarioError(f"adaptation.{self.name}: {self.missing}")
        if value is None:
            if self.required:
                raise ScenarioError(
                    f"adaptation.{self.name}: law '{law}' requires {self.required} "
                    f"{self.name} {self.rule}"
                )
            return self.default
        out = self.validate(value, law)
        if self.check is not None:
            self.check({**values, self.name: out}, law)
        return out

    def packed(self, value: Any) -> list[float]:
        """The value as floats for ``pack``: numbers as they are (absent: 0), flags 0 or 1, a
        choice its index, a vector its entries."""
        if value is None:
            return [0.0]
        if self.rule == FLAG:
            return [1.0 if value else 0.0]
        if self.rule == CHOICE:
            return [float(self.choices.index(value))]
        if self.rule == VECTOR:
            return [float(v) for v in value]
        return [float(value)]

    def setting(self, value: Any) -> Any:
        """The validated value as ``settings`` records it (JSON types: a vector as a list)."""
        return list(value) if self.rule == VECTOR else value

    def describe(self) -> str:
        """``rule``, default and condition in words, for the documentation table."""
        rule = " or ".join(_literal(c) for c in self.choices) if self.rule == CHOICE else self.rule
        if self.required:
            return f"{rule}, required"
        parts = [rule]
        if self.when is not None:
            parts.append(f"only with {self.when[0]} = {_literal(self.when[1])}")
            if self.missing:
                parts.append("required then")
        if self.default is not None:
            parts.append(f"default {_literal(self.default)}")
        return ", ".join(parts)


def _literal(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    return f"{value:g}" if isinstance(value, float) else str(value)


def validation_order(specs: Sequence[Option]) -> tuple[Option, ...]:
    """``specs`` with every conditional option after the option it depends on (the order of
    validation, of ``settings`` and of the messages a user sees first)."""
    names = {spec.name for spec in specs}
    for spec in specs:
        if spec.when is not None and spec.when[0] not in names:
            raise ValueError(f"option {spec.name!r} depends on unknown option {spec.when[0]!r}")
    plain = [spec for spec in specs if spec.when is None]
    return (*plain, *(spec for spec in specs if spec.when is not None))


def options_table(specs: Sequence[Option]) -> str:
    """The Markdown table of ``specs`` (key, rule, meaning), as ``docs/laws.md`` shows it."""
    if not specs:
        return "No options."
    rows = ["| option | rule | meaning |", "| --- | --- | --- |"]
    rows += [
        f"| `{spec.name}` | {spec.describe()} | {spec.doc.replace('|', chr(92) + '|')} |"
        for spec in specs
    ]
    return "\n".join(rows)
