"""Page 5, tracking against parameter convergence (lesson section 6): ``||e||``,
``||thetatilde||`` and ``|thetatilde^T phi|`` of the nominal run, the PE level of its windows on
the same time axis, and a sentence that claims convergence only where the run shows it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.figure import Figure

from ..style import COLORS, FAILED, FONT
from ..style import axes as _axes
from ..style import new_page as _page
from ..style import outside_legend as _outside_legend
from ..style import positive as _positive
from ..style import wrap as _wrap

if TYPE_CHECKING:
    from ...certificates.excitation import ExcitationCertificate
    from ...simulation import Trajectory

__all__ = [
    "CONVERGED_FRACTION",
    "convergence_page",
    "convergence_sentence",
    "estimates_converged",
    "regressor_residual",
]


def _change(start: float, end: float) -> str:
    """``"from a to b, 5.85 times smaller"`` or ``"... 6.6 times larger"``."""
    text = f"from {start:.3g} to {end:.3g}"
    if end > 0 and start > end:
        return f"{text}, {start / end:.3g} times smaller"
    if end > start > 0:
        return f"{text}, {end / start:.3g} times larger"
    return text


CONVERGED_FRACTION = 0.1
"""The page says the estimates converge only when the run shows it: the parameter error ends
below this fraction of its start (else it says how far it fell, a softer claim)."""


def estimates_converged(trajectory: Trajectory) -> bool:
    """Whether the run shows the estimates converging: ``||thetatilde(T)||`` at most
    :data:`CONVERGED_FRACTION` of ``||thetatilde(0)||`` (and not zero at the start)."""
    th = trajectory.parameter_error_norm
    return bool(th[0] > 0 and th[-1] <= CONVERGED_FRACTION * th[0])


def regressor_residual(trajectory: Trajectory) -> Any:
    """``thetatilde(t)^T phi(x(t))`` along the run: the part of the parameter error the plant
    sees, which the lesson's proof drives to zero with or without persistent excitation. With
    several inputs the norm over inputs of ``w~_c^T omega``."""
    m = trajectory.n_inputs
    if m > 1:
        error = trajectory.estimate_error.reshape(len(trajectory.t), m, -1)
        return np.linalg.norm(np.einsum("icj,ij->ic", error, trajectory.phi), axis=1)
    return np.einsum("ij,ij->i", trajectory.estimate_error, trajectory.phi)


def convergence_sentence(
    trajectory: Trajectory,
    excitation: ExcitationCertificate,
    zero_row: Mapping[str, Any] | None = None,
) -> str:
    """What page 5 shows, in words, from the numbers (lesson section 6)."""
    e = trajectory.tracking_error_norm
    th = trajectory.parameter_error_norm
    horizon = trajectory.t[-1] - trajectory.t[0]
    e_peak, e_end, th_start, th_end = float(e.max()), float(e[-1]), float(th[0]), float(th[-1])
    e_drop = e_peak / e_end if e_end > 0 else math.inf
    th_drop = th_start / th_end if th_end > 0 else math.inf
    residual = np.abs(regressor_residual(trajectory))
    text = (
        f"Over {horizon:g} s the tracking error ||e|| goes {_change(e_peak, e_end)} (from its "
        f"peak), the parameter error ||thetatilde|| {_change(th_start, th_end)}, and the part "
        f"of it the plant sees, |thetatilde^T phi(x)|, ends at {float(residual[-1]):.3g} "
        f"(peak {float(residual.max()):.3g}). "
    )
    level = (
        f"lambda_min(W) >= alpha = {excitation.alpha:.3g} over every window of "
        f"T = {excitation.window:.3g} s"
    )
    converged = estimates_converged(trajectory)
    if excitation.persistently_exciting and converged:
        text += f"The regressor is persistently exciting along this run ({level}) and the "
        text += (
            "estimates converge (||thetatilde|| ends below "
            f"{CONVERGED_FRACTION:.0%} of its start), but more slowly than the tracking error: "
            "good tracking alone does not show that the parameters are right."
            if e_drop > th_drop
            else "estimates converge as fast as the tracking error."
        )
    elif excitation.persistently_exciting and th_drop > 1:
        text += (
            f"The regressor is persistently exciting along this run ({level}), so the estimates "
            f"should converge, but this run does not show it: ||thetatilde|| is still "
            f"{th_end / th_start:.0%} of its start after {horizon:g} s (converged would be "
            f"below {CONVERGED_FRACTION:.0%}), while ||e|| fell {e_drop:.3g} times: good "
            "tracking alone does not show that the parameters are right."
        )
    elif excitation.persistently_exciting:
        text += (
            f"The regressor passes the persistent-excitation test ({level}), yet the parameter "
            "error did not decrease: parameter convergence also needs the plant to be exactly "
            "theta^T phi (no disturbance or residual, lesson section 6.1)."
        )
    else:
        text += (
            f"The regressor is not persistently exciting (alpha = {excitation.alpha:.3g}, "
            f"threshold {excitation.threshold:.3g}): e -> 0 is guaranteed, thetatilde -> 0 is not."
        )
    if zero_row is not None and zero_row.get("status") == "ok":
        text += (
            f" With the zero command (excitation study) ||e|| ends at "
            f"{zero_row['final_tracking_error']:.3g} and ||thetatilde|| at "
            f"{zero_row['final_parameter_error']:.3g}; its regressor is "
            + (
                "persistently exciting"
                if zero_row.get("persistently_exciting")
                else "not persistently exciting"
            )
            + f" (alpha = {zero_row['pe_alpha']:.3g})."
        )
    return text


def convergence_page(
    trajectory: Trajectory,
    excitation: ExcitationCertificate,
    zero_row: Mapping[str, Any] | None = None,
    *,
    ran: str = "",
) -> Figure:
    """Page 5: ``||e||``, ``||thetatilde||`` and ``|thetatilde^T phi|`` together, and the PE
    level per window on the same time axis."""
    fig = _page(
        "convergence",
        "the lesson's section 6 in one picture: e -> 0 and thetatilde^T phi -> 0 do not need PE, "
        "thetatilde -> 0 does",
        ran=ran,
    )
    grid = fig.add_gridspec(
        3, 1, left=0.07, right=0.78, top=0.87, bottom=0.30, hspace=0.62, height_ratios=(3, 2, 2)
    )
    t = trajectory.t
    ax = fig.add_subplot(grid[0])
    ax.plot(
        t,
        _positive(trajectory.tracking_error_norm),
        color=COLORS[0],
        lw=1.2,
        label="||e|| tracking error",
    )
    ax.plot(
        t,
        _positive(trajectory.parameter_error_norm),
        color=COLORS[3],
        lw=1.6,
        label="||thetatilde|| parameter error",
    )
    _axes(ax, "Tracking error and parameter error, nominal run (log scale)", "norm (–)", log=True)
    _outside_legend(ax)
    span = (float(t[0]), float(t[-1]))
    ax.set_xlim(span)
    ax = fig.add_subplot(grid[1])
    ax.plot(
        t,
        _positive(np.abs(regressor_residual(trajectory))),
        color=COLORS[4],
        lw=1.0,
        label="|thetatilde^T phi(x)|",
    )
    _axes(ax, "The part of the parameter error the plant sees (log scale)", "(–)", log=True)
    _outside_legend(ax)
    ax.set_xlim(span)
    ax = fig.add_subplot(grid[2])
    starts = excitation.window_starts
    ax.plot(
        starts,
        _positive(excitation.levels),
        color=COLORS[2],
        lw=1.3,
        label=f"lambda_min(W(t)), T = {excitation.window:.3g} s",
    )
    ax.axhline(
        excitation.alpha,
        color=COLORS[2],
        lw=0.8,
        ls=":",
        label=f"alpha = min = {excitation.alpha:.3g}",
    )
    ax.axhline(
        excitation.threshold,
        color=FAILED,
        lw=0.9,
        ls="--",
        label=f"PE threshold {excitation.threshold:.3g}",
    )
    last = float(starts[-1]) if len(starts) else span[0]
    ax.axvspan(
        last, span[1], color="0.9", lw=0, label=f"no complete window starts after {last:.3g} s"
    )
    _axes(
        ax,
        "PE level of the window [t, t+T]: smallest eigenvalue of W(t) = int_t^(t+T) phi phi^T "
        "dtau (log scale)",
        "lambda_min(W) (–)",
        xlabel="t (s): the window's start",
        log=True,
    )
    ax.set_xlim(span)
    _outside_legend(ax)
    fig.text(
        0.07,
        0.215,
        _wrap(convergence_sentence(trajectory, excitation, zero_row), 155),
        fontsize=FONT + 0.5,
        va="top",
        linespacing=1.4,
    )
    return fig
