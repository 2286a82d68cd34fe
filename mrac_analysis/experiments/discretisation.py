"""Step sizes and orders of convergence: the numerics of the sample-period study.

The comparison grid of several steps, observed and fitted orders of convergence, and the
zero-order-hold stability limit of the nominal loop (lesson section 8.1), apart from the study
that runs the simulations (:mod:`mrac_analysis.experiments.sample_period`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from fractions import Fraction
from typing import Any

import numpy as np
import scipy.linalg

from ..design import Design
from ..exceptions import ScenarioError
from ..validation import as_number, describe

__all__ = ["common_step", "fitted_order", "nominal_zoh_limit", "observed_order", "step_list"]


def step_list(values: Any, *, key: str) -> list[float]:
    if isinstance(values, (str, bytes)) or not isinstance(values, Sequence):
        raise ScenarioError(f"{key}: expected a list of step sizes, got {describe(values)}")
    if not values:
        raise ScenarioError(f"{key}: must list at least one step size")
    out = [as_number(v, key=f"{key}[{i}]", positive=True) for i, v in enumerate(values)]
    if len(set(out)) != len(out):
        raise ScenarioError(f"{key}: lists a step size twice: {out}")
    return sorted(out, reverse=True)


def _fraction(value: float, *, key: str) -> Fraction:
    frac = Fraction(value).limit_denominator(10**9)
    if abs(float(frac) - value) > 1e-12 * value:
        raise ScenarioError(
            f"{key}: {value!r} is not a ratio of integers below 1e9; use decimal step sizes "
            "such as 1e-3 or 5e-4 so the runs share a time grid"
        )
    return frac


def common_step(steps: Sequence[float], *, key: str) -> float:
    """The smallest time that is a whole number of every step: the comparison grid."""
    fractions = [_fraction(h, key=key) for h in steps]
    numerator = math.lcm(*(f.numerator for f in fractions))
    denominator = math.gcd(*(f.denominator for f in fractions))
    return float(Fraction(numerator, denominator))


def observed_order(coarse: tuple[float, float], fine: tuple[float, float]) -> float:
    """``log(err_c / err_f) / log(h_c / h_f)``; NaN unless both errors are finite and positive."""
    (h_c, e_c), (h_f, e_f) = coarse, fine
    if not (e_c > 0 and e_f > 0 and math.isfinite(e_c) and math.isfinite(e_f)):
        return float("nan")
    return math.log(e_c / e_f) / math.log(h_c / h_f)


def fitted_order(points: Sequence[tuple[float, float]]) -> float | None:
    """Least-squares slope of ``log(error)`` against ``log(step)``; None for fewer than 2 points."""
    if len(points) < 2:
        return None
    steps, errors = zip(*points, strict=True)
    slope = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    return float(slope)


def nominal_zoh_limit(design: Design, *, up_to: float, resolution: float = 1e-3) -> float | None:
    """Smallest sample period at which the nominal loop under zero-order hold loses stability.

    The nominal loop is the plant's linear part with the ideal feedback, ``xdot = A x + b u``,
    ``u = kx^T x`` held over each period: ``x_{k+1} = (e^{A Ts} + int_0^Ts e^{A s} ds b kx^T) x_k``.
    Its spectral radius reaching 1 is a necessary-condition estimate of where the sampled
    adaptive loop diverges (it ignores the regressor terms and the estimator); the continuous proof
    only needs ``Am = A + b kx^T`` Hurwitz. Returns None when the radius stays below 1 up to
    ``up_to``; the limit is located to ``resolution`` relative.
    """
    A = design.plant.A
    n = A.shape[0]
    # B Lambda in the direct form (the true plant), n x m; u = Kx*^T x (kx* for one input).
    b = design.plant.input_column.reshape(n, -1)
    m = b.shape[1]
    kx = design.gains.kx.reshape(n, m).T
    block = np.zeros((n + m, n + m))
    block[:n, :n] = A
    block[:n, n:] = b

    def radius(ts: float) -> float:
        flow = scipy.linalg.expm(block * ts)
        closed = flow[:n, :n] + flow[:n, n:] @ kx
        return float(np.max(np.abs(np.linalg.eigvals(closed))))

    # Scan geometrically (the radius is not monotone: it can dip to 0, dead-beat, then grow).
    # One stacked expm and eigvals over the grid: scipy and LAPACK treat each matrix of a stack
    # exactly as a single call would (the same radii to the bit), without 400 calls' overhead.
    grid = np.geomspace(up_to * 1e-3, up_to, 400)
    flows = scipy.linalg.expm(block[np.newaxis] * grid[:, np.newaxis, np.newaxis])
    closed_loops = flows[:, :n, :n] + flows[:, :n, n:] @ kx
    radii = np.max(np.abs(np.linalg.eigvals(closed_loops)), axis=1)
    unstable = np.flatnonzero(radii >= 1.0)
    if unstable.size == 0:
        return None
    index = int(unstable[0])
    high = float(grid[index])
    low = float(grid[index - 1]) if index > 0 else 0.0
    while high - low > resolution * high:
        mid = 0.5 * (low + high)
        if radius(mid) >= 1.0:
            high = mid
        else:
            low = mid
    return high
