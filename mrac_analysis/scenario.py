"""Scenario files (TOML) to validated :class:`~mrac_analysis.design.Design` objects, and back.

Nothing in a scenario is ever executed: expressions go through the whitelist parser of
:mod:`mrac_analysis.expressions`, numbers through the validators of
:mod:`mrac_analysis.validation`. Every error is a :class:`~mrac_analysis.exceptions.ScenarioError`
naming the file (when there is one) and the key at fault.
"""

from __future__ import annotations

import copy
import math
import os
import tomllib
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import sympy

from .design import TIME, Actuator, Design, Noise, SimulationSettings, Uncertainty
from .exceptions import ScenarioError
from .expressions import check_identifier, parse_expression
from .io import read_bounded
from .laws import LAWS, law_from_options
from .limits import KEYS as LIMIT_KEYS
from .limits import check_model_size, check_run, check_steps, limits_from_table
from .reference import ReferenceModel, ideal_gains
from .scenario_tables import command_expression
from .scenario_tables import expression_text as _expression_text
from .scenario_tables import string as _string
from .schema import check_keys, dotted_parts, unknown_key_error
from .structure import analyse_structure
from .validation import (
    as_number,
    as_positive_definite,
    as_text,
    as_vector,
    describe,
    printable,
    quote,
)

__all__ = [
    "BUILTIN_SCENARIOS",
    "design_from_document",
    "load_scenario",
    "make_design",
    "scenario_text",
]

BUILTIN_SCENARIOS: tuple[str, ...] = ("lesson-18-2", "robust-variants")
"""Scenarios shipped inside the package (``mrac-analysis ... NAME`` or ``load_scenario(NAME)``)."""

DEFAULT_SCENARIO = "lesson-18-2"

WHOLE_STEP_TOLERANCE = 1e-12
"""Relative distance of ``t_final / dt`` (and ``sample_period / dt``) from a whole number that is
taken as rounding of the division; anything larger is refused (see ``_whole_steps``)."""

MAX_SCENARIO_BYTES = 1024**2
"""Largest scenario file or text accepted: scenarios are a few kB, and tomllib needs about a
second per MiB of dense arrays."""

MAX_EXPANDED_TERMS = 256
"""Most terms a plant equation may multiply out to: the structure analysis expands and simplifies
every equation, and ``(x1 + x2 + 1)**64`` (2145 terms) would keep it busy for many minutes."""

MAX_NAME_LENGTH = 128
"""Longest scenario ``name`` (a label for reports and tables), in characters."""

MAX_TITLE_LENGTH = 300
"""Longest scenario ``title`` (one line on the report's title page), in characters."""

MAX_PATH_LABEL = 300
"""Longest file name quoted in full in an error message (longer ones are shortened)."""

MAX_SEED = 2**64 - 1
"""Largest random seed (``uncertainty.noise.seed``, ``sweep --seed``): 64 bits, as many as the
generator's state is seeded from in practice, and always printable in the scenario's JSON."""

_MAX_INT64 = 2**63 - 1  # record_every reaches the compiled kernel as an int64

_TABLES: dict[str, tuple[str, ...]] = {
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
    "plant": ("states", "input", "parameters", "equations", "initial_state"),
    "reference_model": ("A", "B", "initial_state"),
    "command": ("r",),
    "adaptation": ("law", "gamma", "Q", "initial_estimate"),
    "simulation": ("dt", "t_final", "method", "sample_period", "record_every", *LIMIT_KEYS),
    "uncertainty": ("matched", "unmatched", "noise"),
    "actuator": ("limit", "mode"),
}


def _path(table: str, key: str) -> str:
    return f"{table}.{key}" if table else key


def _table(doc: Mapping[str, Any], name: str, *, required: bool) -> dict[str, Any]:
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


def _check_keys(table: str, value: Mapping[str, Any], extra: Sequence[str] = ()) -> None:
    check_keys(table, value, _TABLES[table] + tuple(extra))


def _required(table: str, value: Mapping[str, Any], key: str) -> Any:
    if key not in value:
        raise ScenarioError(f"{_path(table, key)}: required key is missing")
    return value[key]


def _string_list(value: Any, *, key: str) -> list[str]:
    if not isinstance(value, list) or not value:
        raise ScenarioError(f"{key}: expected a non-empty list of strings, got {describe(value)}")
    return [_string(v, key=f"{key}[{i}]") for i, v in enumerate(value)]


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


