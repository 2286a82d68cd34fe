"""The margins of adaptive laws, by bisection on simulations, laws in parallel.

For one design (:func:`design_margins`), from its nominal run (the scenario's own actuator):

- **delay margin**: the largest input delay (whole steps ``dt``) the loop tolerates;
- **gain margin** ``[lo, hi]``: the input-gain factors below and above 1 it tolerates;
- **bandwidth margin**: the lowest actuator bandwidth ``wa`` (``ua_dot = wa (u - ua)``) it
  tolerates,

each with the other two perturbations at the scenario's values, "tolerates" meaning
:class:`~.criterion.FailureCriterion` passes. :func:`margins_of` runs several designs (one per
law, or per adaptation gain) on threads: the kernel releases the GIL, so they run in parallel.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

from ..design import Design
from .criterion import FailureCriterion, Resolution
from .probe import Probe
from .search import Boundary, search_ratio, search_steps

__all__ = ["LawMargins", "design_margins", "margins_of"]


def _number(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


@dataclass(frozen=True)
class LawMargins:
    """The margins of one design (one law at one adaptation gain).

    Attributes
    ----------
    law : str
        The law with its options (``AdaptiveLaw.describe()``).
    name : str
        The law's registered name.
    gamma_factor : float
        ``Gamma`` relative to the design's.
    delay, gain_low, gain_high, bandwidth : Boundary
        What each search found: ``passed`` is the margin, ``failed`` the value one resolution
        step beyond it that failed (None: nothing failed within the range).
    nominal_peak_error : float
        The unperturbed run's peak ``||e||``, which the criterion scales.
    nominal_finite : bool
        Whether the unperturbed run stayed finite (else no margin is defined and all are None).
    runs : int
        Simulations run.
    """

    law: str
    name: str
    gamma_factor: float
    delay: Boundary
    gain_low: Boundary
    gain_high: Boundary
    bandwidth: Boundary
    nominal_peak_error: float
    nominal_finite: bool
    runs: int

    @property
    def delay_margin(self) -> float | None:
        return self.delay.passed

    @property
    def gain_margin(self) -> tuple[float | None, float | None]:
        return (self.gain_low.passed, self.gain_high.passed)

    @property
    def bandwidth_margin(self) -> float | None:
        return self.bandwidth.passed

    def to_dict(self) -> dict[str, Any]:
        """The JSON entry: the margins first, then where each search saw the loop fail."""
        return {
            "delay_margin": _number(self.delay.passed),
            "gain_margin": [_number(self.gain_low.passed), _number(self.gain_high.passed)],
            "bandwidth_margin": _number(self.bandwidth.passed),
            "fails_at": {
                "delay": _number(self.delay.failed),
                "gain": [_number(self.gain_low.failed), _number(self.gain_high.failed)],
                "bandwidth": _number(self.bandwidth.failed),
            },
            "law": self.law,
            "gamma_factor": self.gamma_factor,
            "nominal_peak_error": _number(self.nominal_peak_error),
            "nominal_finite": self.nominal_finite,
            "runs": self.runs,
        }


_NONE = Boundary(None, None, 0)


def design_margins(
    design: Design,
    criterion: FailureCriterion | None = None,
    resolution: Resolution | None = None,
    *,
    gamma_factor: float = 1.0,
    probe: Probe | None = None,
) -> LawMargins:
    """The delay, gain and bandwidth margins of ``design``'s loop (its law, ``Gamma`` times
    ``gamma_factor``) by bisection on simulations.

    Returns a :class:`LawMargins` whose margins are None when the nominal run itself diverges.
    """
    criterion = FailureCriterion() if criterion is None else criterion
    resolution = Resolution() if resolution is None else resolution
    probe = Probe(design) if probe is None else probe
    runs = [1]  # this search's own count (a probe may serve several searches at once)
    nominal = probe.run(gamma_factor=gamma_factor)
    law = design.law
    if not nominal.finite:
        return LawMargins(
            law.describe(), law.name, gamma_factor, _NONE, _NONE, _NONE, _NONE,
            nominal.peak_error, False, 1,
        )  # fmt: skip
    reference = nominal.peak_error

    def passes(**perturbation: Any) -> bool:
        runs[0] += 1
        outcome = probe.run(gamma_factor=gamma_factor, **perturbation)
        return not criterion.fails(outcome.finite, outcome.peak_error, reference)

    dt = probe.dt
    own = int(probe.base.delay_steps)
    limit = max(int(resolution.max_delay_fraction * probe.n_steps), own)
    extra = search_steps(lambda k: passes(delay_steps=own + k), limit=limit - own)
    delay = Boundary(
        None if extra.passed is None else (own + extra.passed) * dt,
        None if extra.failed is None else (own + extra.failed) * dt,
        extra.runs,
    )
    ratio = resolution.ratio
    high = search_ratio(lambda k: passes(gain=k), start=1.0, end=resolution.max_gain, ratio=ratio)
    low = search_ratio(
        lambda k: passes(gain=k), start=1.0, end=1.0 / resolution.max_gain, ratio=ratio
    )
    top = 1.0 / dt
    if math.isfinite(probe.base.bandwidth):
        top = min(top, float(probe.base.bandwidth))
    if passes(bandwidth=top):
        bandwidth = search_ratio(
            lambda w: passes(bandwidth=w), start=top, end=resolution.min_bandwidth, ratio=ratio
        )
    else:
        bandwidth = Boundary(None, top, 1)
    return LawMargins(
        law=law.describe(),
        name=law.name,
        gamma_factor=gamma_factor,
        delay=delay,
        gain_low=low,
        gain_high=high,
        bandwidth=bandwidth,
        nominal_peak_error=reference,
        nominal_finite=True,
        runs=runs[0],
    )


def margins_of(
    designs: Sequence[Design],
    criterion: FailureCriterion | None = None,
    resolution: Resolution | None = None,
    *,
    gamma_factors: Sequence[float] = (1.0,),
    jobs: int | None = None,
) -> list[list[LawMargins]]:
    """:func:`design_margins` of every design at every ``gamma_factor`` (``result[i][j]``:
    design ``i``, factor ``j``), on ``jobs`` threads (default: the machine's cores). One
    kernel per design, compiled (or loaded) once and shared by its factors."""
    import os

    probes = [Probe(design) for design in designs]
    tasks = [(i, j) for i in range(len(designs)) for j in range(len(gamma_factors))]
    workers = max(1, min(len(tasks), jobs or os.cpu_count() or 1))

    def work(task: tuple[int, int]) -> LawMargins:
        i, j = task
        return design_margins(
            designs[i], criterion, resolution, gamma_factor=gamma_factors[j], probe=probes[i]
        )

    if workers == 1:
        found = [work(task) for task in tasks]
    else:
        with ThreadPoolExecutor(max_workers=workers) as pool:
            found = list(pool.map(work, tasks))
    out: list[list[LawMargins]] = [[] for _ in designs]
    for (i, _), margins in zip(tasks, found, strict=True):
        out[i].append(margins)
    return out
