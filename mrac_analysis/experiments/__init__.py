"""Experiments: plain functions from design(s) to :class:`RunTable` results.

Each study lives in its own module; the report only renders what these return. The scenario's
``[experiments]`` table is validated by :mod:`.config` when the scenario loads. Names here are
imported on first use (PEP 562), so that loading a scenario, which checks that table, does not
import the studies (scipy, the certificates).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .excitation import excitation_study
    from .gain_sweep import gain_sweep
    from .runs import METRIC_COLUMNS, run_design, run_row
    from .sample_period import sample_period_study
    from .table import RunTable
    from .variants import variant_comparison

_EXPORTS = {
    "METRIC_COLUMNS": "runs",
    "RunTable": "table",
    "excitation_study": "excitation",
    "gain_sweep": "gain_sweep",
    "run_design": "runs",
    "run_row": "runs",
    "sample_period_study": "sample_period",
    "variant_comparison": "variants",
}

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


def __getattr__(name: str) -> Any:
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
