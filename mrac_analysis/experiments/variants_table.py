"""The ``[experiments.variants]`` table: the variant comparison's laws and their options.

Validated when a scenario loads (through the variants study's schema) and read again by
:func:`mrac_analysis.experiments.variants.variants_table`.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from ..exceptions import ScenarioError
from ..laws import LAWS, AdaptiveLaw
from ..schema import suggestion
from ..validation import describe, printable, quote

__all__ = ["TABLE_KEY", "VariantsTable", "build_law", "parse_variants_table", "unknown_law"]

TABLE_KEY = "experiments.variants"
"""Where the table sits in a scenario (the prefix of its error messages)."""

# The report's own key in [experiments.variants]: the scenario its variants page runs on.
REPORT_KEY = "scenario"


@dataclass(frozen=True)
class VariantsTable:
    """The validated ``[experiments.variants]`` table of a scenario.

    Attributes
    ----------
    laws : tuple of str or None
        The scenario's default comparison (``laws = [...]``), None when not given.
    options : mapping
        Per-law ``[adaptation]`` options by law name.
    """

    laws: tuple[str, ...] | None = None
    options: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)


def unknown_law(name: Any, key: str) -> ScenarioError:
    hint = suggestion(name, LAWS, style="()")
    return ScenarioError(
        f"{key}: unknown adaptive law {quote(name)}{hint}; valid: {', '.join(LAWS)}"
    )


def build_law(name: str, options: Mapping[str, Any], *, key: str) -> AdaptiveLaw:
    """``LAWS[name]`` from ``options``; errors are re-keyed from ``adaptation.`` to ``key.``.

    The laws name their options as ``[adaptation]`` keys; here the options come from somewhere else
    (the variants table, a ``(name, options)`` pair), so the message names where they came from.
    """
    if name not in LAWS:
        raise unknown_law(name, key)
    if not isinstance(options, Mapping):
        raise ScenarioError(
            f"{key}: the options of law '{name}' must be a table such as "
            f"{{ sigma = 0.1 }}, got {describe(options)}"
        )
    try:
        return LAWS[name].from_options(options, key=key)
    except ScenarioError as exc:
        raise ScenarioError(str(exc).replace("adaptation.", f"{key}.")) from None


def parse_variants_table(raw: Any) -> VariantsTable:
    """Validate a scenario's ``[experiments.variants]`` table (``None``: empty).

    The schema is that of :mod:`mrac_analysis.experiments.variants`: ``laws``, one table of
    ``[adaptation]`` options per registered law, and the report's ``scenario`` (checked by
    :func:`parse_experiments`).

    Raises
    ------
    ScenarioError
        Naming the key at fault: an unknown law (with a did-you-mean), a ``laws`` entry that is
        not the name of a registered law, or an invalid option
        (``experiments.variants.sigma.sigma``).
    """
    if raw is None:
        return VariantsTable()
    if not isinstance(raw, Mapping):
        raise ScenarioError(f"{TABLE_KEY}: expected a table, got {describe(raw)}")
    laws: tuple[str, ...] | None = None
    options: dict[str, Mapping[str, Any]] = {}
    for key, value in raw.items():
        if key == REPORT_KEY:
            continue
        if key == "laws":
            if not isinstance(value, list) or not value:
                raise ScenarioError(
                    f"{TABLE_KEY}.laws: expected a non-empty list of law names, "
                    f"got {describe(value)}"
                )
            for i, name in enumerate(value):
                if not isinstance(name, str) or name not in LAWS:
                    raise unknown_law(name, f"{TABLE_KEY}.laws[{i}]")
            if len(set(value)) != len(value):
                raise ScenarioError(f"{TABLE_KEY}.laws: lists a law twice: {value}")
            laws = tuple(value)
        elif key in LAWS:
            law_key = f"{TABLE_KEY}.{key}"
            build_law(key, value, key=law_key)
            options[key] = MappingProxyType(copy.deepcopy(dict(value)))
        else:
            hint = suggestion(str(key), [*LAWS, "laws"])
            raise ScenarioError(
                f"{TABLE_KEY}.{printable(str(key), limit=80)}: neither 'laws' nor a registered "
                f"adaptive law{hint} (valid keys: laws, {', '.join(LAWS)}, {REPORT_KEY})"
            )
    return VariantsTable(laws=laws, options=MappingProxyType(options))
