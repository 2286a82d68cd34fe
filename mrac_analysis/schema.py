"""The file format's shared rules, at the bottom of the package (it imports only validation).

Every table of a scenario, the ``[experiments]`` tables, the law options and the dotted keys of
sweeps and edits are checked with these few functions, so a misspelt key gets the same message
(naming the key, a did-you-mean and what is valid) wherever it is written.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from .exceptions import ScenarioError
from .validation import describe, printable

__all__ = [
    "check_keys",
    "closest",
    "dotted_parts",
    "lookup",
    "suggestion",
    "unknown_key_error",
]


def closest(name: Any, choices: Iterable[str], *, cutoff: float = 0.6) -> str | None:
    """The choice ``name`` most likely meant: a case-insensitive match, else difflib's closest
    above ``cutoff``; None for a name that is not a string or resembles nothing."""
    if not isinstance(name, str):
        return None
    options = list(choices)
    same = [choice for choice in options if choice.lower() == name.lower()]
    if same:
        return same[0]
    close = difflib.get_close_matches(name, options, n=1, cutoff=cutoff)
    return close[0] if close else None


def suggestion(name: Any, choices: Iterable[str], *, style: str = "; ") -> str:
    """``"; did you mean 'x'?"`` (or ``" (did you mean 'x'?)"`` with ``style="()"``), or ``""``."""
    match = closest(name, choices)
    if match is None:
        return ""
    if style == "()":
        return f" (did you mean '{match}'?)"
    return f"{style}did you mean '{match}'?"


def _path(table: str, key: str) -> str:
    return f"{table}.{key}" if table else key


def unknown_key_error(table: str, key: Any, valid: Sequence[str]) -> ScenarioError:
    """The error for ``key`` in ``[table]`` (``""``: the top level) that is none of ``valid``."""
    where = f"[{table}]" if table else "the top level"
    if not isinstance(key, str):  # only from Python documents: TOML keys are strings
        return ScenarioError(
            f"{table or 'scenario'}: keys must be strings, got the key {describe(key)} in "
            f"{where} (valid keys: {', '.join(valid)})"
        )
    return ScenarioError(
        f"{_path(table, printable(key, limit=80))}: unknown key in {where}"
        f"{suggestion(key, valid)} (valid keys: {', '.join(valid)})"
    )


def check_keys(table: str, value: Mapping[Any, Any], valid: Sequence[str]) -> None:
    """Raise :func:`unknown_key_error` for the first key of ``value`` not in ``valid``."""
    for key in value:
        if key not in valid:
            raise unknown_key_error(table, key, tuple(valid))


def dotted_parts(dotted: Any, *, example: str = "adaptation.gamma") -> list[str]:
    """``"a.b.c"`` as ``["a", "b", "c"]``; ScenarioError for anything else."""
    if not isinstance(dotted, str):
        raise ScenarioError(f"{describe(dotted)}: not a dotted scenario key such as {example}")
    parts = dotted.split(".")
    if not all(parts):
        raise ScenarioError(
            f"{printable(dotted, limit=80)}: not a dotted scenario key such as {example}"
        )
    return parts


def lookup(document: Mapping[str, Any], dotted: str) -> Any:
    """The value at ``dotted`` in a scenario document, or None where a part is missing."""
    node: Any = document
    for part in dotted.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return None
        node = node[part]
    return node
