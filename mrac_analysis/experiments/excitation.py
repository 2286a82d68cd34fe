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
from typing import Any

import numpy as np

from ..certificates.excitation import ExcitationCertificate, excitation_certificate
from ..design import Design
from ..exceptions import ScenarioError
from ..limits import check_excitation
from ..scenario import design_with
from .config import DEFAULT_COMMANDS, validate_commands, validate_pe_window
from .runs import METRIC_COLUMNS, run_design
from .table import RunTable

__all__ = [
    "EXCITATION_COLUMNS",
    "excitation_study",
]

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


def _command_text(design: Design) -> str:
    raw = design.document.get("command", {}).get("r")
    return str(raw) if raw is not None else str(design.reference.command)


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
        PE window length ``T`` in seconds; default chosen automatically per run (see
        :func:`~mrac_analysis.certificates.excitation_certificate`).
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
    runs: dict[str, tuple[str, Design]] = {"nominal": (_command_text(design), design)}
    for name, text in extra.items():
        try:
            runs[name] = (text, design_with(design, {"command.r": text}))
        except ScenarioError as exc:
            raise ScenarioError(f"commands.{name}: {exc}") from None

    names = design.plant.parameter_names
    # Before any run: every run's certificate is of the same size (same samples and parameters).
    limits = design.simulation.limits
    check_excitation(design.simulation.n_recorded, design.plant.n_parameters, limits)
    rows: list[dict[str, Any]] = []
    trajectories: dict[str, Any] = {}
    certificates: dict[str, ExcitationCertificate] = {}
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
                parameter_names=names,
                solver=solver,
                limits=limits,
            )
            certificates[run] = certificate
            direction = certificate.weakest_direction
            row.update(
                pe_window=certificate.window,
                pe_alpha=certificate.alpha,
                persistently_exciting=certificate.persistently_exciting,
                weakest_direction=[float(v) for v in direction],
                weakest_parameter_error=abs(float(direction @ trajectory.theta_tilde[-1])),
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
