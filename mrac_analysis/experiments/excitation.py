"""Tracking convergence against parameter convergence (lesson section 6 and problem 5).

The Lyapunov proof gives ``e -> 0`` for every bounded command, but ``thetatilde -> 0`` only when
the regressor is persistently exciting. :func:`excitation_study` makes that measurable: it runs
the design with its own command and with the zero command of problem 5 (and any others), and
reports for each the tracking and parameter errors together with the persistent-excitation
certificate of the regressor along the run. With the zero command the plant settles at the
origin, ``phi(0) = 0``, adaptation stops and the estimate keeps an error along the weakest
direction.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
import sympy

from ..certificates.excitation import ExcitationCertificate, excitation_certificate
from ..design import TIME, Design
from ..exceptions import ScenarioError
from ..limits import check_excitation
from ..scenario_build import design_with
from ..scenario_tables import command_expression
from ..validation import as_text, describe, quote
from .config import validate_pe_window
from .registry import ExperimentsConfig, Option, Page, Study, StudyContext
from .runs import METRIC_COLUMNS, command_text, run_design
from .table import RunTable

if TYPE_CHECKING:
    from ..simulation import Trajectory

__all__ = [
    "DEFAULT_COMMANDS",
    "EXCITATION",
    "EXCITATION_COLUMNS",
    "ExcitationStudy",
    "excitation_study",
    "validate_commands",
]

DEFAULT_COMMANDS: Mapping[str, str] = {"zero": "0"}
"""Commands compared with the design's own one by default: the zero command of problem 5."""

MAX_COMMAND_NAME_LENGTH = 64
"""Longest name of an ``[experiments.excitation] commands`` entry (a legend and table label)."""

_COMMAND_SYMBOLS: Mapping[str, sympy.Symbol] = {"t": TIME}

EXCITATION_COLUMNS: tuple[str, ...] = (
    "experiment",
    "run",
    "command",
    "law",
    "gamma",
    "dt",
    *METRIC_COLUMNS,
    "pe_window",
    "pe_alpha",
    "persistently_exciting",
    "weakest_direction",
    "weakest_parameter_error",
    "status",
)
"""Columns of the :func:`excitation_study` table.

``weakest_parameter_error`` is ``|v^T thetatilde(t_final)|`` for the weakest direction ``v``:
the part of the final parameter error the data could not remove.
"""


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


def excitation_study(
    design: Design,
    *,
    commands: Mapping[str, Any] | None = None,
    keep_trajectories: bool = True,
    pe_window: float | None = None,
    solver: str | None = None,
) -> RunTable:
    """Tracking and parameter convergence with and without persistent excitation (section 6).

    Parameters
    ----------
    design : Design
        The base design; its own command is the run ``"nominal"``.
    commands : mapping of str to str, optional
        Further commands ``{name: r(t) expression}`` run with everything else unchanged.
        Default ``{"zero": "0"}`` (problem 5).
    keep_trajectories : bool, default True
        Keep each finished run's trajectory in ``table.trajectories`` under its ``run`` label.
    pe_window : float, optional
        PE window length ``T`` in seconds; default chosen automatically for the nominal run
        (see :func:`~mrac_analysis.certificates.excitation_certificate`). Every other command
        is checked with the nominal run's window and threshold, so the ``alpha`` values of the
        rows compare (when the nominal run fails, each run chooses its own).
    solver : str, optional
        cvxpy solver for the certificate's cross-check.

    Returns
    -------
    RunTable
        ``name = "excitation"``; one row per command with the columns of
        :data:`EXCITATION_COLUMNS`: metrics, ``pe_alpha``, ``persistently_exciting``,
        ``weakest_direction`` (unit vector over the parameters) and
        ``weakest_parameter_error``. ``meta["certificates"]`` maps each finished run to its
        :class:`~mrac_analysis.certificates.ExcitationCertificate`, ``meta["commands"]`` each run
        to its command text and ``meta["parameter_names"]`` names the parameters.

    Raises
    ------
    ScenarioError
        For an invalid command (naming ``commands.<name>``) or window.
    """
    extra = validate_commands(DEFAULT_COMMANDS if commands is None else commands, key="commands")
    window = validate_pe_window(pe_window, key="pe_window", simulation=design.simulation)
    runs: dict[str, tuple[str, Design]] = {"nominal": (command_text(design), design)}
    for name, text in extra.items():
        try:
            # The whole [command] table: a tabulated command's t and interpolation go too.
            runs[name] = (text, design_with(design, {"command": {"r": text}}))
        except ScenarioError as exc:
            raise ScenarioError(f"commands.{name}: {exc}") from None

    names = design.plant.regressor_names
    # Before any run: every run's certificate is of the same size (same samples and parameters).
    limits = design.simulation.limits
    check_excitation(design.simulation.n_recorded, design.plant.n_parameters, limits)
    rows: list[dict[str, Any]] = []
    trajectories: dict[str, Any] = {}
    certificates: dict[str, ExcitationCertificate] = {}
    threshold: float | None = None
    for run, (text, variant) in runs.items():
        row, trajectory = run_design(
            variant,
            experiment="excitation",
            run=run,
            command=text,
            law=variant.law.name,
            gamma=[float(v) for v in np.diag(variant.gamma)],
            dt=variant.simulation.dt,
        )
        nan = math.nan
        row.update(
            pe_window=nan,
            pe_alpha=nan,
            persistently_exciting=None,
            weakest_direction=None,
            weakest_parameter_error=nan,
        )
        if trajectory is not None:
            certificate = excitation_certificate(
                trajectory.t,
                trajectory.phi,
                window=window,
                threshold=threshold,
                parameter_names=names,
                solver=solver,
                limits=limits,
            )
            certificates[run] = certificate
            if run == "nominal":  # the others are measured against the same window and level
                window, threshold = certificate.window, certificate.threshold
            direction = certificate.weakest_direction
            row.update(
                pe_window=certificate.window,
                pe_alpha=certificate.alpha,
                persistently_exciting=certificate.persistently_exciting,
                weakest_direction=[float(v) for v in direction],
                weakest_parameter_error=_weakest_error(direction, trajectory),
            )
            if keep_trajectories:
                trajectories[run] = trajectory
        rows.append(row)
    return RunTable(
        name="excitation",
        columns=EXCITATION_COLUMNS,
        rows=tuple(rows),
        meta={
            "certificates": certificates,
            "commands": {run: text for run, (text, _) in runs.items()},
            "parameter_names": names,
        },
        trajectories=trajectories,
    )


