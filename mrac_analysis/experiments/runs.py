"""One run of a design as a table row: metrics, or the reason it failed. Shared by every study
and by sweeps, so a non-finite run is a row with its status, never the end of a study."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..design import Design
from ..scenario_direct import input_gamma
from ..simulation import Trajectory
from ..simulation.run import nonfinite_error, run_metrics, run_raw, trajectory_from_raw

__all__ = [
    "METRIC_COLUMNS",
    "RUN_COLUMNS",
    "command_text",
    "design_labels",
    "run_design",
    "run_row",
]

METRIC_COLUMNS: tuple[str, ...] = (
    "peak_tracking_error",
    "final_tracking_error",
    "rms_tracking_error",
    "final_parameter_error",
    "max_theta_hat_norm",
    "drift_rate",
    "peak_control",
    "time_saturated",
)
"""Metric columns of every run row (the fields of :class:`~mrac_analysis.simulation.RunMetrics`)."""

RUN_COLUMNS: tuple[str, ...] = (
    "experiment",
    "run",
    "law",
    "gamma",
    "dt",
    *METRIC_COLUMNS,
    "status",
)
"""Columns of a study whose runs differ in the law or the gain (the gain sweep, the variants)."""


def run_design(design: Design, **labels: Any) -> tuple[dict[str, Any], Trajectory | None]:
    """Simulate ``design``; return ``labels`` plus metrics and ``status``, and the trajectory.

    ``status`` is ``"ok"`` or ``"non-finite at t=... (signal)"``; for a failed run the metrics
    are NaN and the trajectory is None.
    """
    raw = run_raw(design)
    row: dict[str, Any] = dict(labels)
    if raw.ok:
        row.update(run_metrics(design, raw).to_dict())
        row["status"] = "ok"
        return row, trajectory_from_raw(design, raw)
    error = nonfinite_error(design, raw)
    row.update({c: float("nan") for c in METRIC_COLUMNS})
    row["status"] = f"non-finite at t={error.time:.6g} ({error.signal})"
    return row, None


def run_row(design: Design, **labels: Any) -> dict[str, Any]:
    """The row of :func:`run_design` alone."""
    return run_design(design, **labels)[0]


def command_text(design: Design) -> str:
    """The command ``r(t)`` as the scenario wrote it (else as the design holds it); a tabulated
    command as one line (its points, its interpolation)."""
    if design.reference.table is not None:
        return design.reference.table.describe()
    raw = design.document.get("command", {}).get("r")
    return str(raw) if raw is not None else str(design.reference.command)


def design_labels(design: Design) -> dict[str, Any]:
    """Summary cells a study's rows may leave out, when they are the design's own settings."""
    return {
        "scenario": design.name,
        "law": design.law.name,
        "gamma": [float(v) for v in np.diag(input_gamma(design.plant, design.gamma))],
        "dt": design.simulation.dt,
        "command": command_text(design),
        "method": design.simulation.method,
    }
