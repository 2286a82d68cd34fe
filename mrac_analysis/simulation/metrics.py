"""Run metrics: what Problem 7 and the robust-law comparison tabulate.

Peaks and integrals are accumulated by the kernel at every integration step (so decimated
records lose nothing); this module turns that vector into named quantities.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from types import ModuleType
from typing import Any

import numpy as np

from .._typing import Float1D

__all__ = ["RunMetrics", "metrics_from_kernel"]


@dataclass(frozen=True)
class RunMetrics:
    """Summary numbers of one simulation.

    Attributes
    ----------
    peak_tracking_error : float
        ``max_t ||e(t)||_2`` over every integration step.
    final_tracking_error : float
        ``||e(t_final)||_2`` (the seed programs' "final tracking-error norm").
    rms_tracking_error : float
        ``sqrt(1/T ∫ ||e||^2 dt)`` (trapezoid on every step).
    final_parameter_error : float
        ``||thetahat(t_final) - theta||_2``.
    max_theta_hat_norm : float
        ``max_t ||thetahat(t)||_2``.
    drift_rate : float
        Least-squares slope of ``||thetahat||`` over the second half of the run (per second):
        positive and persistent for parameter drift.
    peak_control : float
        ``max_t |u(t)|`` of the applied control.
    time_saturated : float
        Seconds during which the actuator limit was active.
    """

    peak_tracking_error: float
    final_tracking_error: float
    rms_tracking_error: float
    final_parameter_error: float
    max_theta_hat_norm: float
    drift_rate: float
    peak_control: float
    time_saturated: float

    def to_dict(self) -> dict[str, float]:
        """Metrics by name (floats: no deep copy, which a sweep's rows would pay per run)."""
        return {field.name: getattr(self, field.name) for field in fields(self)}

    def __str__(self) -> str:
        return "\n".join(f"{k:<24}{v:.6g}" for k, v in self.to_dict().items())


def metrics_from_kernel(
    kernel: ModuleType,
    metrics: Float1D,
    *,
    final_error: float,
    final_theta_hat: Float1D,
    theta: Float1D,
    t_final: float,
) -> RunMetrics:
    """Name the kernel's metric vector (indices ``M_*`` defined once in the kernel body)."""
    k: Any = kernel
    count = metrics[k.M_FIT_N]
    denominator = count * metrics[k.M_FIT_TT] - metrics[k.M_FIT_T] ** 2
    if count >= 2 and denominator > 0:
        slope = (
            count * metrics[k.M_FIT_TY] - metrics[k.M_FIT_T] * metrics[k.M_FIT_Y]
        ) / denominator
    else:
        slope = 0.0
    return RunMetrics(
        peak_tracking_error=float(metrics[k.M_PEAK_E]),
        final_tracking_error=float(final_error),
        rms_tracking_error=math.sqrt(max(float(metrics[k.M_INT_E2]), 0.0) / t_final),
        final_parameter_error=float(np.linalg.norm(final_theta_hat - theta)),
        max_theta_hat_norm=float(metrics[k.M_MAX_THETA]),
        drift_rate=float(slope),
        peak_control=float(metrics[k.M_PEAK_U]),
        time_saturated=float(metrics[k.M_TIME_SAT]),
    )