def _check_expansion(expr: sympy.Expr, text: str, *, key: str) -> None:
    if _expanded_terms(expr)[1] > MAX_EXPANDED_TERMS:
        quoted = repr(text if len(text) <= 60 else text[:57] + "...")
        raise ScenarioError(
            f"{key}: {quoted} multiplies out to more than {MAX_EXPANDED_TERMS} terms, the limit "
            "of the structure analysis, which expands every equation ((x1 + x2 + 1)**64 alone "
            "has 2145 terms); write it with fewer terms, for instance lower powers"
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
    try:
        return _build(document)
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
    _check_keys("", doc)
    name = as_text(doc.get("name", "scenario"), key="name", max_length=MAX_NAME_LENGTH)
    title = as_text(
        doc.get("title", ""), key="title", max_length=MAX_TITLE_LENGTH, allow_empty=True
    )

    plant_t = _table(doc, "plant", required=True)
    _check_keys("plant", plant_t)
    state_names = [
        check_identifier(s, key=f"plant.states[{i}]")
        for i, s in enumerate(
            _string_list(_required("plant", plant_t, "states"), key="plant.states")
        )
    ]
    input_name = check_identifier(
        _string(plant_t.get("input", "u"), key="plant.input"), key="plant.input"
    )
    params_raw = _required("plant", plant_t, "parameters")
    if not isinstance(params_raw, dict) or not params_raw:
        raise ScenarioError(
            "plant.parameters: expected a non-empty table of name = true value, "
            f"got {describe(params_raw)}"
        )
    param_values = {
        check_identifier(k, key=f"plant.parameters.{printable(str(k), limit=80)}"): as_number(
            v, key=f"plant.parameters.{k}"
        )
        for k, v in params_raw.items()
    }
    declared = [
        *((name, f"plant.states[{i}]") for i, name in enumerate(state_names)),
        (input_name, "plant.input"),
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
    u = sympy.Symbol(input_name, real=True)
    thetas = {sympy.Symbol(k, real=True): v for k, v in param_values.items()}
    plant_symbols = {s.name: s for s in (*states, u, *thetas)}
    all_symbols = {**plant_symbols, "t": TIME}
    equations_text = _string_list(_required("plant", plant_t, "equations"), key="plant.equations")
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
            allowed=tuple(plant_symbols),
            rule="time 't' may not appear in the plant equations (put time-varying "
            "disturbances in [uncertainty] matched)",
        )
        _check_expansion(expr, text, key=key)
        equations.append(expr)
    x0 = as_vector(plant_t.get("initial_state", [0.0] * n), key="plant.initial_state", length=n)
    plant = analyse_structure(states, u, thetas, equations)
    p = plant.n_parameters

    command_t = _table(doc, "command", required=True)
    _check_keys("command", command_t)
    r_expr = command_expression(
        _required("command", command_t, "r"), key="command.r", symbols=all_symbols
    )

    ref_t = _table(doc, "reference_model", required=True)
    _check_keys("reference_model", ref_t)
    reference = ReferenceModel.create(
        _required("reference_model", ref_t, "A"),
        _required("reference_model", ref_t, "B"),
        r_expr,
        initial_state=ref_t.get("initial_state"),
        n_states=n,
    )
    gains = ideal_gains(plant.A, plant.b, reference)

    adapt_t = _table(doc, "adaptation", required=True)
    law_name = as_text(adapt_t.get("law", "gradient"), key="adaptation.law", max_length=64)
    law_keys = {k: v for k, v in adapt_t.items() if k not in _TABLES["adaptation"]}
    every_option = {opt for cls in LAWS.values() for opt in cls.options}
    for key in law_keys:
        if key not in every_option:
            raise unknown_key_error(
                "adaptation", key, _TABLES["adaptation"] + tuple(sorted(every_option))
            )
    law = law_from_options(law_name, law_keys)
    notes: list[str] = []
    gamma, note = as_positive_definite(
        _required("adaptation", adapt_t, "gamma"), key="adaptation.gamma", size=p
    )
    if note:
        notes.append(note)
    Q, note = as_positive_definite(
        adapt_t.get("Q", np.eye(n).tolist()), key="adaptation.Q", size=n, allow_diagonal=False
    )
    if note:
        notes.append(note)
    theta0 = as_vector(
        adapt_t.get("initial_estimate", [0.0] * p), key="adaptation.initial_estimate", length=p
    )
    law.pack(p)  # validates option lengths against p, naming the option (e.g. adaptation.lower)
    check_initial = getattr(law, "check_initial", None)
    if check_initial is not None:
        check_initial(theta0)

    uncertainty = _uncertainty(
        _table(doc, "uncertainty", required=False), states=states, n=n, symbols=all_symbols
    )
    simulation = _simulation(
        _table(doc, "simulation", required=True), n=n, p=p, noise=uncertainty.noise is not None
    )
    actuator = _actuator(_table(doc, "actuator", required=False))
    # The report's [experiments] table is checked here, at load time, so that a typo in it is
    # an error for every command, not only when a report runs. Imported late and only for a
    # scenario that has the table: the experiments build on scenarios, and import scipy.
    if "experiments" in doc:
        from .experiments.config import parse_experiments

        parse_experiments(doc["experiments"], n_parameters=p, simulation=simulation)

    normalised = _normalised(doc, name=name, title=title, n=n, p=p)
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


def _whole_steps(value: float, dt: float, *, key: str, steps_word: str) -> int:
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


def _simulation(table: dict[str, Any], *, n: int, p: int, noise: bool) -> SimulationSettings:
    _check_keys("simulation", table)
    limits = limits_from_table(table)
    dt = as_number(_required("simulation", table, "dt"), key="simulation.dt", positive=True)
    t_final = as_number(
        _required("simulation", table, "t_final"), key="simulation.t_final", positive=True
    )
    # Before rounding: t_final/dt may be 1e300 (or inf) steps.
    check_steps(t_final / dt, limits)
    _whole_steps(t_final, dt, key="simulation.t_final", steps_word="steps")
    method = _string(table.get("method", "rk4"), key="simulation.method")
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
        _whole_steps(sample_period, dt, key="simulation.sample_period", steps_word="steps")
    elif method == "sampled":
        raise ScenarioError("simulation.sample_period: required when method = 'sampled'")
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
        record_every=record_every,
        limits=limits,
    )
    check_run(settings.n_recorded, settings.n_steps, n=n, p=p, noise=noise, limits=limits)
    return settings


