"""The page "Parameter convergence without PE": gradient against concurrent learning, nominal
and zero command (:mod:`mrac_analysis.experiments.concurrent`)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.figure import Figure

from ...experiments.registry import is_lesson
from ...experiments.table import RunTable
from ..describe import run_description, without_problem_numbers
from ..style import FONT, FULL_WIDTH, SMALL, plain_text
from ..style import axes as _axes
from ..style import figure_legend as _figure_legend
from ..style import new_page as _page
from ..style import number as _g
from ..style import positive as _positive
from ..style import table as _table
from ..style import wrap as _wrap

if TYPE_CHECKING:
    from ..results import ReportResults

__all__ = ["concurrent_page", "draw"]

_COLORS = {
    "gradient/nominal": "#1f77b4",
    "concurrent-learning/nominal": "#d62728",
    "gradient/zero": "#2ca02c",
    "concurrent-learning/zero": "#9467bd",
}


def _ratio(a: Any, b: Any) -> str:
    try:
        value = float(a) / float(b)
    except (TypeError, ValueError, ZeroDivisionError):
        return "–"
    return f"{value:.3g}x" if math.isfinite(value) else "–"


def concurrent_page(table: RunTable, *, lesson: bool = False, ran: str = "") -> Figure:
    """The comparison: a table, ||thetatilde|| with the guaranteed envelope, lambda_min(S) of the
    stack and ||e|| over time, and what concurrent learning costs."""
    fig = _page(
        "concurrent_learning",
        "recorded data rich once replaces excitation that must last: lambda_min(sum_j phi_j "
        "phi_j^T) > 0 of the stack gives exponential convergence",
        lesson=lesson,
        ran=ran,
    )
    rows: tuple[Mapping[str, Any], ...] = table.meta.get("rows", ())
    certificates: Mapping[str, Any] = table.meta.get("certificates", {})
    histories: Mapping[str, Any] = table.meta.get("histories", {})
    by_run = {str(r["run"]): r for r in rows}
    header = [
        "run (law/command)",
        "final ||thetatilde||",
        "smaller by",
        "final ||e||",
        "rms ||e||",
        "peak |u|",
        "lambda_min(S)",
        "rank from",
        "bound rate",
        "measured rate",
        "status",
    ]
    cells = []
    for row in rows:
        run = str(row["run"])
        cert = certificates.get(run)
        other = by_run.get(run.replace("concurrent-learning", "gradient"), {})
        cells.append(
            [
                run,
                _g(row.get("final_parameter_error")),
                _ratio(other.get("final_parameter_error"), row.get("final_parameter_error"))
                if cert is not None
                else "",
                _g(row.get("final_tracking_error")),
                _g(row.get("rms_tracking_error")),
                _g(row.get("peak_control")),
                "–" if cert is None else _g(cert.lambda_min),
                "–" if cert is None else _g(cert.holds_from),
                "–" if cert is None else _g(cert.guaranteed_rate),
                "–" if cert is None else _g(cert.measured_rate),
                _wrap(str(row.get("status")), 18),
            ]
        )
    widths = [0.17, 0.11, 0.08, 0.08, 0.07, 0.06, 0.09, 0.07, 0.07, 0.09, 0.05]
    bottom = _table(fig, FULL_WIDTH, header, cells, runs=rows, font=SMALL, col_widths=widths)
    top = bottom - 0.1
    grid = fig.add_gridspec(1, 3, left=0.06, right=0.98, top=top, bottom=0.36, wspace=0.25)
    ax_th = fig.add_subplot(grid[0, 0])
    ax_lam = fig.add_subplot(grid[0, 1])
    ax_e = fig.add_subplot(grid[0, 2])
    for run, trajectory in table.trajectories.items():
        color = _COLORS.get(run, "0.4")
        ax_th.plot(
            trajectory.t, _positive(trajectory.parameter_error_norm), color=color, lw=1.2,
            label=plain_text(run),
        )  # fmt: skip
        ax_e.plot(trajectory.t, _positive(trajectory.tracking_error_norm), color=color, lw=1.0)
        cert = certificates.get(run)
        if cert is not None and cert.rate_from is not None:
            t = trajectory.t
            k0 = int(np.searchsorted(t, cert.rate_from))
            gamma_max = float(np.linalg.eigvalsh(trajectory.gamma)[-1])
            start = math.sqrt(gamma_max * float(trajectory.V[k0]))
            envelope = start * np.exp(-cert.guaranteed_rate * (t[k0:] - t[k0]))
            ax_th.plot(t[k0:], np.maximum(envelope, cert.ball), color=color, lw=0.9, ls="--")
        history = histories.get(run)
        if history is not None:
            ax_lam.step(history.t, _positive(history.lambda_min), where="post", color=color,
                        lw=1.3)  # fmt: skip
            times = [ev.t for ev in history.events]
            ax_lam.plot(times, _positive([ev.lambda_min for ev in history.events]), "|",
                        color=color, ms=5)  # fmt: skip
    _axes(ax_th, "||thetatilde|| (log); dashed: guaranteed bound", "||thetatilde|| (–)", log=True)
    _axes(ax_lam, "Stack lambda_min(S) (log); ticks: stack events", "lambda_min(S) (–)", log=True)
    _axes(ax_e, "Tracking-error norm ||e|| (log scale)", "||e|| (–)", log=True)
    _figure_legend(fig, ax_th, top + 0.035)
    text = _summary_text(table, by_run, certificates, histories, lesson=lesson)
    if not lesson:
        text = without_problem_numbers(text)
    fig.text(0.04, 0.275, _wrap(plain_text(text), 175), fontsize=FONT, va="top", linespacing=1.35)
    return fig


def _summary_text(
    table: RunTable,
    by_run: Mapping[str, Mapping[str, Any]],
    certificates: Mapping[str, Any],
    histories: Mapping[str, Any],
    *,
    lesson: bool = False,
) -> str:
    parts = []
    for command, name in (("zero", "With r = 0 (problem 5)"), ("nominal", "With the nominal r")):
        grad = by_run.get(f"gradient/{command}", {})
        cl = by_run.get(f"concurrent-learning/{command}", {})
        cert = certificates.get(f"concurrent-learning/{command}")
        status = str(cl.get("status", "ok"))
        if cl and status != "ok":
            parts.append(
                f"{name} concurrent learning did not finish ({status}): its stack term is stiff, "
                "RK4 needs dt gamma_c lambda_max(Gamma) lambda_max(S) < 2.78 (docs/laws.md); "
                "a smaller adaptation.gamma_c or dt runs it."
            )
            continue
        if not grad or not cl or cert is None:
            continue
        head = (
            f"{name} the gradient law ends at ||thetatilde|| = "
            f"{_g(grad.get('final_parameter_error'))}, concurrent learning at "
            f"{_g(cl.get('final_parameter_error'))} "
            f"({_ratio(grad.get('final_parameter_error'), cl.get('final_parameter_error'))} "
            "smaller); "
        )
        if cert.rank_condition:
            parts.append(
                head + f"its stack has full rank from t = {_g(cert.holds_from)} s "
                f"(lambda_min = {_g(cert.lambda_min)}), the bound guarantees a rate of "
                f"{_g(cert.guaranteed_rate)}/s and the run decays at {_g(cert.measured_rate)}/s."
            )
        else:
            parts.append(
                head + "its stack never reaches full rank (lambda_min(S) = 0: the recorded data "
                "leave a direction of the estimate unexcited), so no rate is guaranteed."
            )
    history = next(iter(histories.values()), None)
    if history is not None:
        size = int(table.meta.get("state_size", 0))
        direct = getattr(history, "mu", None) is not None
        known = (
            "the reference model's Am, bm and the input direction b (A and Lambda stay unknown: "
            "1/Lambda is estimated with the gains)"
            if direct
            else "the plant's known A, b"
        )
        parts.append(
            f"Costs: {known}; derivatives from measured states (a least-squares "
            "slope over 2d + 1 samples: each point enters d steps late, and their errors set "
            f"the floor, the dashed bound's ball); a law state of {size} numbers; one p x p "
            "product per RK4 stage and, per candidate, one p x p eigenvalue problem per stack "
            "point. "
            + (
                "Tracking and control effort are the gradient law's or better (table); with "
                "r = 0 the gradient law's wrong estimate makes the loop decay faster than the "
                "reference model, which concurrent learning follows. "
                if lesson
                else _tracking_text(by_run)
            )
            + "The bound assumes exact recorded model errors (estimated: outside the ball), no "
            "noise, disturbance or saturation."
        )
    return " ".join(parts) or "No concurrent-learning run finished."


def _tracking_text(by_run: Mapping[str, Mapping[str, Any]]) -> str:
    """Final ||e|| of concurrent learning against the gradient law's, per command."""
    said = []
    for command, name in (("nominal", "the nominal r"), ("zero", "r = 0")):
        grad = by_run.get(f"gradient/{command}", {}).get("final_tracking_error")
        cl = by_run.get(f"concurrent-learning/{command}", {}).get("final_tracking_error")
        if grad is None or cl is None or not grad > 0 or not math.isfinite(cl):
            continue
        said.append(f"{_g(cl / grad)}x the gradient law's with {name}")
    if not said:
        return ""
    return "Final ||e|| of concurrent learning: " + ", ".join(said) + ". "


def draw(table: RunTable, results: ReportResults) -> Figure:
    return concurrent_page(
        table,
        lesson=is_lesson(results.design),
        ran=run_description(
            results.design, varied="the law (gradient, concurrent-learning) and the command"
        ),
    )
