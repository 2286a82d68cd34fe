"""Experiments: studies from design(s) to :class:`RunTable` results, held in a registry.

Each study lives in its own module and declares itself (:mod:`.registry`): its ``[experiments]``
options, the designs to precompile, its run, report pages and summary columns. The report and
the ``[experiments]`` schema (:mod:`.config`) iterate over the registry, in the order the studies
are registered below; a plug-in study is one more :func:`register_study` call.
"""

from __future__ import annotations

from .companion import COMPANION
from .concurrent import CONCURRENT
from .excitation import EXCITATION, excitation_study
from .gain_sweep import GAIN_SWEEP, gain_sweep
from .margins import MARGINS
from .nominal import NOMINAL
from .registry import Study, register_study, registered_studies
from .runs import METRIC_COLUMNS, run_design, run_row
from .sample_period import SAMPLE_PERIOD, sample_period_study
from .table import RunTable
from .variants import VARIANTS, variant_comparison

__all__ = [
    "METRIC_COLUMNS",
    "RunTable",
    "Study",
    "excitation_study",
    "gain_sweep",
    "register_study",
    "registered_studies",
    "run_design",
    "run_row",
    "sample_period_study",
    "variant_comparison",
]

# The built-in studies, in report order (a new built-in study is one more entry here).
for _study in (
    NOMINAL,
    GAIN_SWEEP,
    EXCITATION,
    SAMPLE_PERIOD,
    VARIANTS,
    COMPANION,
    CONCURRENT,
    MARGINS,
):
    register_study(_study)
del _study
