"""The page "Margins before hardware": each law's delay, gain and bandwidth margins beside the
ideal loop's, and how the scenario's own law loses them as ``Gamma`` grows
(:mod:`mrac_analysis.experiments.margins`)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from matplotlib.figure import Figure

from ...experiments.registry import is_lesson
from ...experiments.table import RunTable
from ...margins.summary import bandwidth_text, delay_text, gain_text, value_text
from ..describe import run_description
from ..style import FONT, FULL_WIDTH, plain_text
from ..style import axes as _axes
from ..style import new_page as _page
from ..style import table as _table
from ..style import wrap as _wrap

if TYPE_CHECKING:
    from ...margins import MarginSummary
    from ..results import ReportResults

__all__ = ["draw", "margins_page", "margins_sentence"]

_IDEAL = "ideal loop (Kx*, Kr*, exact cancellation)"


def margins_sentence(summary: MarginSummary) -> str:
    """What the table says: the least delay margin against the ideal loop's, the narrowest gain
    interval and the slowest actuator tolerated."""
    found = {label: m for label, m in summary.laws.items() if m.nominal_finite}
    if not found:
        return "Every law's nominal run diverged: no margin is defined."
    delays = {label: m.delay_margin for label, m in found.items() if m.delay_margin is not None}
    parts = []
    if delays:
        least = min(delays, key=lambda label: delays[label])
        text = f"The least delay margin is {least}'s, {delays[least]:.3g} s"
        ideal = summary.ideal
        if ideal is not None and math.isfinite(ideal.delay_margin) and ideal.delay_margin > 0:
            text += (
                f" ({delays[least] / ideal.delay_margin:.0%} of the ideal loop's "
                f"{ideal.delay_margin:.3g} s)"
            )
        parts.append(text + ".")
    bandwidths = {
        label: m.bandwidth_margin for label, m in found.items() if m.bandwidth_margin is not None
    }
    if bandwidths:
        slowest = max(bandwidths, key=lambda label: bandwidths[label])
        parts.append(
            f"The actuator must be faster than {bandwidths[slowest]:.3g} rad/s for every law "
            f"({slowest} needs the fastest)."
        )
    ideal = summary.ideal
    if ideal is not None and ideal.step_gain_limit < math.inf:
        parts.append(
            f"RK4 at dt = {summary.dt:g} s integrates the ideal loop up to an input gain of "
            f"{ideal.step_gain_limit:.3g}: an upper gain margin near it is the integrator's "
            "limit, not the loop's."
        )
    return " ".join(parts)


def margins_page(summary: MarginSummary, *, lesson: bool = False, ran: str = "") -> Figure:
    """The table of margins, the criterion and resolution, and the Gamma sweep's plots."""
    fig = _page(
        "margins",
        "input delay, input-gain error and actuator lag each law tolerates, by bisection on "
        "simulations" + (" (lesson sections 8, 8.1, 12.1: before deploying)" if lesson else ""),
        lesson=lesson,
        ran=ran,
    )
    header = ["law", "delay margin", "gain margin low", "gain margin high", "bandwidth margin"]
    cells = []
    runs = []
    for label, found in summary.laws.items():
        if not found.nominal_finite:
            cells.append([_wrap(label, 34), "diverged", "–", "–", "–"])
            runs.append({"status": "diverged"})
            continue
        cells.append(
            [
                _wrap(label, 34),
                delay_text(found),
                gain_text(found.gain_low, low=True),
                gain_text(found.gain_high, low=False),
                bandwidth_text(found),
            ]
        )
        runs.append({"status": "ok"})
    if summary.ideal is not None:
        ideal = summary.ideal
        cells.append(
            [
                _IDEAL,
                value_text(ideal.delay_margin, "s"),
                value_text(ideal.gain_margin[0], ""),
                value_text(ideal.gain_margin[1], ""),
                value_text(ideal.bandwidth_margin, "rad/s"),
            ]
        )
        runs.append({"status": "ok"})
    bottom = _table(
        fig, FULL_WIDTH, header, cells, runs=runs, col_widths=[0.34, 0.15, 0.15, 0.15, 0.17]
    )
    notes = [
        f"Criterion: {summary.criterion.describe()}. Resolution: "
        f"{summary.resolution.describe(summary.dt)}; each margin is the last value that passed, "
        "the value one resolution step beyond it failed ('>=' / '<=': nothing failed within "
        "the range searched). Order on the way to the plant: controller u, saturation, delay, "
        "actuator lag, input gain. The ideal loop's margins are python-control's "
        "(stability_margins of L(s) = -Kx*^T (sI - A)^-1 B Lambda, broken at the input; "
        "delay margin = phase margin / crossover).",
        margins_sentence(summary),
    ]
    fig.text(0.04, bottom - 0.015, _wrap(plain_text(" ".join(notes)), 150), fontsize=FONT, va="top")
    sweep = next(iter(summary.gamma_sweep.items()), None)
    if sweep is None or len(summary.gamma_factors) < 2:
        return fig
    label, entries = sweep
    grid = fig.add_gridspec(1, 2, left=0.08, right=0.97, top=bottom - 0.2, bottom=0.12, wspace=0.3)
    factors = list(summary.gamma_factors)
    for index, (key, title, unit) in enumerate(
        (
            ("delay_margin", "Delay margin as Gamma grows", "delay margin (s)"),
            ("bandwidth_margin", "Lowest actuator bandwidth tolerated", "bandwidth (rad/s)"),
        )
    ):
        ax = fig.add_subplot(grid[index])
        values = [getattr(m, key) if m.nominal_finite else None for m in entries]
        points = [(f, v) for f, v in zip(factors, values, strict=True) if v is not None]
        if points:
            xs, ys = [p[0] for p in points], [p[1] for p in points]
            ax.plot(xs, ys, "o-", lw=1.4, label=plain_text(label))
        if summary.ideal is not None:
            reference = getattr(summary.ideal, key)
            if math.isfinite(reference) and reference > 0:
                ax.axhline(reference, color="0.4", ls="--", lw=1.0, label="ideal loop")
        ax.set_xscale("log")
        ax.set_xticks(factors, [f"{f:g}" for f in factors])
        ax.minorticks_off()
        _axes(ax, title, unit, xlabel=f"Gamma / the scenario's Gamma ({label})")
        ax.legend(fontsize=FONT - 1, loc="best")
    return fig


def draw(table: RunTable, results: ReportResults) -> Figure:
    """The page of the report's margins study."""
    summary: Any = table.meta["summary"]
    design = results.design
    return margins_page(
        summary,
        lesson=is_lesson(design),
        ran=run_description(design, varied="the actuator's delay, gain and bandwidth; the law"),
    )
