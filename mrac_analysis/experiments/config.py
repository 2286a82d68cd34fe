"""The ``[experiments]`` table of a scenario: which studies the report runs, and their settings.

::

    [experiments]
    run = ["nominal", "gain_sweep", "excitation", "sample_period", "variants"]   # default: all

    [experiments.gain_sweep]
    gammas = [[2, 2], [8, 8], [30, 30]]          # lesson problem 7

    [experiments.excitation]
    commands = { zero = "0" }                    # lesson problem 5
    pe_window = 5.0                              # seconds; default chosen automatically

    [experiments.sample_period]
    dts = [1e-2, 5e-3, 2e-3, 1e-3, 5e-4]         # lesson section 8.2

    [experiments.variants]
    scenario = "robust-variants"                 # built-in name or TOML path (from the cwd)

The nominal run is always made (every page needs it); listing it in ``run`` is allowed.
``[experiments.variants]`` also holds the variant comparison's own keys (``laws`` and one table
of options per law, see :mod:`mrac_analysis.experiments.variants`): when a scenario sets those
and no ``scenario``, the report compares the laws on that scenario itself; otherwise on
``scenario`` (default ``robust-variants``, whose own table carries its per-law options).
Unknown keys are errors with a did-you-mean; every error names the key, e.g.
``experiments.gain_sweep.gammas[1]``.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
import sympy

from .._typing import Float2D
from ..design import TIME, Design, SimulationSettings
from ..exceptions import ScenarioError
from ..laws import LAWS, AdaptiveLaw
from ..scenario import command_expression
from ..schema import check_keys, suggestion, unknown_key_error
from ..validation import as_number, as_positive_definite, as_text, describe, printable, quote

__all__ = [
    "DEFAULT_COMMANDS",
    "DEFAULT_DTS",
    "DEFAULT_GAMMAS",
    "DEFAULT_VARIANTS_SCENARIO",
    "EXPERIMENTS",
    "ExperimentsConfig",
    "experiments_config",
    "parse_experiments",
    "parse_variants_table",
    "select_experiments",
    "validate_commands",
    "validate_gammas",
    "validate_pe_window",
]

EXPERIMENTS: tuple[str, ...] = ("nominal", "gain_sweep", "excitation", "sample_period", "variants")
"""Experiment names, in report order."""

DEFAULT_DTS: tuple[float, ...] = (1e-2, 5e-3, 2e-3, 1e-3, 5e-4)
"""Step sizes of the sample-period study (lesson section 8.2)."""

DEFAULT_VARIANTS_SCENARIO = "robust-variants"
"""Scenario whose plain gradient law drifts, used by the robust-variants page."""

DEFAULT_GAMMAS: tuple[tuple[float, ...], ...] = ((2, 2), (8, 8), (30, 30))
"""The gains of lesson problem 7 (diagonal entries)."""

DEFAULT_COMMANDS: Mapping[str, str] = {"zero": "0"}
"""Commands compared with the design's own one by default: the zero command of problem 5."""

MAX_PATH_LENGTH = 4096
"""Longest ``[experiments.variants] scenario`` path accepted (Linux's PATH_MAX)."""

MAX_COMMAND_NAME_LENGTH = 64
"""Longest name of an ``[experiments.excitation] commands`` entry (a legend and table label)."""

_TABLE_KEY = "experiments.variants"
# The report's own key in [experiments.variants]: the scenario its variants page runs on.
_REPORT_KEY = "scenario"

_COMMAND_SYMBOLS: Mapping[str, sympy.Symbol] = {"t": TIME}

_KEYS: dict[str, tuple[str, ...]] = {
    "experiments": ("run", "gain_sweep", "excitation", "sample_period", "variants"),
    "experiments.gain_sweep": ("gammas",),
    "experiments.excitation": ("commands", "pe_window"),
    "experiments.sample_period": ("dts",),
    "experiments.variants": ("scenario",),
}


