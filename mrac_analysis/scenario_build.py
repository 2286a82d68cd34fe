"""Scenario files (TOML) to validated :class:`~mrac_analysis.design.Design` objects, and back.

Nothing in a scenario is ever executed: expressions go through the whitelist parser of
:mod:`mrac_analysis.expressions`, numbers through the validators of
:mod:`mrac_analysis.validation`. Every error is a :class:`~mrac_analysis.exceptions.ScenarioError`
naming the file (when there is one) and the key at fault.

This module assembles a design from its tables and edits designs (:func:`make_design`,
:func:`design_with`); where the text comes from is :mod:`mrac_analysis.scenario_source`, each
table's validation :mod:`mrac_analysis.scenario_tables`, and the keys of the format
:mod:`mrac_analysis.schema`.

It sits below the studies: :mod:`mrac_analysis.scenario`, the public loader, passes the check of
the ``[experiments]`` table (which the registered studies define) as ``check``, and the studies
build their derived designs here, from documents whose ``[experiments]`` table was checked when
the user's scenario loaded. So the studies can use the loader and the loader the studies, without
an import cycle.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import sympy

from .command_jumps import check_command_jumps
from .command_table import inline_table_file
from .design import TIME, Design
from .estimate_bounds import design_box
from .exceptions import ScenarioError
from .laws import LAWS, law_from_options
from .matched_inputs import with_ideal_input_gains
from .reference import IdealGains, ReferenceModel, ideal_gains
from .scenario_direct import DIRECT_KEYS, direct_adaptation
from .scenario_source import (
    BUILTIN_SCENARIOS,
    DEFAULT_SCENARIO,
    MAX_PATH_LABEL,
    MAX_SCENARIO_BYTES,
    _is_file_argument,
    parse_toml,
    scenario_text,
)
from .scenario_tables import (
    MAX_EXPANDED_TERMS,
    MAX_SEED,
    WHOLE_STEP_TOLERANCE,
    actuator_from_table,
    check_table,
    command_expression,
    command_from_table,
    normalised_document,
    plant_from_table,
    required,
    simulation_settings,
    table_of,
    uncertainty_from_table,
)
from .schema import TABLES, check_keys, set_key, table_keys
from .structure_direct import with_ideal_gains
from .structure_inputs import matching_gains
from .validation import as_positive_definite, as_text, as_vector, describe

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
    "DocumentCheck",
    "command_expression",
    "design_from_document",
    "design_with",
    "load_scenario",
    "make_design",
    "scenario_text",
]

DocumentCheck = Callable[[Mapping[str, Any], Design], None]
"""A further check of a scenario document, given the design built from it."""

MAX_NAME_LENGTH = 128
"""Longest scenario ``name`` (a label for reports and tables), in characters."""

MAX_TITLE_LENGTH = 300
"""Longest scenario ``title`` (one line on the report's title page), in characters."""


def design_from_document(
    document: Mapping[str, Any], *, origin: str | None = None, check: DocumentCheck | None = None
) -> Design:
    """Validate a scenario document (the parsed TOML) and build the :class:`Design`.

    Parameters
    ----------
    document : mapping
        The scenario as nested dictionaries (the TOML schema of the README).
    origin : str, optional
        File name prefixed to every error message.
    check : callable, optional
        ``check(document, design)`` raises ScenarioError for what the tables here do not cover
        (the public loader checks the ``[experiments]`` table with it); its errors are prefixed
        with ``origin`` like the others.
    """
    try:
        design = _build(document)
        if check is not None:
            check(document, design)
        return design
    except ScenarioError as exc:
        if origin is None:
            raise
        raise type(exc)(f"{origin}: {exc}") from None
    except RecursionError:
        where = f"{origin}: " if origin else ""
        raise ScenarioError(f"{where}the scenario is nested too deeply to validate") from None


def _build(document: Mapping[str, Any]) -> Design:
    if not isinstance(document, Mapping):
        raise ScenarioError(f"scenario: expected a table of tables, got {describe(document)}")
    doc = dict(document)
    check_table("", doc)
    name = as_text(doc.get("name", "scenario"), key="name", max_length=MAX_NAME_LENGTH)
    title = as_text(
        doc.get("title", ""), key="title", max_length=MAX_TITLE_LENGTH, allow_empty=True
    )

    plant, all_symbols, x0 = plant_from_table(doc)
    states = list(plant.states)
    n = plant.n_states
    p = plant.n_parameters

    command_t = table_of(doc, "command", required=True)
    check_table("command", command_t)
    r_expr, command_table = command_from_table(
        command_t, symbols=all_symbols, n_inputs=plant.n_inputs
    )

    ref_t = table_of(doc, "reference_model", required=True)
    check_table("reference_model", ref_t)
    reference = ReferenceModel.create(
        required("reference_model", ref_t, "A"),
        required("reference_model", ref_t, "B"),
        r_expr,
        initial_state=ref_t.get("initial_state"),
        n_states=n,
        table=command_table,
        n_inputs=plant.n_inputs,
    )
    if plant.n_inputs > 1:
        Kx, Kr = matching_gains(plant.A, plant.input_column, reference.Am, reference.bm)
        plant = with_ideal_input_gains(plant, Kx, Kr)
        gains = IdealGains(kx=Kx, kr=Kr)
    elif plant.is_direct:
        # The ideal adaptive gains solve A + B Lambda kx*^T = Am, B Lambda kr* = bm with the
        # true A and Lambda; they are the targets of the kx, kr blocks of the estimate.
        gains = ideal_gains(plant.A, plant.input_column, reference)
        plant = with_ideal_gains(plant, gains.kx, float(np.asarray(gains.kr)))
    else:
        gains = ideal_gains(plant.A, plant.b, reference)

    adapt_t = table_of(doc, "adaptation", required=True)
    law_name = as_text(adapt_t.get("law", "gradient"), key="adaptation.law", max_length=64)
    check_keys("adaptation", adapt_t, table_keys("adaptation", LAWS))
    law_keys = {k: v for k, v in adapt_t.items() if k not in TABLES["adaptation"]}
    notes: list[str] = []
    if plant.is_direct:
        gamma, theta0 = direct_adaptation(adapt_t, plant, notes)
    else:
        for key in DIRECT_KEYS:
            if key in adapt_t:
                raise ScenarioError(
                    f"adaptation.{key}: only for a plant whose input gain is unknown (direct "
                    f"MRAC); this plant's input gain b = {plant.b.tolist()} is known, so kx and "
                    "kr are fixed at their ideal values (declare the gain as a parameter with a "
                    "known sign to adapt them)"
                )
        gamma, note = as_positive_definite(
            required("adaptation", adapt_t, "gamma"), key="adaptation.gamma", size=p
        )
        if note:
            notes.append(note)
        theta0 = as_vector(
            adapt_t.get("initial_estimate", [0.0] * p), key="adaptation.initial_estimate", length=p
        )
    law_class = LAWS.get(law_name)
    if law_class is not None:
        # A law may take defaults from the declared parameter bounds (projection: their box).
        law_keys = {
            **law_class.bound_defaults(law_keys, lambda: design_box(plant, reference, theta0)),
            **law_keys,
        }
    law = law_from_options(law_name, law_keys).for_plant(plant, reference)
    Q, note = as_positive_definite(
        adapt_t.get("Q", np.eye(n).tolist()), key="adaptation.Q", size=n, allow_diagonal=False
    )
    if note:
        notes.append(note)
    if law.direct_only and not plant.is_direct:
        raise ScenarioError(
            f"adaptation.law: law '{law.name}' adapts the state and command gains of the direct "
            f"form; this plant's input gain b = {plant.b.tolist()} is known (declare the gain as "
            "a parameter with a known sign to use it)"
        )
    # With several inputs the law acts on each channel's estimate [Theta_j; kx_j; kr_j] alike,
    # so its options have one channel's length.
    width = p // plant.n_inputs
    law.pack(width)  # validates option lengths, naming the option (e.g. adaptation.lower)
    check_initial = getattr(law, "check_initial", None)
    if check_initial is not None:
        for j in range(plant.n_inputs):
            check_initial(theta0[j * width : (j + 1) * width])

    uncertainty = uncertainty_from_table(
        table_of(doc, "uncertainty", required=False), states=states, n=n, symbols=all_symbols
    )
    simulation = simulation_settings(
        table_of(doc, "simulation", required=True), n=n, p=p, noise=uncertainty.noise is not None
    )
    if law.filters and simulation.method != "rk4":
        raise ScenarioError(
            f"simulation.method: law '{law.name}' integrates its filters with the plant, so it "
            f"runs with method = 'rk4' only, got {simulation.method!r}"
        )
    check_command_jumps(reference, simulation.dt, simulation.t_final, TIME)
    actuator = actuator_from_table(table_of(doc, "actuator", required=False))
    normalised = normalised_document(
        doc,
        name=name,
        title=title,
        n=n,
        p=plant.n_theta,
        direct=plant.is_direct,
        m=plant.n_inputs,
    )
    return Design(
        name=name,
        title=title,
        plant=plant,
        reference=reference,
        gains=gains,
        law=law,
        gamma=gamma,
        Q=Q,
        initial_state=x0,
        initial_estimate=theta0,
        simulation=simulation,
        uncertainty=uncertainty,
        actuator=actuator,
        document=normalised,
        notes=tuple(notes),
    )


def load_scenario(
    source: str | Path | Mapping[str, Any] | None = None, *, check: DocumentCheck | None = None
) -> Design:
    """:func:`mrac_analysis.scenario.load_scenario` with ``check`` as for
    :func:`design_from_document` (the public function passes the ``[experiments]`` check)."""
    if isinstance(source, Mapping):
        return design_from_document(source, check=check)
    text, origin = scenario_text(source)
    document: Mapping[str, Any] = parse_toml(text, origin)
    directory = None
    if isinstance(source, Path) or (isinstance(source, str) and _is_file_argument(source)):
        directory = Path(source).parent
    try:  # [command] table = "file.csv" is read beside a scenario file, and only there
        document = inline_table_file(document, directory)
    except ScenarioError as exc:
        raise type(exc)(f"{origin}: {exc}") from None
    return design_from_document(document, origin=origin, check=check)


def _expr_text(value: Any) -> Any:
    if isinstance(value, sympy.Basic):
        return sympy.sstr(value, full_prec=True).replace("Abs(", "abs(")
    return value


def _plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    return value


def make_design(
    *,
    states: Sequence[str],
    equations: Sequence[str | sympy.Expr],
    parameters: Mapping[str, float],
    reference_model: Any,
    command: str | sympy.Expr | float,
    gamma: Any,
    dt: float,
    t_final: float,
    input: str = "u",
    initial_state: Any = None,
    reference_initial_state: Any = None,
    Q: Any = None,
    initial_estimate: Any = None,
    law: str = "gradient",
    law_options: Mapping[str, Any] | None = None,
    method: str = "rk4",
    sample_period: float | None = None,
    record_every: int = 1,
    name: str = "python-design",
    title: str = "",
) -> Design:
    """Build a :class:`Design` in Python through the same validation as scenario files.

    Equations and the command may be strings or sympy expressions; ``reference_model`` is a
    ``control.StateSpace`` or a pair ``(Am, bm)`` of arrays.
    """
    if hasattr(reference_model, "A") and hasattr(reference_model, "B"):
        Am = np.asarray(reference_model.A, dtype=float)
        bm = np.asarray(reference_model.B, dtype=float).reshape(-1)
    else:
        Am, bm = (np.asarray(m, dtype=float) for m in reference_model)
    document: dict[str, Any] = {
        "name": name,
        "title": title,
        "plant": {
            "states": list(states),
            "input": input,
            "parameters": {k: float(v) for k, v in parameters.items()},
            "equations": [_expr_text(e) for e in equations],
        },
        "reference_model": {"A": Am.tolist(), "B": bm.reshape(-1).tolist()},
        "command": {"r": _expr_text(command)},
        "adaptation": {"law": law, "gamma": _plain(gamma), **dict(law_options or {})},
        "simulation": {
            "dt": dt,
            "t_final": t_final,
            "method": method,
            "record_every": record_every,
        },
    }
    if initial_state is not None:
        document["plant"]["initial_state"] = _plain(initial_state)
    if reference_initial_state is not None:
        document["reference_model"]["initial_state"] = _plain(reference_initial_state)
    if Q is not None:
        document["adaptation"]["Q"] = _plain(Q)
    if initial_estimate is not None:
        document["adaptation"]["initial_estimate"] = _plain(initial_estimate)
    if sample_period is not None:
        document["simulation"]["sample_period"] = sample_period
    return design_from_document(document)


def design_with(
    design: Design, changes: Mapping[str, Any], *, check: DocumentCheck | None = None
) -> Design:
    """:func:`mrac_analysis.scenario.design_with` with ``check`` as for
    :func:`design_from_document`: the studies edit designs here, below the loader."""
    document = copy.deepcopy(design.document)
    for dotted, value in changes.items():
        set_key(document, dotted, _plain(_expr_text(value)), LAWS)
    return design_from_document(document, check=check)
