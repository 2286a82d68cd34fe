"""``summary.csv``: one row per run of every experiment, under one column order."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from ..experiments.registry import registered_studies
from ..experiments.table import RunTable

__all__ = ["SUMMARY_COLUMNS", "summary_columns", "summary_table"]

SUMMARY_COLUMNS: tuple[str, ...] = (
    "experiment",
    "run",
    "law",
    "gamma",
    "dt",
    "peak_tracking_error",
    "final_tracking_error",
    "rms_tracking_error",
    "final_parameter_error",
    "pe_alpha",
    "peak_control",
    "max_theta_hat_norm",
    "drift_rate",
    "status",
    "scenario",
    "command",
    "method",
    "sample_period",
    "error_vs_reference",
    "time_saturated",
    "persistently_exciting",
    "weakest_direction",
)
"""The file's columns: the issue's (``experiment`` ... ``status``), the report's labels
(``scenario``, ``command``, ``method``) and those the built-in studies add, in the order the file
has always had them. Columns a newly registered study adds follow (:func:`summary_columns`).

A cell a study does not define is empty; ``nan`` means defined but not a number (a failed run's
metrics).
"""


def summary_columns() -> tuple[str, ...]:
    """:data:`SUMMARY_COLUMNS`, then the ``summary_columns`` of the registered studies that are
    not among them, in registry order."""
    added = (column for study in registered_studies() for column in study.summary_columns)
    return tuple(dict.fromkeys((*SUMMARY_COLUMNS, *added)))


def summary_table(
    experiments: Sequence[tuple[str, RunTable]],
    *,
    defaults: Mapping[str, Mapping[str, Any]] | None = None,
) -> RunTable:
    """Stack the rows of every experiment under :func:`summary_columns`.

    Parameters
    ----------
    experiments : sequence of (str, RunTable)
        ``(experiment name, table)`` in report order. A row's own ``experiment`` value wins over
        the name.
    defaults : mapping, optional
        Per experiment, values for columns its rows lack (e.g. the ``scenario`` a study ran on,
        or ``law``/``gamma`` of its design); a row's own values always win.

    Returns
    -------
    RunTable
        ``name = "summary"``.
    """
    columns = summary_columns()
    rows: list[dict[str, Any]] = []
    for name, table in experiments:
        fill = dict((defaults or {}).get(name, {}))
        for row in table.rows:
            out: dict[str, Any] = {"experiment": name, **fill}
            out.update({k: v for k, v in row.items() if k in columns})
            rows.append(out)
    return RunTable(name="summary", columns=columns, rows=tuple(rows))
