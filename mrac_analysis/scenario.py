"""Scenario files (TOML) to validated :class:`~mrac_analysis.design.Design` objects, and back.

Nothing in a scenario is ever executed: expressions go through the whitelist parser of
:mod:`mrac_analysis.expressions`, numbers through the validators of
:mod:`mrac_analysis.validation`. Every error is a :class:`~mrac_analysis.exceptions.ScenarioError`
naming the file (when there is one) and the key at fault.

This is the public loader: :mod:`mrac_analysis.scenario_build` validates every table but the
report's ``[experiments]``, which is checked here against the registered studies
(:mod:`mrac_analysis.experiments`) at load time, so that a typo in it is an error for every
command, not only when a report runs.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from . import scenario_build as _build
from .design import Design
from .scenario_build import (
    BUILTIN_SCENARIOS,
    DEFAULT_SCENARIO,
    MAX_EXPANDED_TERMS,
    MAX_NAME_LENGTH,
    MAX_PATH_LABEL,
    MAX_SCENARIO_BYTES,
    MAX_SEED,
    MAX_TITLE_LENGTH,
    WHOLE_STEP_TOLERANCE,
    command_expression,
    make_design,
    scenario_text,
)
from .schema import TABLES

_TABLES = TABLES  # the name tests and older code know; the schema owns the table

__all__ = [
    "BUILTIN_SCENARIOS",
    "DEFAULT_SCENARIO",
    "MAX_EXPANDED_TERMS",
    "MAX_NAME_LENGTH",
    "MAX_PATH_LABEL",
    "MAX_SCENARIO_BYTES",
    "MAX_SEED",
    "MAX_TITLE_LENGTH",
    "WHOLE_STEP_TOLERANCE",
    "command_expression",
    "design_from_document",
    "design_with",
    "load_scenario",
    "make_design",
    "scenario_text",
]


def check_experiments(document: Mapping[str, Any], design: Design) -> None:
    """Validate the ``[experiments]`` table of ``document`` (if it has one) for ``design``.

    Imported late and only for a scenario that has the table: the studies import scipy.
    """
    if "experiments" not in document:
        return
    from .experiments.config import parse_experiments

    parse_experiments(
        document["experiments"],
        n_parameters=design.plant.n_parameters,
        simulation=design.simulation,
    )


def design_from_document(document: Mapping[str, Any], *, origin: str | None = None) -> Design:
    """Validate a scenario document (the parsed TOML) and build the :class:`Design`.

    Parameters
    ----------
    document : mapping
        The scenario as nested dictionaries (the TOML schema of the README).
    origin : str, optional
        File name prefixed to every error message.
    """
    return _build.design_from_document(document, origin=origin, check=check_experiments)


def load_scenario(source: str | Path | Mapping[str, Any] | None = None) -> Design:
    """Load and validate a scenario.

    Parameters
    ----------
    source : str, path, mapping or None
        ``None`` for the built-in lesson scenario; the name of a built-in scenario
        (:data:`BUILTIN_SCENARIOS`); a path to a TOML file; TOML text; or an already parsed
        document.

    Returns
    -------
    Design

    Raises
    ------
    ScenarioError
        Naming the file and key at fault.
    """
    return _build.load_scenario(source, check=check_experiments)


def design_with(design: Design, changes: Mapping[str, Any]) -> Design:
    """A copy of ``design`` with scenario keys replaced, validated like a file.

    Parameters
    ----------
    design : Design
    changes : mapping
        Dotted scenario keys to new values, e.g. ``{"adaptation.gamma": [2, 2],
        "plant.parameters.theta1": 1.0, "command.r": "0"}``.

    Raises
    ------
    ScenarioError
        For a key that names no table or parameter (with a did-you-mean), or an invalid value.
    """
    return _build.design_with(design, changes, check=check_experiments)
