"""The ``[experiments]`` table of a scenario: which studies the report runs, and their settings.

::

    [experiments]
    run = ["nominal", "gain_sweep", "excitation", "sample_period", "variants"]  # default: what fits

    [experiments.gain_sweep]
    gammas = [[2, 2], [8, 8], [30, 30]]          # lesson problem 7

    [experiments.excitation]
    commands = { zero = "0" }                    # lesson problem 5
    pe_window = 5.0                              # seconds; default chosen automatically

    [experiments.sample_period]
    dts = [1e-2, 5e-3, 2e-3, 1e-3, 5e-4]         # lesson section 8.2

    [experiments.variants]
    scenario = "robust-variants"                 # built-in name or TOML path (from the cwd)

Without ``run`` a report runs the studies that fit the design (:func:`experiments_config`,
:meth:`~mrac_analysis.experiments.registry.Study.applies`); an option left out is not among the
config's ``values``, so a study may derive it from the design (the gain sweep from its ``Gamma``,
the sample-period study from its ``dt``).

The schema is the registry's (:mod:`mrac_analysis.experiments.registry`): ``run`` lists registered
studies, and each study with options has its sub-table, whose keys, defaults and validators the
study declares. The nominal run is always made (every page needs it); listing it in ``run`` is
allowed. ``[experiments.variants]`` also holds the variant comparison's own keys (``laws`` and one
table of options per law, see :mod:`mrac_analysis.experiments.variants`). Unknown keys are errors
with a did-you-mean; every error names the key, e.g. ``experiments.gain_sweep.gammas[1]``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from ..exceptions import ScenarioError
from ..schema import check_keys, suggestion, unknown_key_error
from ..validation import as_number, describe, quote, validate_pe_window
from .registry import ExperimentsConfig, registered_studies, study_names

if TYPE_CHECKING:
    from ..design import Design, SimulationSettings

__all__ = [
    "ExperimentsConfig",
    "experiments_config",
    "left_out",
    "parse_experiments",
    "select_experiments",
    "validate_pe_window",
]


def step_sizes(value: Any, *, key: str, **_: Any) -> tuple[float, ...]:
    """A non-empty list of distinct step sizes > 0, as given (``[experiments.sample_period]
    dts``)."""
    if isinstance(value, str) or not isinstance(value, Sequence) or not value:
        raise ScenarioError(
            f"{key}: expected a non-empty list of step sizes such as [1e-2, 5e-3], "
            f"got {describe(value)}"
        )
    out = tuple(as_number(v, key=f"{key}[{i}]", positive=True) for i, v in enumerate(value))
    if len(set(out)) != len(out):
        raise ScenarioError(f"{key}: lists a step size twice")
    return out


def _table(value: Any, key: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise ScenarioError(f"{key}: expected a table, got {describe(value)}")
    return value


def select_experiments(names: Any, *, key: str) -> tuple[str, ...]:
    """Validate a list of experiment names; return them in registry order, with the studies
    that always run (``"nominal"``)."""
    known = study_names()
    if isinstance(names, str) or not isinstance(names, Sequence):
        raise ScenarioError(
            f"{key}: expected a list of experiment names ({', '.join(known)}), "
            f"got {describe(names)}"
        )
    chosen: set[str] = {study.name for study in registered_studies() if study.always}
    for i, name in enumerate(names):
        if name not in known:
            raise ScenarioError(
                f"{key}[{i}]: unknown experiment {quote(name)}{suggestion(str(name), known)} "
                f"(experiments: {', '.join(known)})"
            )
        chosen.add(name)
    return tuple(name for name in known if name in chosen)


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
    studies = [study for study in registered_studies() if study.keys()]
    valid = ("run", *(study.name for study in studies))
    for name in top:
        if name not in valid:
            raise unknown_key_error(key, str(name), valid)
    run = select_experiments(top["run"], key=f"{key}.run") if "run" in top else study_names()
    values: dict[str, Any] = {}
    for study in studies:
        where = f"{key}.{study.name}"
        sub = _table(top.get(study.name, {}), where)
        check_keys(where, {str(name): None for name in sub}, study.keys())
        values.update(study.parse(sub, key=where, n_parameters=n_parameters, simulation=simulation))
    return ExperimentsConfig(run=run, **values)


def experiments_config(design: Design) -> ExperimentsConfig:
    """The validated ``[experiments]`` table of ``design``'s scenario document.

    Without a ``run`` list the studies are those that fit the design
    (:meth:`~mrac_analysis.experiments.registry.Study.applies`, see :func:`left_out`).
    """
    table = design.document.get("experiments")
    config = parse_experiments(
        table,
        n_parameters=design.plant.n_parameters,
        simulation=design.simulation,
    )
    if isinstance(table, Mapping) and "run" in table:
        return config
    return config.replace(run=tuple(name for name in config.run if name not in left_out(design)))


def left_out(design: Design, config: ExperimentsConfig | None = None) -> dict[str, str]:
    """The registered studies that do not fit ``design`` under ``config`` (default: the
    scenario's own settings), each with the reason
    (:meth:`~mrac_analysis.experiments.registry.Study.applies`)."""
    if config is None:
        config = parse_experiments(
            design.document.get("experiments"),
            n_parameters=design.plant.n_parameters,
            simulation=design.simulation,
        )
    reasons = {study.name: study.applies(design, config) for study in registered_studies()}
    return {name: reason for name, reason in reasons.items() if reason is not None}
