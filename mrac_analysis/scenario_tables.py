"""The tables of a scenario, each validated into its part of a :class:`~.design.Design`.

One function per table (``[plant]``, ``[simulation]``, ``[uncertainty]``, ``[actuator]``, the
command), with the limits that keep a hostile scenario from running for hours; the assembly of the
whole design is :func:`mrac_analysis.scenario.design_from_document`.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import sympy

from ._typing import Float1D
from .design import TIME, Actuator, Noise, SimulationSettings, Uncertainty
from .exceptions import ScenarioError
from .expressions import check_identifier, parse_expression
from .limits import check_model_size, check_run, check_steps, limits_from_table
from .scenario_command import command_expression, command_from_table
from .scenario_parameters import parameter_entry
from .schema import NOISE_KEYS, TABLES, check_keys
from .structure import MatchedPlant, analyse_structure
from .validation import (
    as_number,
    as_vector,
    describe,
    expression_text,
    printable,
    quote,
    required,
    string,
)

__all__ = [
    "MAX_EXPANDED_TERMS",
    "MAX_SEED",
    "WHOLE_STEP_TOLERANCE",
    "actuator_from_table",
    "check_table",
    "command_expression",
    "command_from_table",
    "expression_text",
    "normalised_document",
    "plant_from_table",
    "required",
    "simulation_settings",
    "string",
    "table_of",
    "uncertainty_from_table",
    "whole_steps",
]

WHOLE_STEP_TOLERANCE = 1e-12
"""Relative distance of ``t_final / dt`` (and ``sample_period / dt``) from a whole number that is
taken as rounding of the division; anything larger is refused (see ``_whole_steps``)."""
MAX_EXPANDED_TERMS = 256
"""Most terms a plant equation may multiply out to: the structure analysis expands and simplifies
every equation, and ``(x1 + x2 + 1)**64`` (2145 terms) would keep it busy for many minutes."""
MAX_INPUTS = 16
"""Most inputs a scenario may declare (the work of the structure analysis grows with them)."""
MAX_SEED = 2**64 - 1
"""Largest random seed (``uncertainty.noise.seed``, ``sweep --seed``): 64 bits, as many as the
generator's state is seeded from in practice, and always printable in the scenario's JSON."""

_MAX_INT64 = 2**63 - 1  # record_every reaches the compiled kernel as an int64


def table_of(doc: Mapping[str, Any], name: str, *, required: bool) -> dict[str, Any]:
    value = doc.get(name)
    if value is None:
        if required:
            raise ScenarioError(
                f"[{name}]: missing table; a scenario needs "
                "[plant], [reference_model], [command], [adaptation], [simulation]"
            )
        return {}
    if not isinstance(value, dict):
        raise ScenarioError(f"{name}: expected a table, got {describe(value)}")
    return value


def check_table(table: str, value: Mapping[str, Any]) -> None:
    check_keys(table, value, TABLES[table])


def string_list(value: Any, *, key: str) -> list[str]:
    if not isinstance(value, list) or not value:
        raise ScenarioError(f"{key}: expected a non-empty list of strings, got {describe(value)}")
    return [string(v, key=f"{key}[{i}]") for i, v in enumerate(value)]


def _expanded_terms(expr: sympy.Basic) -> tuple[int, int]:
    """Upper bounds on the terms of ``sympy.expand(expr)`` and of the largest expansion inside it.

    A sum adds its terms, a product multiplies them, an integer power ``s**m`` of a sum of ``k``
    terms has at most ``C(k + m - 1, m)``; counts are capped just above
    :data:`MAX_EXPANDED_TERMS`.
    """
    cap = MAX_EXPANDED_TERMS + 1
    if not expr.args:
        return 1, 1
    parts = [_expanded_terms(arg) for arg in expr.args]
    terms = 1
    if expr.is_Add:
        terms = min(sum(t for t, _ in parts), cap)
    elif expr.is_Mul:
        for t, _ in parts:
            terms = min(terms * t, cap)
    elif expr.is_Pow and expr.exp.is_Integer:
        k, m = parts[0][0], abs(int(expr.exp))
        terms = min(math.comb(k + m - 1, m), cap)
    return terms, max(terms, *(w for _, w in parts))


def check_expansion(expr: sympy.Expr, text: str, *, key: str) -> None:
    if _expanded_terms(expr)[1] > MAX_EXPANDED_TERMS:
        quoted = repr(text if len(text) <= 60 else text[:57] + "...")
        raise ScenarioError(
            f"{key}: {quoted} multiplies out to more than {MAX_EXPANDED_TERMS} terms, the limit "
            "of the structure analysis, which expands every equation ((x1 + x2 + 1)**64 alone "
            "has 2145 terms); write it with fewer terms, for instance lower powers"
        )


def plant_from_table(
    doc: Mapping[str, Any],
) -> tuple[MatchedPlant, dict[str, sympy.Symbol], Float1D]:
    """The ``[plant]`` table analysed: the plant, every name a scenario expression may use (the
    plant's and time ``t``) and the initial state.

    The model size is checked against the ``[simulation]`` limits before any equation is parsed.
    """
    plant_t = table_of(doc, "plant", required=True)
    check_table("plant", plant_t)
    state_names = [
        check_identifier(s, key=f"plant.states[{i}]")
        for i, s in enumerate(string_list(required("plant", plant_t, "states"), key="plant.states"))
    ]
    input_names = _input_names(plant_t)
    params_raw = required("plant", plant_t, "parameters")
    if not isinstance(params_raw, dict) or not params_raw:
        raise ScenarioError(
            "plant.parameters: expected a non-empty table of name = true value, "
            f"got {describe(params_raw)}"
        )
    param_values: dict[str, float] = {}
    param_bounds: dict[str, tuple[float, float]] = {}
    for k, v in params_raw.items():
        name = check_identifier(k, key=f"plant.parameters.{printable(str(k), limit=80)}")
        param_values[name], param_bounds[name] = parameter_entry(v, key=f"plant.parameters.{k}")
    declared = [
        *((name, f"plant.states[{i}]") for i, name in enumerate(state_names)),
        *(
            (name, "plant.input" if "inputs" not in plant_t else f"plant.inputs[{i}]")
            for i, name in enumerate(input_names)
        ),
        *((name, f"plant.parameters.{name}") for name in param_values),
    ]
    seen: dict[str, str] = {}
    for label, where in declared:
        if label == "t":
            raise ScenarioError(
                f"{where}: the name 't' is reserved for time; rename the state, input or parameter"
            )
        if label in seen:
            raise ScenarioError(
                f"{where}: the name '{label}' is declared twice (also as {seen[label]}); states, "
                "input and parameters must have distinct names"
            )
        seen[label] = where
    simulation_t = doc.get("simulation")
    check_model_size(
        len(state_names),
        len(param_values),
        limits_from_table(simulation_t if isinstance(simulation_t, Mapping) else {}),
    )
    states = [sympy.Symbol(s, real=True) for s in state_names]
    inputs = [sympy.Symbol(name, real=True) for name in input_names]
    thetas = {sympy.Symbol(k, real=True): v for k, v in param_values.items()}
    plant_symbols = {s.name: s for s in (*states, *inputs, *thetas)}
    all_symbols = {**plant_symbols, "t": TIME}
    equations_text = string_list(required("plant", plant_t, "equations"), key="plant.equations")
    n = len(states)
    if len(equations_text) != n:
        raise ScenarioError(
            f"plant.equations: {len(equations_text)} equations for {n} states "
            f"{state_names}; give one right-hand side per state"
        )
    equations = []
    for i, text in enumerate(equations_text):
        key = f"plant.equations[{i}]"
        expr = parse_expression(
            text,
            key=key,
            symbols=all_symbols,
            allowed=(*plant_symbols, "t"),
        )
        check_expansion(expr, text, key=key)
        equations.append(expr)
    x0 = as_vector(plant_t.get("initial_state", [0.0] * n), key="plant.initial_state", length=n)
    bounds = {sympy.Symbol(k, real=True): v for k, v in param_bounds.items()}
    u = inputs[0] if len(inputs) == 1 else inputs
    plant = analyse_structure(states, u, thetas, equations, bounds=bounds, time=TIME)
    return plant, all_symbols, x0


def _input_names(plant_t: Mapping[str, Any]) -> list[str]:
    """The inputs' names, from ``input = "u"`` or ``inputs = ["u1", "u2"]``."""
    if "inputs" in plant_t and "input" in plant_t:
        raise ScenarioError(
            "plant.inputs: give either 'input' (one name) or 'inputs' (a list), not both"
        )
    if "inputs" not in plant_t:
        return [
            check_identifier(
                string(plant_t.get("input", "u"), key="plant.input"), key="plant.input"
            )
        ]
    names = string_list(plant_t["inputs"], key="plant.inputs")
    if not names or len(names) > MAX_INPUTS:
        raise ScenarioError(f"plant.inputs: give 1 to {MAX_INPUTS} input names, got {len(names)}")
    return [check_identifier(name, key=f"plant.inputs[{i}]") for i, name in enumerate(names)]


def whole_steps(value: float, dt: float, *, key: str, steps_word: str) -> int:
    """``value / dt`` as a whole number, refusing anything but rounding of the division.

    ``value / dt`` of two decimal literals is off a whole number by a few ulps (``20 / 1e-3`` is
    ``20000.000000000004``); :data:`WHOLE_STEP_TOLERANCE` is far above that and far below any
    intended fraction, so a horizon or a period is never silently changed by rounding.
    """
    ratio = value / dt
    whole = round(ratio)
    if whole < 1 or abs(ratio - whole) > WHOLE_STEP_TOLERANCE * max(1.0, ratio):
        below = max(1, math.floor(ratio)) * dt
        above = max(1, math.ceil(ratio)) * dt
        nearest = f"{below:.12g}" if below == above else f"{below:.12g} or {above:.12g}"
        raise ScenarioError(
            f"{key}: {value:.12g} is not a whole number of {steps_word} dt = {dt:.12g} "
            f"({ratio:.12g} steps); use {nearest}"
        )
    return whole


def simulation_settings(
    table: dict[str, Any], *, n: int, p: int, noise: bool
) -> SimulationSettings:
    check_table("simulation", table)
    limits = limits_from_table(table)
    dt = as_number(required("simulation", table, "dt"), key="simulation.dt", positive=True)
    t_final = as_number(
        required("simulation", table, "t_final"), key="simulation.t_final", positive=True
    )
    # Before rounding: t_final/dt may be 1e300 (or inf) steps.
    check_steps(t_final / dt, limits)
    whole_steps(t_final, dt, key="simulation.t_final", steps_word="steps")
    method = string(table.get("method", "rk4"), key="simulation.method")
    if method not in ("rk4", "sampled"):
        raise ScenarioError(f"simulation.method: must be 'rk4' or 'sampled', got {method!r}")
    sample_period = None
    if "sample_period" in table:
        if method != "sampled":
            raise ScenarioError("simulation.sample_period: only used with method = 'sampled'")
        sample_period = as_number(
            table["sample_period"], key="simulation.sample_period", positive=True
        )
        if sample_period > t_final:
            # The controller samples at t = 0 and then never again within the horizon.
            raise ScenarioError(
                f"simulation.sample_period: {sample_period!r} is longer than the horizon "
                f"simulation.t_final = {t_final!r}; the controller would sample only at t = 0"
            )
        whole_steps(sample_period, dt, key="simulation.sample_period", steps_word="steps")
    elif method == "sampled":
        raise ScenarioError("simulation.sample_period: required when method = 'sampled'")
    reference_model = string(
        table.get("reference_model", "continuous"), key="simulation.reference_model"
    )
    if reference_model not in ("continuous", "discrete") or (
        reference_model == "discrete" and method != "sampled"
    ):
        raise ScenarioError(
            "simulation.reference_model: must be 'continuous' or 'discrete' (discrete only "
            f"with method = 'sampled'), got {reference_model!r} with method = {method!r}"
        )
    record_every = table.get("record_every", 1)
    if (
        isinstance(record_every, bool)
        or not isinstance(record_every, int)
        or not 1 <= record_every <= _MAX_INT64
    ):
        raise ScenarioError(
            "simulation.record_every: expected a whole number >= 1 (at most 2**63 - 1), got "
            f"{describe(record_every)}"
        )
    settings = SimulationSettings(
        dt=dt,
        t_final=t_final,
        method=method,  # type: ignore[arg-type]
        sample_period=sample_period,
        reference_model=reference_model,  # type: ignore[arg-type]
        record_every=record_every,
        limits=limits,
    )
    check_run(settings.n_recorded, settings.n_steps, n=n, p=p, noise=noise, limits=limits)
    return settings


def uncertainty_from_table(
    table: dict[str, Any],
    *,
    states: list[sympy.Symbol],
    n: int,
    symbols: Mapping[str, sympy.Symbol],
) -> Uncertainty:
    check_table("uncertainty", table)
    if not table:
        return Uncertainty()
    allowed = (*(s.name for s in states), TIME.name)

    def parse(text: Any, key: str) -> sympy.Expr:
        return parse_expression(
            expression_text(text, key=key),
            key=key,
            symbols=symbols,
            allowed=allowed,
            rule="disturbances may use the states and t only",
        )

    matched = parse(table["matched"], "uncertainty.matched") if "matched" in table else sympy.S.Zero
    unmatched: tuple[sympy.Expr, ...] = ()
    if "unmatched" in table:
        raw = table["unmatched"]
        if not isinstance(raw, list) or len(raw) != n:
            raise ScenarioError(
                f"uncertainty.unmatched: expected a list of {n} expressions (one "
                f"per state), got {describe(raw)}"
            )
        unmatched = tuple(parse(v, f"uncertainty.unmatched[{i}]") for i, v in enumerate(raw))
    noise = None
    if "noise" in table:
        raw_noise = table["noise"]
        if not isinstance(raw_noise, dict):
            raise ScenarioError(
                f"uncertainty.noise: expected a table {{ std = [...], seed = N }}, "
                f"got {describe(raw_noise)}"
            )
        check_keys("uncertainty.noise", raw_noise, NOISE_KEYS)
        std = as_vector(
            required("uncertainty.noise", raw_noise, "std"), key="uncertainty.noise.std", length=n
        )
        if np.any(std < 0):
            raise ScenarioError("uncertainty.noise.std: standard deviations must be >= 0")
        seed = raw_noise.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
            raise ScenarioError(
                "uncertainty.noise.seed: expected a whole number from 0 to 2**64 - 1, got "
                f"{describe(seed)}"
            )
        noise = Noise(std=std, seed=seed)
    return Uncertainty(matched=matched, unmatched=unmatched, noise=noise)


def actuator_from_table(table: dict[str, Any]) -> Actuator:
    check_table("actuator", table)
    if not table:
        return Actuator()
    limit = (
        as_number(table["limit"], key="actuator.limit", positive=True) if "limit" in table else None
    )
    mode = string(table.get("mode", "clip"), key="actuator.mode")
    if mode not in ("clip", "freeze", "hedge"):
        raise ScenarioError(
            f"actuator.mode: must be 'clip', 'freeze' or 'hedge', got {quote(mode)}"
        )
    if limit is None and "mode" in table:
        raise ScenarioError("actuator.mode: needs actuator.limit")
    # What the controller does not know (checked against dt when the design is built).
    delay = as_number(table.get("delay", 0.0), key="actuator.delay", nonnegative=True)
    bandwidth = table.get("bandwidth")
    if bandwidth is not None:
        bandwidth = as_number(bandwidth, key="actuator.bandwidth", positive=True)
    gain = as_number(table["gain"], key="actuator.gain", positive=True) if "gain" in table else 1.0
    return Actuator(
        limit=limit,
        mode=mode,  # type: ignore[arg-type]
        delay=delay,
        bandwidth=bandwidth,
        gain=gain,
    )


def normalised_document(
    doc: Mapping[str, Any],
    *,
    name: str,
    title: str,
    n: int,
    p: int,
    direct: bool = False,
    m: int = 1,
) -> dict[str, Any]:
    """A JSON-ready copy of the document with the defaults made explicit."""
    out: dict[str, Any] = copy.deepcopy(
        {k: v for k, v in doc.items() if k not in ("name", "title")}
    )
    out["name"] = name
    out["title"] = title
    if "inputs" not in out["plant"]:
        out["plant"].setdefault("input", "u")
    out["plant"].setdefault("initial_state", [0.0] * n)
    out["reference_model"].setdefault("initial_state", [0.0] * n)
    out["adaptation"].setdefault("law", "gradient")
    out["adaptation"].setdefault("Q", np.eye(n).tolist())
    if m > 1:  # one column per input
        if p:
            out["adaptation"].setdefault("initial_estimate", [[0.0] * m for _ in range(p)])
        out["adaptation"].setdefault("initial_kx", [[0.0] * m for _ in range(n)])
        out["adaptation"].setdefault("initial_kr", [[0.0] * m for _ in range(m)])
    else:
        out["adaptation"].setdefault("initial_estimate", [0.0] * p)
    if direct and m == 1:
        out["adaptation"].setdefault("initial_kx", [0.0] * n)
        out["adaptation"].setdefault("initial_kr", 0.0)
    out["simulation"].setdefault("method", "rk4")
    out["simulation"].setdefault("record_every", 1)
    if "t" in out["command"]:  # a tabulated command (inline, or its file inlined on load)
        out["command"].setdefault("interpolation", "linear")
    return out