@dataclass(frozen=True)
class ExperimentsConfig:
    """Validated ``[experiments]`` settings.

    Attributes
    ----------
    run : tuple of str
        Experiments to run, in :data:`EXPERIMENTS` order; always starts with ``"nominal"``.
    gammas : tuple
        Gains of the gain sweep (each as given: number, diagonal entries or matrix).
    commands : dict of str to str
        Extra commands of the excitation study.
    pe_window : float or None
        PE window of the excitation study.
    dts : tuple of float
        Step sizes of the sample-period study.
    variants_scenario : str or None
        ``[experiments.variants] scenario``: the scenario of the robust-variants comparison.
        None when not given: the scenario itself if its ``[experiments.variants]`` table sets up
        a comparison (``laws`` or per-law options), else :data:`DEFAULT_VARIANTS_SCENARIO`.
    variants_options : dict
        The other keys of ``[experiments.variants]`` (the comparison's own settings, validated
        by :func:`parse_variants_table`).
    """

    run: tuple[str, ...] = EXPERIMENTS
    gammas: tuple[Any, ...] = DEFAULT_GAMMAS
    commands: Mapping[str, str] = field(default_factory=lambda: dict(DEFAULT_COMMANDS))
    pe_window: float | None = None
    dts: tuple[float, ...] = DEFAULT_DTS
    variants_scenario: str | None = None
    variants_options: Mapping[str, Any] = field(default_factory=dict)

    def runs(self, name: str) -> bool:
        """Whether experiment ``name`` is selected."""
        return name in self.run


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


def _unknown_law(name: Any, key: str) -> ScenarioError:
    hint = suggestion(name, LAWS, style="()")
    return ScenarioError(
        f"{key}: unknown adaptive law {quote(name)}{hint}; valid: {', '.join(LAWS)}"
    )


def _build_law(name: str, options: Mapping[str, Any], *, key: str) -> AdaptiveLaw:
    """``LAWS[name]`` from ``options``; errors are re-keyed from ``adaptation.`` to ``key.``.

    The laws name their options as ``[adaptation]`` keys; here the options come from somewhere else
    (the variants table, a ``(name, options)`` pair), so the message names where they came from.
    """
    if name not in LAWS:
        raise _unknown_law(name, key)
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
        raise ScenarioError(f"{_TABLE_KEY}: expected a table, got {describe(raw)}")
    laws: tuple[str, ...] | None = None
    options: dict[str, Mapping[str, Any]] = {}
    for key, value in raw.items():
        if key == _REPORT_KEY:
            continue
        if key == "laws":
            if not isinstance(value, list) or not value:
                raise ScenarioError(
                    f"{_TABLE_KEY}.laws: expected a non-empty list of law names, "
                    f"got {describe(value)}"
                )
            for i, name in enumerate(value):
                if not isinstance(name, str) or name not in LAWS:
                    raise _unknown_law(name, f"{_TABLE_KEY}.laws[{i}]")
            if len(set(value)) != len(value):
                raise ScenarioError(f"{_TABLE_KEY}.laws: lists a law twice: {value}")
            laws = tuple(value)
        elif key in LAWS:
            law_key = f"{_TABLE_KEY}.{key}"
            _build_law(key, value, key=law_key)
            options[key] = MappingProxyType(copy.deepcopy(dict(value)))
        else:
            hint = suggestion(str(key), [*LAWS, "laws"])
            raise ScenarioError(
                f"{_TABLE_KEY}.{printable(str(key), limit=80)}: neither 'laws' nor a registered "
                f"adaptive law{hint} (valid keys: laws, {', '.join(LAWS)}, {_REPORT_KEY})"
            )
    return VariantsTable(laws=laws, options=MappingProxyType(options))


