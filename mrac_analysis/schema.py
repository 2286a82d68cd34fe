"""The file format's shared rules, at the bottom of the package (it imports only validation and
the limits' key names).

The keys of every scenario table (:data:`TABLES`), the law options (:func:`law_options`), the
``[experiments]`` tables and the dotted keys of sweeps and edits (:func:`set_key`,
:func:`check_key`, :func:`expand_indexed`) are checked with these few functions, so a misspelt key
gets the same message (naming the key, a did-you-mean and what is valid) wherever it is written.
The law registry is passed in (``law_options(LAWS)``): the laws use this module, not the reverse.
"""

from __future__ import annotations

import copy
import difflib
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from .exceptions import ScenarioError
from .limits import KEYS as LIMIT_KEYS
from .validation import describe, printable

__all__ = [
    "LAW_TABLE",
    "TABLES",
    "check_key",
    "check_keys",
    "closest",
    "dotted_parts",
    "expand_indexed",
    "indexed_key",
    "law_options",
    "lookup",
    "set_key",
    "suggestion",
    "table_keys",
    "unknown_key_error",
]

TABLES: dict[str, tuple[str, ...]] = {
    "": (
        "name",
        "title",
        "plant",
        "reference_model",
        "command",
        "adaptation",
        "simulation",
        "uncertainty",
        "actuator",
        "experiments",
    ),
    "plant": ("states", "input", "inputs", "parameters", "equations", "initial_state"),
    "reference_model": ("A", "B", "initial_state"),
    "command": ("r", "table", "t", "interpolation"),
    "adaptation": (
        "law",
        "gamma",
        "Q",
        "initial_estimate",
        "gamma_x",
        "gamma_r",
        "initial_kx",
        "initial_kr",
    ),
    "simulation": (
        "dt",
        "t_final",
        "method",
        "sample_period",
        "reference_model",
        "record_every",
        *LIMIT_KEYS,
    ),
    "uncertainty": ("matched", "unmatched", "noise"),
    "actuator": ("limit", "mode", "delay", "bandwidth", "gain"),
}
"""The keys of each scenario table (``""``: the top level). ``[adaptation]`` also takes the law
options (:func:`table_keys`); the ``[experiments]`` tables are the experiments' own schema."""

LAW_TABLE = "adaptation"
"""The table whose extra keys are the options of the adaptive laws."""

NOISE_KEYS: tuple[str, ...] = ("std", "seed")
"""The keys of ``[uncertainty.noise]``."""


def law_options(laws: Mapping[str, Any]) -> tuple[str, ...]:
    """Every option name of the registered ``laws`` (pass ``LAWS``), sorted, each once."""
    return tuple(sorted({option for cls in laws.values() for option in cls.options}))


def table_keys(table: str, laws: Mapping[str, Any]) -> tuple[str, ...]:
    """The valid keys of ``[table]``: :data:`TABLES`, plus the law options for ``[adaptation]``."""
    if table == LAW_TABLE:
        return TABLES[table] + law_options(laws)
    return TABLES[table]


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


def _walk(
    document: dict[str, Any], parts: Sequence[str], dotted: str, *, create: bool
) -> dict[str, Any]:
    """The table that holds the last of ``parts``, checking every table on the way.

    A missing top-level table of the schema is created in ``document`` when ``create`` (else
    walked as empty); any other missing table is an unknown key, as is a value where a table
    should be.
    """
    node: dict[str, Any] = document
    for depth, part in enumerate(parts[:-1]):
        table = ".".join(parts[:depth])
        valid = TABLES.get(table, tuple(node))
        if part not in node:
            if part not in valid or depth > 0:
                raise unknown_key_error(table, part, valid)
            child: Any = {}
            if create:
                node[part] = child
        else:
            child = node[part]
        if not isinstance(child, dict):
            raise ScenarioError(
                f"{printable('.'.join(parts[: depth + 1]), limit=80)}: is a value, not a "
                f"table; cannot set {printable(dotted, limit=80)}"
            )
        node = child
    return node


def _check_leaf(node: Mapping[str, Any], table: str, leaf: str, laws: Mapping[str, Any]) -> None:
    if table == "plant.parameters" and leaf not in node:
        raise unknown_key_error(table, leaf, tuple(node))
    if table in TABLES:
        valid = table_keys(table, laws)
        if leaf not in valid:
            raise unknown_key_error(table, leaf, valid)


def check_key(document: Mapping[str, Any], dotted: Any, laws: Mapping[str, Any]) -> tuple[str, str]:
    """Check a dotted key of an edit against ``document`` and the schema, changing nothing.

    Returns ``(table, leaf)``, e.g. ``("plant.parameters", "theta1")``; raises the same
    ScenarioError as :func:`set_key` (naming the key, with a did-you-mean) for a key an edit
    could not set.
    """
    parts = dotted_parts(dotted)
    node = _walk(dict(document), parts, dotted, create=False)
    table = ".".join(parts[:-1])
    _check_leaf(node, table, parts[-1], laws)
    return table, parts[-1]


def set_key(document: dict[str, Any], dotted: Any, value: Any, laws: Mapping[str, Any]) -> None:
    """Set the dotted key ``dotted`` of ``document`` (in place) to ``value``.

    A missing top-level table (``actuator.limit`` in a scenario without ``[actuator]``) is
    created; keys are checked as by :func:`check_key`. The values are checked when the document
    is built into a design.
    """
    parts = dotted_parts(dotted)
    node = _walk(document, parts, dotted, create=True)
    table = ".".join(parts[:-1])
    _check_leaf(node, table, parts[-1], laws)
    current = node.get(parts[-1])
    if (
        table == "plant.parameters"
        and isinstance(current, Mapping)
        and not isinstance(value, Mapping)
    ):
        # A parameter declared with bounds keeps them: the edit sets its true value.
        node[parts[-1]] = {**current, "value": value}
        return
    node[parts[-1]] = value


def indexed_key(key: str) -> tuple[str, int | None]:
    """``"plant.initial_state[0]"`` as ``("plant.initial_state", 0)``; ``(key, None)`` otherwise."""
    if key.endswith("]"):
        head, _, index = key[:-1].partition("[")
        return head, int(index)
    return key, None


def expand_indexed(document: Mapping[str, Any], values: Mapping[str, Any]) -> dict[str, Any]:
    """Turn ``KEY[i]`` entries into whole-list values of ``KEY`` (other entries pass through).

    The list is the one already in ``values`` (several entries of one list) or in ``document``.
    """
    changes: dict[str, Any] = {}
    for key, value in values.items():
        base, index = indexed_key(key)
        if index is None:
            changes[base] = value
            continue
        current = changes.get(base, lookup(document, base))
        if not isinstance(current, list):
            raise ScenarioError(f"{key}: {base} is not a list in the scenario; cannot index it")
        if index >= len(current):
            raise ScenarioError(f"{key}: {base} has {len(current)} entries")
        updated = copy.deepcopy(current)
        updated[index] = value
        changes[base] = updated
    return changes