def _uncertainty(
    table: dict[str, Any],
    *,
    states: list[sympy.Symbol],
    n: int,
    symbols: Mapping[str, sympy.Symbol],
) -> Uncertainty:
    _check_keys("uncertainty", table)
    if not table:
        return Uncertainty()
    allowed = (*(s.name for s in states), TIME.name)

    def parse(text: Any, key: str) -> sympy.Expr:
        return parse_expression(
            _expression_text(text, key=key),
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
        for key in raw_noise:
            if key not in ("std", "seed"):
                raise unknown_key_error("uncertainty.noise", key, ("std", "seed"))
        std = as_vector(
            _required("uncertainty.noise", raw_noise, "std"), key="uncertainty.noise.std", length=n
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


def _actuator(table: dict[str, Any]) -> Actuator:
    _check_keys("actuator", table)
    if not table:
        return Actuator()
    limit = (
        as_number(table["limit"], key="actuator.limit", positive=True) if "limit" in table else None
    )
    mode = _string(table.get("mode", "clip"), key="actuator.mode")
    if mode not in ("clip", "freeze", "hedge"):
        raise ScenarioError(
            f"actuator.mode: must be 'clip', 'freeze' or 'hedge', got {quote(mode)}"
        )
    if limit is None and "mode" in table:
        raise ScenarioError("actuator.mode: needs actuator.limit")
    return Actuator(limit=limit, mode=mode)  # type: ignore[arg-type]


def _normalised(doc: Mapping[str, Any], *, name: str, title: str, n: int, p: int) -> dict[str, Any]:
    """A JSON-ready copy of the document with the defaults made explicit."""
    out: dict[str, Any] = copy.deepcopy(
        {k: v for k, v in doc.items() if k not in ("name", "title")}
    )
    out["name"] = name
    out["title"] = title
    out["plant"].setdefault("input", "u")
    out["plant"].setdefault("initial_state", [0.0] * n)
    out["reference_model"].setdefault("initial_state", [0.0] * n)
    out["adaptation"].setdefault("law", "gradient")
    out["adaptation"].setdefault("Q", np.eye(n).tolist())
    out["adaptation"].setdefault("initial_estimate", [0.0] * p)
    out["simulation"].setdefault("method", "rk4")
    out["simulation"].setdefault("record_every", 1)
    return out


def _read_builtin(name: str) -> str:
    return resources.files("mrac_analysis.scenarios").joinpath(f"{name}.toml").read_text("utf-8")


def _parse_toml(text: str, origin: str) -> dict[str, Any]:
    if len(text) > MAX_SCENARIO_BYTES:
        raise ScenarioError(
            f"{origin}: {len(text):,} characters, more than the {MAX_SCENARIO_BYTES:,} a scenario "
            "may have"
        )
    try:
        return tomllib.loads(text)
    except ValueError as exc:  # TOMLDecodeError, or an integer past Python's digit limit
        reason = str(exc).split(";")[0]
        raise ScenarioError(f"{origin}: not valid TOML: {reason}") from None
    except RecursionError:
        raise ScenarioError(f"{origin}: TOML nested too deeply") from None


def _is_file_argument(source: str) -> bool:
    """Whether a SCENARIO string names a file (see :func:`scenario_text` for the rule)."""
    try:
        if os.path.exists(source) and not os.path.isdir(source):
            return True
    except (OSError, ValueError):  # a name too long for the file system, or with a NUL
        pass
    if source in BUILTIN_SCENARIOS or "\n" in source:
        return False
    if source.strip().lower().endswith(".toml"):
        return True
    return "=" not in source and not source.lstrip().startswith("[")


def scenario_text(source: str | Path | None = None) -> tuple[str, str]:
    """The TOML text of a scenario and a label for messages: ``(text, origin)``.

    A :class:`~pathlib.Path` is always a file. A string is, in this order: a file if it names an
    existing file (``gamma=8.toml`` in the working directory is that file); a built-in scenario
    if it is one of :data:`BUILTIN_SCENARIOS`; TOML text if it contains a newline; a file name if
    it ends with ``.toml`` (a missing one is "no such scenario file", naming it); TOML text if it
    contains ``=`` or starts with ``[``; otherwise a file name (a directory is "is a directory").
    """
    if source is None:
        source = DEFAULT_SCENARIO
    if isinstance(source, str) and not _is_file_argument(source):
        if source in BUILTIN_SCENARIOS:
            return _read_builtin(source), f"<built-in scenario {source}>"
        return source, "<scenario text>"
    path = Path(source)
    label = printable(source if isinstance(source, str) else str(path), limit=MAX_PATH_LABEL)
    if "\0" in str(path):
        raise ScenarioError(f"{label}: a file name cannot contain a NUL character")
    try:
        # Bounded in size (a huge file or /dev/zero cannot exhaust memory) and, for a pipe or a
        # device, in time (a named pipe nobody writes to cannot hang the program).
        raw = read_bounded(path, MAX_SCENARIO_BYTES)
    except TimeoutError as exc:
        raise ScenarioError(
            f"{label}: not a regular file, and it sent no complete scenario ({exc.strerror}); "
            "is anything writing to it?"
        ) from None
    except FileNotFoundError:
        raise ScenarioError(
            f"{label}: no such scenario file (built-in scenarios: {', '.join(BUILTIN_SCENARIOS)})"
        ) from None
    except IsADirectoryError:
        raise ScenarioError(f"{label}: is a directory, not a scenario file") from None
    except OSError as exc:
        raise ScenarioError(f"{label}: cannot read scenario file: {exc.strerror}") from None
    if len(raw) > MAX_SCENARIO_BYTES:
        raise ScenarioError(
            f"{label}: larger than {MAX_SCENARIO_BYTES:,} bytes, the limit for a scenario file "
            "(scenarios are a few kB); is it the right file?"
        )
    try:
        return raw.decode("utf-8"), label
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{label}: not UTF-8 text (byte {exc.start})") from None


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
    if isinstance(source, Mapping):
        return design_from_document(source)
    text, origin = scenario_text(source)
    return design_from_document(_parse_toml(text, origin), origin=origin)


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
    document = copy.deepcopy(design.document)
    for dotted, value in changes.items():
        parts = dotted_parts(dotted)
        node: dict[str, Any] = document
        for depth, part in enumerate(parts[:-1]):
            table = ".".join(parts[:depth])
            valid = _TABLES.get(table, tuple(node))
            if part not in node:
                if part not in valid or depth > 0:
                    raise unknown_key_error(table, part, valid)
                node[part] = {}
            child = node[part]
            if not isinstance(child, dict):
                raise ScenarioError(
                    f"{printable('.'.join(parts[: depth + 1]), limit=80)}: is a value, not a "
                    f"table; cannot set {printable(dotted, limit=80)}"
                )
            node = child
        leaf = parts[-1]
        table = ".".join(parts[:-1])
        if table == "plant.parameters" and leaf not in node:
            raise unknown_key_error(table, leaf, tuple(node))
        if table in _TABLES:
            extra: tuple[str, ...] = ()
            if table == "adaptation":
                extra = tuple(sorted({o for cls in LAWS.values() for o in cls.options}))
            if leaf not in _TABLES[table] + extra:
                raise unknown_key_error(table, leaf, _TABLES[table] + extra)
        node[leaf] = _plain(_expr_text(value))
    return design_from_document(document)
