"""The margins of several laws beside the ideal loop's, and how they fall as ``Gamma`` grows:
:class:`MarginSummary`, its JSON, and each margin in words (``>=`` at the end of the range
searched). The CLI prints the table (``commands/margins.py``), the report draws it."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from ..control_process import ControlProcess
from ..design import Design
from .compute import LawMargins, margins_of
from .criterion import FailureCriterion, Resolution
from .ideal import IdealMargins, ideal_margins

__all__ = [
    "DEFAULT_GAMMA_FACTORS",
    "MarginSummary",
    "bandwidth_text",
    "delay_text",
    "gain_text",
    "margin_summary",
    "value_text",
]

DEFAULT_GAMMA_FACTORS: tuple[float, ...] = (0.25, 1.0, 4.0, 16.0)
"""The adaptation gains of the short sweep, as multiples of the scenario's ``Gamma``."""


@dataclass(frozen=True)
class MarginSummary:
    """What :func:`margin_summary` found.

    Attributes
    ----------
    scenario : str
    dt : float
    criterion : FailureCriterion
    resolution : Resolution
    laws : dict
        Law label -> its :class:`~.compute.LawMargins` at the scenario's ``Gamma``.
    ideal : IdealMargins or None
        The ideal non-adaptive loop's (None when python-control is missing: ``ideal_note``).
    gamma_factors : tuple of float
    gamma_sweep : dict
        Law label -> one :class:`LawMargins` per entry of ``gamma_factors``.
    ideal_note : str
    skipped : dict
        Law -> why it was left out (it cannot run on the design).
    """

    scenario: str
    dt: float
    criterion: FailureCriterion
    resolution: Resolution
    laws: dict[str, LawMargins]
    ideal: IdealMargins | None
    gamma_factors: tuple[float, ...]
    gamma_sweep: dict[str, list[LawMargins]]
    ideal_note: str = ""
    skipped: dict[str, str] = field(default_factory=dict)

    def with_laws(self, laws: dict[str, LawMargins]) -> MarginSummary:
        """A copy with more laws (margins at the scenario's ``Gamma`` only, no sweep)."""
        return replace(self, laws={**self.laws, **laws})

    def with_skipped(self, skipped: dict[str, str]) -> MarginSummary:
        return replace(self, skipped={**self.skipped, **skipped})

    @property
    def diverged(self) -> list[str]:
        """The laws whose nominal run diverged (no margin defined)."""
        return [label for label, found in self.laws.items() if not found.nominal_finite]

    def to_dict(self) -> dict[str, Any]:
        """``{"criterion", "resolution", "laws": {label: {"delay_margin", "gain_margin",
        "bandwidth_margin", ...}}, "ideal", "gamma_sweep", "scenario"}``."""
        return {
            "scenario": self.scenario,
            "criterion": self.criterion.to_dict(),
            "resolution": self.resolution.to_dict(self.dt),
            "laws": {label: found.to_dict() for label, found in self.laws.items()},
            "ideal": None if self.ideal is None else self.ideal.to_dict(),
            "ideal_note": self.ideal_note or None,
            "skipped": dict(self.skipped),
            "gamma_sweep": {
                "gamma_factors": list(self.gamma_factors),
                "laws": {
                    label: [_sweep_entry(found) for found in entries]
                    for label, entries in self.gamma_sweep.items()
                },
            },
        }


def value_text(value: float | None, unit: str) -> str:
    if value is None:
        return "-"
    if math.isinf(value):
        return "inf"
    return f"{value:.4g}{' ' + unit if unit else ''}"


def delay_text(found: LawMargins) -> str:
    """``0.261 s``, ``>= 10 s`` when nothing failed, ``< 0.001 s`` when one step failed."""
    boundary = found.delay
    if boundary.passed is None or (boundary.passed == 0.0 and boundary.failed is not None):
        return f"< {boundary.failed:.4g} s" if boundary.failed is not None else "-"
    prefix = "" if boundary.bounded else ">= "
    return f"{prefix}{boundary.passed:.4g} s"


def gain_text(boundary: Any, *, low: bool) -> str:
    if boundary.passed is None:
        return "-"
    if boundary.bounded:
        return f"{boundary.passed:.4g}"
    return f"<= {boundary.passed:.4g}" if low else f">= {boundary.passed:.4g}"


def bandwidth_text(found: LawMargins) -> str:
    boundary = found.bandwidth
    if boundary.passed is None:
        return f"> {boundary.failed:.4g} rad/s" if boundary.failed is not None else "-"
    prefix = "" if boundary.bounded else "<= "
    return f"{prefix}{boundary.passed:.4g} rad/s"


def _sweep_entry(found: LawMargins) -> dict[str, Any]:
    entry = found.to_dict()
    return {
        key: entry[key]
        for key in ("gamma_factor", "delay_margin", "gain_margin", "bandwidth_margin", "runs")
    }


def margin_summary(
    designs: Sequence[Design],
    criterion: FailureCriterion | None = None,
    resolution: Resolution | None = None,
    *,
    gamma_factors: Sequence[float] = DEFAULT_GAMMA_FACTORS,
    jobs: int | None = None,
    ideal: bool = True,
    control: ControlProcess | None = None,
) -> MarginSummary:
    """The margins of each design (one per law, all of one scenario) at its ``Gamma`` and at
    ``Gamma`` times each of ``gamma_factors``, and the ideal loop's (of ``designs[0]``: the
    ideal loop has no law; python-control's part of it in ``control`` when given)."""
    if not designs:
        raise ValueError("margin_summary: no designs")
    criterion = FailureCriterion() if criterion is None else criterion
    resolution = Resolution() if resolution is None else resolution
    factors = tuple(float(f) for f in gamma_factors)
    if 1.0 not in factors:
        factors = (*factors, 1.0)
    found = margins_of(designs, criterion, resolution, gamma_factors=factors, jobs=jobs)
    labels = [design.law.describe() for design in designs]
    nominal = factors.index(1.0)
    ideal_found: IdealMargins | None = None
    note = ""
    if ideal:
        try:
            ideal_found = ideal_margins(designs[0], ratio=resolution.ratio, control=control)
        except ImportError as exc:
            note = f"ideal loop: not computed ({exc})"
    shown = tuple(float(f) for f in gamma_factors)
    return MarginSummary(
        scenario=designs[0].name,
        dt=designs[0].simulation.dt,
        criterion=criterion,
        resolution=resolution,
        laws={label: entries[nominal] for label, entries in zip(labels, found, strict=True)},
        ideal=ideal_found,
        gamma_factors=shown,
        gamma_sweep={
            label: [entries[factors.index(f)] for f in shown]
            for label, entries in zip(labels, found, strict=True)
        },
        ideal_note=note,
    )
