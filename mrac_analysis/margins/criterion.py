"""When a perturbed run counts as failed, and how finely a margin is located.

A margin search runs the closed loop with one perturbation of the actuator path (more delay,
another input gain, a slower actuator) and asks :class:`FailureCriterion` whether the run failed:
it went non-finite, or its peak tracking error ``max_t ||x - xm||`` exceeds ``peak_factor``
times the nominal run's (the same design, unperturbed), or an absolute ``peak_error`` when one
is given. :class:`Resolution` says where the bisection stops.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ..exceptions import ScenarioError

__all__ = [
    "DEFAULT_PEAK_FACTOR",
    "DEFAULT_RATIO",
    "FailureCriterion",
    "Resolution",
]

DEFAULT_PEAK_FACTOR = 2.0
"""A run fails when its peak ``||e||`` exceeds this multiple of the nominal run's. The lesson's
nominal peak is its initial error (about 0.87): a loop that loses its margin either diverges
(non-finite, far beyond any factor) or oscillates with a growing error; twice the nominal peak
separates the two in every law of the lesson with a clear gap (see docs/laws.md)."""

DEFAULT_RATIO = 1.02
"""Gain and bandwidth margins are bisected geometrically until the failing value is within 2 %
of the passing one."""


@dataclass(frozen=True)
class FailureCriterion:
    """A run fails when it is non-finite or its peak ``||e||`` is above the threshold.

    Attributes
    ----------
    peak_factor : float
        The threshold as a multiple of the nominal run's peak ``||e||`` (> 1).
    peak_error : float or None
        An absolute threshold instead (> 0), the same for every law.
    """

    peak_factor: float = DEFAULT_PEAK_FACTOR
    peak_error: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.peak_factor) and self.peak_factor > 1.0):
            raise ScenarioError(
                f"peak_factor: must be a finite number > 1 (the nominal run must pass), got "
                f"{self.peak_factor!r}"
            )
        if self.peak_error is not None and not (
            math.isfinite(self.peak_error) and self.peak_error > 0
        ):
            raise ScenarioError(f"peak_error: must be a finite number > 0, got {self.peak_error!r}")

    def threshold(self, nominal_peak: float) -> float:
        """The peak ``||e||`` above which a run fails, given the nominal run's."""
        if self.peak_error is not None:
            return float(self.peak_error)
        return self.peak_factor * nominal_peak

    def fails(self, finite: bool, peak: float, nominal_peak: float) -> bool:
        """Whether a run with this outcome failed."""
        return not finite or not math.isfinite(peak) or peak > self.threshold(nominal_peak)

    def describe(self) -> str:
        """The criterion in words."""
        limit = (
            f"{self.peak_error:g}"
            if self.peak_error is not None
            else f"{self.peak_factor:g} x the nominal run's"
        )
        return f"a run fails when it goes non-finite or its peak ||e|| exceeds {limit}"

    def to_dict(self) -> dict[str, Any]:
        return {
            "description": self.describe(),
            "peak_factor": None if self.peak_error is not None else self.peak_factor,
            "peak_error": self.peak_error,
        }


@dataclass(frozen=True)
class Resolution:
    """Where the bisection stops and how far it looks.

    Attributes
    ----------
    ratio : float
        Gain and bandwidth: the failing value is within this factor of the passing one (> 1).
        The delay is bisected over whole integration steps, to one step ``dt``.
    max_gain : float
        The input gain is searched in ``[1 / max_gain, max_gain]``.
    min_bandwidth : float
        The lowest bandwidth tried (rad/s); the highest is ``1 / dt`` (RK4 integrates the lag
        accurately there).
    max_delay_fraction : float
        The longest delay tried, as a fraction of ``t_final``.
    """

    ratio: float = DEFAULT_RATIO
    max_gain: float = 1000.0
    min_bandwidth: float = 1e-3
    max_delay_fraction: float = 0.5

    def __post_init__(self) -> None:
        if not (math.isfinite(self.ratio) and 1.0 < self.ratio <= 2.0):
            raise ScenarioError(f"ratio: must be a number in (1, 2], got {self.ratio!r}")
        if not (math.isfinite(self.max_gain) and self.max_gain > 1.0):
            raise ScenarioError(f"max_gain: must be a finite number > 1, got {self.max_gain!r}")
        if not (math.isfinite(self.min_bandwidth) and self.min_bandwidth > 0):
            raise ScenarioError(
                f"min_bandwidth: must be a finite number > 0, got {self.min_bandwidth!r}"
            )
        if not 0 < self.max_delay_fraction <= 1:
            raise ScenarioError(
                f"max_delay_fraction: must be in (0, 1], got {self.max_delay_fraction!r}"
            )

    def describe(self, dt: float) -> str:
        return (
            f"delay to one step dt = {dt:g} s; gain and bandwidth to a factor {self.ratio:g} "
            f"between the passing and the failing value"
        )

    def to_dict(self, dt: float) -> dict[str, Any]:
        return {
            "description": self.describe(dt),
            "delay_s": dt,
            "gain_ratio": self.ratio,
            "bandwidth_ratio": self.ratio,
            "gain_range": [1.0 / self.max_gain, self.max_gain],
            "bandwidth_range_rad_s": [self.min_bandwidth, 1.0 / dt],
            "max_delay_fraction_of_t_final": self.max_delay_fraction,
        }
