"""Robustness margins of the adaptive laws: how much input delay, input-gain error and actuator
lag each tolerates, by bisection on simulations, beside the ideal non-adaptive loop's margins.

- :mod:`.criterion`: when a perturbed run fails (:class:`FailureCriterion`) and how finely a
  margin is located (:class:`Resolution`);
- :mod:`.search`: the bisections (:class:`Boundary`);
- :mod:`.probe`: one design's kernel with the actuator path compiled in (:class:`Probe`);
- :mod:`.compute`: one design's margins (:func:`design_margins`), several in parallel;
- :mod:`.ideal`: the ideal loop's margins from python-control (:func:`ideal_margins`);
- :mod:`.summary`: several laws, the ideal loop and a ``Gamma`` sweep (:func:`margin_summary`).

The laws of a scenario are resolved (names, options) by
:func:`mrac_analysis.experiments.margins.margin_comparison`, which the CLI and the report use.
"""

from .compute import LawMargins, design_margins, margins_of
from .criterion import DEFAULT_PEAK_FACTOR, DEFAULT_RATIO, FailureCriterion, Resolution
from .ideal import IdealMargins, ideal_margins, input_loop
from .probe import Outcome, Probe, actuator_design
from .search import Boundary, search_ratio, search_steps
from .summary import DEFAULT_GAMMA_FACTORS, MarginSummary, margin_summary

__all__ = [
    "DEFAULT_GAMMA_FACTORS",
    "DEFAULT_PEAK_FACTOR",
    "DEFAULT_RATIO",
    "Boundary",
    "FailureCriterion",
    "IdealMargins",
    "LawMargins",
    "MarginSummary",
    "Outcome",
    "Probe",
    "Resolution",
    "actuator_design",
    "design_margins",
    "ideal_margins",
    "input_loop",
    "margin_summary",
    "margins_of",
    "search_ratio",
    "search_steps",
]
