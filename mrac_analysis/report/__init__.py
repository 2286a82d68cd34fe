"""The lesson report: figures, PDF pages and CSV/JSON tables of what the experiments computed.

This package is the only one that imports matplotlib. :func:`build_report` runs the experiments
and writes ``report.pdf``, ``trajectory.csv``, ``summary.csv`` and ``certificates.json``.
"""

from __future__ import annotations

from ..experiments.config import (
    EXPERIMENTS,
    ExperimentsConfig,
    experiments_config,
    parse_experiments,
)
from .build import REPORT_FILES, ReportResult, ReportResults, build_report, run_experiments
from .tables import SUMMARY_COLUMNS, summary_table

__all__ = [
    "EXPERIMENTS",
    "REPORT_FILES",
    "SUMMARY_COLUMNS",
    "ExperimentsConfig",
    "ReportResult",
    "ReportResults",
    "build_report",
    "experiments_config",
    "parse_experiments",
    "run_experiments",
    "summary_table",
]
