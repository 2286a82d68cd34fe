"""The margins of the ideal non-adaptive loop: the reference line the adaptive loops are
compared with.

The ideal loop is the controller with its ideal gains and exact cancellation (``thetahat =
theta``: every matched term cancelled), which leaves the known linear part: ``x' = A x + B Lambda
u`` with ``u = Kx*^T x + Kr* r``. Broken at the input it is ``L(s) = -Kx*^T (sI - A)^-1 B
Lambda`` (one input; with several, each loop broken in turn with the others closed), and
python-control's ``stability_margins`` gives its phase margin ``PM`` at the gain crossover
``wc``: the delay margin is ``PM / wc``. The gain margin ``[lo, hi]`` is the interval of
input-gain factors around 1 (every input scaled at once) for which ``A + k B Lambda Kx*^T``
stays Hurwitz, and the bandwidth margin the lowest ``wa`` of the lag ``wa / (s + wa)`` at every
input that keeps the augmented loop Hurwitz: both by bisection on the eigenvalues, to the
searches' ratio (a linear system: the same boundaries the simulations look for, without them).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np

from .._optional import optional_import
from .._typing import Float2D
from ..control_process import ControlProcess, stability_margins_here
from ..design import Design
from ..stepsize import rk4_growth
from .search import search_ratio

__all__ = ["IdealMargins", "ideal_margins", "input_loop"]

FEATURE = "the ideal loop's margins"
"""What the ImportError names when python-control is missing."""


@dataclass(frozen=True)
class IdealMargins:
    """The ideal loop's margins (inf: none within reach; the loop is stable at every value).

    Attributes
    ----------
    delay_margin : float
        Seconds (``PM / wc``; the smallest over the inputs' loops).
    gain_margin : tuple of float
        ``(lo, hi)`` input-gain factors (``0`` / ``inf`` when unbounded).
    bandwidth_margin : float
        The lowest actuator bandwidth (rad/s) the loop tolerates (0: every bandwidth).
    phase_margin_deg, crossover : float
        The phase margin (degrees) and the gain crossover (rad/s) the delay margin comes from.
    step_gain_limit : float
        The input gain above which RK4 at the scenario's ``dt`` can no longer integrate the
        ideal loop (an eigenvalue of ``(A + k B Kx*^T) dt`` leaves its stability region): where
        a simulated upper gain margin near it ends, the integrator failed, not the loop.
    """

    delay_margin: float
    gain_margin: tuple[float, float]
    bandwidth_margin: float
    phase_margin_deg: float
    crossover: float
    step_gain_limit: float = math.inf

    def to_dict(self) -> dict[str, Any]:
        def number(value: float) -> float | None:
            return float(value) if math.isfinite(value) else None

        return {
            "delay_margin": number(self.delay_margin),
            "gain_margin": [number(self.gain_margin[0]), number(self.gain_margin[1])],
            "bandwidth_margin": float(self.bandwidth_margin),
            "phase_margin_deg": number(self.phase_margin_deg),
            "crossover_rad_s": number(self.crossover),
            "step_gain_limit": number(self.step_gain_limit),
            "method": "python-control stability_margins of L(s) = -Kx*^T (sI - A)^-1 B Lambda",
        }


def _matrices(design: Design) -> tuple[Float2D, Float2D, Float2D]:
    """``A``, ``B Lambda`` (n x m) and ``Kx*`` (n x m) of the ideal loop, with ``A = Am - B
    Lambda Kx*^T``: the matching condition, so the ideal loop closes on ``Am`` exactly (the
    plant's linear part once every matched term is cancelled)."""
    plant = design.plant
    n, m = plant.n_states, plant.n_inputs
    B = np.asarray(plant.input_column, dtype=float).reshape(n, m)
    kx = np.asarray(design.gains.kx, dtype=float).reshape(n, m)
    A = np.asarray(design.reference.Am, dtype=float) - B @ kx.T
    return A, B, kx


def _hurwitz(matrix: Float2D) -> bool:
    return bool(np.all(np.linalg.eigvals(matrix).real < 0))


def input_loop(design: Design, channel: int = 0) -> Any:
    """``L(s)`` of the ideal loop broken at input ``channel`` (the others closed) as a
    python-control state-space system (negative-feedback convention: ``1 + L`` closes it)."""
    control = optional_import("control", feature=FEATURE)
    return control.ss(*_loop_matrices(design, channel))


def _loop_matrices(design: Design, channel: int) -> tuple[Float2D, Float2D, Float2D, Float2D]:
    """``A, B, C, D`` of :func:`input_loop`."""
    A, B, kx = _matrices(design)
    closed = A.copy()
    for j in range(B.shape[1]):
        if j != channel:
            closed = closed + np.outer(B[:, j], kx[:, j])
    return closed, B[:, [channel]], -kx[:, [channel]].T, np.zeros((1, 1))


def _edge(stable: Callable[[float], bool], start: float, end: float, ratio: float) -> float:
    """The passing side of the boundary between ``start`` (stable) and ``end`` (``end`` itself
    when stable all the way)."""
    found = search_ratio(stable, start=start, end=end, ratio=ratio)
    return found.passed if found.failed is not None else end  # type: ignore[return-value]


def ideal_margins(
    design: Design,
    *,
    ratio: float = 1.02,
    max_gain: float = 1e6,
    control: ControlProcess | None = None,
) -> IdealMargins:
    """The margins of ``design``'s ideal loop (see the module docstring). The gain interval and
    the bandwidth are located on the eigenvalues, to ``ratio``, within ``[1/max_gain,
    max_gain]`` and ``[1e-9, 1/dt]`` rad/s; an end reached stable is reported as 0 or inf.
    ``stability_margins`` is computed in ``control`` when given (the report's worker process,
    the same numbers), else here."""
    if control is None:
        optional_import("control", feature=FEATURE)  # before any work, with the install command
        stability_margins: Callable[..., tuple[float, ...]] = stability_margins_here
    else:
        stability_margins = partial(control.stability_margins, feature=FEATURE)
    A, B, kx = _matrices(design)
    m = B.shape[1]
    if not _hurwitz(A + B @ kx.T):
        raise ArithmeticError(f"{design.name}: the ideal loop A + B Kx*^T is not Hurwitz")
    delays, pms, wcs = [], [], []
    for channel in range(m):
        _, pm, _, _, wc, _ = stability_margins(*_loop_matrices(design, channel))
        finite = math.isfinite(pm) and math.isfinite(wc) and wc > 0
        delays.append(math.radians(pm) / wc if finite else math.inf)
        pms.append(pm)
        wcs.append(wc)
    worst = int(np.argmin(delays))

    def gain_stable(k: float) -> bool:
        return _hurwitz(A + k * (B @ kx.T))

    def lag_stable(wa: float) -> bool:  # [x; ua]: x' = A x + B ua, ua' = wa (Kx*^T x - ua)
        return _hurwitz(np.block([[A, B], [wa * kx.T, -wa * np.eye(m)]]))

    dt = design.simulation.dt

    def step_stable(k: float) -> bool:
        return bool(np.all(np.abs(rk4_growth(np.linalg.eigvals(A + k * (B @ kx.T)) * dt)) <= 1))

    step = _edge(step_stable, 1.0, max_gain, ratio) if step_stable(1.0) else 1.0
    lo = _edge(gain_stable, 1.0, 1.0 / max_gain, ratio)
    hi = _edge(gain_stable, 1.0, max_gain, ratio)
    top = 1.0 / design.simulation.dt
    bandwidth = math.inf if not lag_stable(top) else _edge(lag_stable, top, 1e-9, ratio)
    return IdealMargins(
        delay_margin=delays[worst],
        gain_margin=(0.0 if lo == 1.0 / max_gain else lo, math.inf if hi == max_gain else hi),
        bandwidth_margin=0.0 if bandwidth == 1e-9 else bandwidth,
        phase_margin_deg=pms[worst],
        crossover=wcs[worst],
        step_gain_limit=math.inf if step == max_gain else step,
    )