def validate_gammas(gammas: Any, *, key: str, size: int) -> list[Float2D]:
    """Each entry of ``gammas`` as a symmetric positive-definite ``size x size`` matrix.

    An entry may be a number (``g I``), a list of ``size`` diagonal entries or a full matrix,
    exactly as ``[adaptation] gamma`` in a scenario. Errors name the entry, e.g. ``gammas[1]``.
    """
    if isinstance(gammas, (str, bytes)) or not isinstance(gammas, Sequence):
        raise ScenarioError(
            f"{key}: expected a list of gains such as [[2, 2], [8, 8]], got {describe(gammas)}"
        )
    if not gammas:
        raise ScenarioError(f"{key}: must list at least one gain")
    return [
        as_positive_definite(_plain(g), key=f"{key}[{i}]", size=size)[0]
        for i, g in enumerate(gammas)
    ]


def _plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def validate_commands(commands: Any, *, key: str) -> dict[str, str]:
    """``{name: expression text}``; names are non-empty and not ``"nominal"``, and each
    expression is a valid command (parsed as ``[command] r`` is: a function of ``t`` only)."""
    if not isinstance(commands, Mapping):
        raise ScenarioError(
            f'{key}: expected a table of named commands such as {{ zero = "0" }}, '
            f"got {describe(commands)}"
        )
    out: dict[str, str] = {}
    for name, value in commands.items():
        if not isinstance(name, str) or not name.strip():
            raise ScenarioError(
                f"{key}: command names must be non-empty strings, got {quote(name)}"
            )
        as_text(name, key=f"{key} name", max_length=MAX_COMMAND_NAME_LENGTH)
        if name == "nominal":
            raise ScenarioError(
                f"{key}.nominal: 'nominal' is the design's own command, always included"
            )
        if isinstance(value, bool) or not isinstance(value, (str, int, float)):
            raise ScenarioError(
                f'{key}.{name}: expected an expression in t such as "0" or '
                f'"sin(t)", got {describe(value)}'
            )
        text = value if isinstance(value, str) else repr(value)
        command_expression(text, key=f"{key}.{name}", symbols=_COMMAND_SYMBOLS)
        out[name] = text
    return out


def validate_pe_window(
    value: Any, *, key: str, simulation: SimulationSettings | None = None
) -> float | None:
    """``None`` (scan window lengths automatically) or a window length in seconds.

    The length is a finite number > 0; given the ``simulation`` settings, it must also lie
    between one recorded step (``dt * record_every``) and the horizon ``t_final``: a longer
    window holds no complete window, a shorter one at most one sample.
    """
    if value is None:
        return None
    window = as_number(value, key=key, positive=True)
    if simulation is not None:
        horizon = simulation.t_final
        step = min(simulation.dt * simulation.record_every, horizon)
        valid = f"give a window length in [{step:g}, {horizon:g}] s"
        if window > horizon:
            raise ScenarioError(
                f"{key}: {window:g} s is longer than the horizon simulation.t_final = "
                f"{horizon:g} s; {valid}"
            )
        if window < step:
            raise ScenarioError(
                f"{key}: {window:g} s is shorter than one recorded step (simulation.dt * "
                f"record_every = {step:g} s); {valid}"
            )
    return window


