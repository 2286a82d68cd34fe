"""Experiments: plain functions from design(s) to :class:`RunTable` results.

Each study lives in its own module; the report only renders what these return. The scenario's
``[experiments]`` table is validated by :mod:`.config` when a scenario that has one loads.
"""

from __future__ import annotations

from .excitation import excitation_study
from .gain_sweep import gain_sweep
from .runs import METRIC_COLUMNS, run_design, run_row
from .sample_period import sample_period_study
from .table import RunTable
from .variants import variant_comparison

__all__ = [
    "METRIC_COLUMNS",
    "RunTable",
    "excitation_study",
    "gain_sweep",
    "run_design",
    "run_row",
    "sample_period_study",
    "variant_comparison",
]