def _commands_option(value: Any, *, key: str, **_: Any) -> dict[str, str]:
    return validate_commands(value, key=key)


def _pe_window_option(value: Any, *, key: str, simulation: Any = None, **_: Any) -> float | None:
    return validate_pe_window(value, key=key, simulation=simulation)


class ExcitationStudy(Study):
    """Problem 5 as a study: ``[experiments.excitation] commands`` and ``pe_window``, one page.

    Each extra command has a kernel of its own (the command is compiled in).
    """

    name = "excitation"
    title = "Excitation study: other commands"
    options = (
        Option("commands", DEFAULT_COMMANDS, _commands_option),
        Option("pe_window", None, _pe_window_option),
    )
    pages = (
        Page(
            "excitation",
            title,
            "mrac_analysis.report.pages.excitation:draw",
            lesson_title="Problem 5: zero command",
        ),
    )
    summary_columns = ("pe_alpha", "persistently_exciting", "weakest_direction")

    def _designs(self, design: Design, config: ExperimentsConfig) -> list[Design]:
        designs = []
        for name, text in config.commands.items():
            try:
                designs.append(design_with(design, {"command": {"r": text}}))
            except ScenarioError as exc:
                raise ScenarioError(f"experiments.excitation.commands.{name}: {exc}") from None
        return designs

    def prepare(self, design: Design, config: ExperimentsConfig) -> None:
        self._designs(design, config)  # a command the design cannot take is bad input

    def designs(self, design: Design, config: ExperimentsConfig, prepared: Any) -> list[Design]:
        return self._designs(design, config)

    def run(self, design: Design, config: ExperimentsConfig, context: StudyContext) -> RunTable:
        if context.background is not None:  # a kernel a worker is compiling: not twice
            context.background.wait_for(self.designs(design, config, context.prepared))
        return excitation_study(design, commands=config.commands, pe_window=config.pe_window)


EXCITATION = ExcitationStudy()
"""The registered excitation study."""


def _weakest_error(direction: Any, trajectory: Trajectory) -> float:
    """The final estimate error along the least-excited regressor direction (with several
    inputs the largest over the inputs' blocks, which share the regressor)."""
    final = trajectory.estimate_error[-1]
    if trajectory.n_inputs > 1:
        return float(np.max(np.abs(final.reshape(trajectory.n_inputs, -1) @ direction)))
    return abs(float(direction @ final))