def _table(value: Any, key: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise ScenarioError(f"{key}: expected a table, got {describe(value)}")
    return value


def select_experiments(names: Any, *, key: str) -> tuple[str, ...]:
    """Validate a list of experiment names; return them in report order, with ``"nominal"``."""
    if isinstance(names, str) or not isinstance(names, Sequence):
        raise ScenarioError(
            f"{key}: expected a list of experiment names ({', '.join(EXPERIMENTS)}), "
            f"got {describe(names)}"
        )
    chosen: set[str] = {"nominal"}
    for i, name in enumerate(names):
        if name not in EXPERIMENTS:
            raise _unknown_experiment(name, f"{key}[{i}]")
        chosen.add(name)
    return tuple(name for name in EXPERIMENTS if name in chosen)


def _unknown_experiment(name: Any, key: str) -> ScenarioError:
    return ScenarioError(
        f"{key}: unknown experiment {quote(name)}{suggestion(str(name), EXPERIMENTS)} "
        f"(experiments: {', '.join(EXPERIMENTS)})"
    )


def _variants_keys() -> tuple[str, ...]:
    """Keys of the variant comparison's own ``[experiments.variants]`` schema: ``laws`` and one
    table of options per registered law (see :mod:`mrac_analysis.experiments.variants`)."""
    return ("laws", *LAWS)


def _dts(value: Any, key: str) -> tuple[float, ...]:
    if isinstance(value, str) or not isinstance(value, Sequence) or not value:
        raise ScenarioError(
            f"{key}: expected a non-empty list of step sizes such as [1e-2, 5e-3], "
            f"got {describe(value)}"
        )
    out = tuple(as_number(v, key=f"{key}[{i}]", positive=True) for i, v in enumerate(value))
    if len(set(out)) != len(out):
        raise ScenarioError(f"{key}: lists a step size twice")
    return out


def parse_experiments(
    table: Mapping[str, Any] | None,
    *,
    n_parameters: int,
    key: str = "experiments",
    simulation: SimulationSettings | None = None,
) -> ExperimentsConfig:
    """Validate an ``[experiments]`` table (``None`` or empty: every experiment, defaults).

    ``simulation``, when given, bounds ``excitation.pe_window`` (see :func:`validate_pe_window`).

    Raises
    ------
    ScenarioError
        Naming the key at fault (``experiments.gain_sweep.gammas[1]``), with a did-you-mean for
        unknown keys.
    """
    top = _table({} if table is None else table, key)
    for name in top:
        if name not in _KEYS["experiments"]:
            raise unknown_key_error(key, str(name), _KEYS["experiments"])
    run = select_experiments(top["run"], key=f"{key}.run") if "run" in top else EXPERIMENTS

    sweep = _table(top.get("gain_sweep", {}), f"{key}.gain_sweep")
    _check_table_keys(sweep, f"{key}.gain_sweep", _KEYS["experiments.gain_sweep"])
    gammas: tuple[Any, ...] = DEFAULT_GAMMAS
    if "gammas" in sweep:
        validate_gammas(sweep["gammas"], key=f"{key}.gain_sweep.gammas", size=n_parameters)
        gammas = tuple(sweep["gammas"])

    excitation = _table(top.get("excitation", {}), f"{key}.excitation")
    _check_table_keys(excitation, f"{key}.excitation", _KEYS["experiments.excitation"])
    commands = dict(DEFAULT_COMMANDS)
    if "commands" in excitation:
        commands = validate_commands(excitation["commands"], key=f"{key}.excitation.commands")
    pe_window = validate_pe_window(
        excitation.get("pe_window"), key=f"{key}.excitation.pe_window", simulation=simulation
    )

    sample = _table(top.get("sample_period", {}), f"{key}.sample_period")
    _check_table_keys(sample, f"{key}.sample_period", _KEYS["experiments.sample_period"])
    dts = _dts(sample["dts"], f"{key}.sample_period.dts") if "dts" in sample else DEFAULT_DTS

    variants = _table(top.get("variants", {}), f"{key}.variants")
    _check_table_keys(variants, f"{key}.variants", _KEYS["experiments.variants"] + _variants_keys())
    parse_variants_table(variants)
    scenario = variants.get("scenario")
    if scenario is not None:
        if not isinstance(scenario, str):
            raise ScenarioError(
                f"{key}.variants.scenario: expected a built-in scenario name or a TOML path, "
                f"got {describe(scenario)}"
            )
        as_text(scenario, key=f"{key}.variants.scenario", max_length=MAX_PATH_LENGTH)
    return ExperimentsConfig(
        run=run,
        gammas=gammas,
        commands=commands,
        pe_window=pe_window,
        dts=dts,
        variants_scenario=scenario,
        variants_options={k: v for k, v in variants.items() if k != "scenario"},
    )


def _check_table_keys(table: Mapping[str, Any], key: str, valid: Sequence[str]) -> None:
    check_keys(key, {str(name): None for name in table}, valid)


def experiments_config(design: Design) -> ExperimentsConfig:
    """The validated ``[experiments]`` table of ``design``'s scenario document."""
    return parse_experiments(
        design.document.get("experiments"),
        n_parameters=design.plant.n_parameters,
        simulation=design.simulation,
    )
