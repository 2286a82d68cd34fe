"""The lesson report: figures, PDF pages and CSV/JSON tables of what the experiments computed.

This package is the only one that imports matplotlib. :func:`build_report` runs the experiments
and writes ``report.pdf``, ``trajectory.csv``, ``summary.csv`` and ``certificates.json``; the
pages are those of the registered studies (:mod:`mrac_analysis.experiments.registry`).
"""

from __future__ import annotations

from ..experiments.config import experiments_config, parse_experiments
from ..experiments.registry import ExperimentsConfig, study_names
from .build import REPORT_FILES, ReportResult, build_report
from .results import ReportResults, run_experiments
from .tables import SUMMARY_COLUMNS, summary_columns, summary_table

__all__ = [
    "REPORT_FILES",
    "SUMMARY_COLUMNS",
    "ExperimentsConfig",
    "ReportResult",
    "ReportResults",
    "build_report",
    "experiments_config",
    "parse_experiments",
    "run_experiments",
    "study_names",
    "summary_columns",
    "summary_table",
]
