"""Page 7: problem 5, the nominal and zero commands: e -> 0 in both, thetatilde -> 0 only with
PE.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

from matplotlib.figure import Figure

from ...experiments.registry import is_lesson
from ...experiments.table import RunTable
from ..describe import run_description, without_problem_numbers
from ..style import FONT, FULL_WIDTH, SMALL, plain_text
from ..style import axes as _axes
from ..style import estimates as _estimates
from ..style import figure_legend as _figure_legend
from ..style import legend as _legend
from ..style import new_page as _page
from ..style import number as _g
from ..style import positive as _positive
from ..style import run_colors as _run_colors
from ..style import status_note as _status_note
from ..style import table as _table
from ..style import wrap as _wrap

if TYPE_CHECKING:
    from ...certificates.excitation import ExcitationCertificate
    from ..results import ReportResults

__all__ = ["draw", "zero_command_page"]


def zero_command_page(
    table: RunTable, *, zero: str = "zero", lesson: bool = False, ran: str = ""
) -> Figure:
    """Page 7: the nominal and zero commands: e -> 0 in both, thetatilde -> 0 only with PE."""
    fig = _page(
        "excitation",
        "with r = 0 an ideal plant settles where phi(0) = 0 and adaptation stops: tracking "
        "can converge while the parameters do not",
        lesson=lesson,
        ran=ran,
    )
    certificates: Mapping[str, ExcitationCertificate] = table.meta.get("certificates", {})
    names = table.meta.get("parameter_names", ())
    header = [
        "run",
        "command r(t)",
        "final ||e||",
        "final ||thetatilde||",
        "PE alpha",
        "threshold",
        "T (s)",
        "PE",
        "weakest direction",
        "|v^T thetatilde(T)|",
        "status",
    ]
    cells = []
    for row in table.rows:
        cells.append(
            [
                str(row["run"]),
                _wrap(str(row.get("command", "")), 28),
                _g(row.get("final_tracking_error")),
                _g(row.get("final_parameter_error")),
                _g(row.get("pe_alpha")),
                _threshold(certificates.get(str(row["run"]))),
                _g(row.get("pe_window")),
                _g(row.get("persistently_exciting")),
                _g(row.get("weakest_direction"), 3),
                _g(row.get("weakest_parameter_error")),
                _wrap(str(row.get("status")), 16),
            ]
        )
    widths = [0.06, 0.17, 0.08, 0.12, 0.08, 0.07, 0.05, 0.04, 0.12, 0.12, 0.09]
    bottom = _table(fig, FULL_WIDTH, header, cells, runs=table.rows, font=SMALL, col_widths=widths)
    top = bottom - 0.11
    grid = fig.add_gridspec(
        2, 2, left=0.07, right=0.97, top=top, bottom=0.29, hspace=0.6, wspace=0.2
    )
    ax_e = fig.add_subplot(grid[0, 0])
    ax_th = fig.add_subplot(grid[0, 1])
    ax_hat = fig.add_subplot(grid[1, 0])
    ax_pe = fig.add_subplot(grid[1, 1])
    colors = _run_colors(table)
    for row in table.rows:
        run = str(row["run"])
        trajectory = table.trajectories.get(run)
        color = colors[run]
        if trajectory is not None:
            ax_e.plot(
                trajectory.t,
                _positive(trajectory.tracking_error_norm),
                color=color,
                lw=1.1,
                label=plain_text(f"r = {row.get('command', run)} ({run})"),
            )
            ax_th.plot(
                trajectory.t, _positive(trajectory.parameter_error_norm), color=color, lw=1.3
            )
        certificate = certificates.get(run)
        if certificate is not None:
            ax_pe.plot(
                certificate.window_starts, _positive(certificate.levels), color=color, lw=1.1
            )
    zero_run = table.trajectories.get(zero)
    if zero_run is not None:
        _estimates(ax_hat, zero_run, first_color=3)
    _axes(ax_e, "Tracking-error norm ||e|| (log scale)", "||e|| (–)", log=True)
    _axes(ax_th, "Parameter-error norm ||thetatilde|| (log scale)", "||thetatilde|| (–)", log=True)
    _axes(ax_hat, f"Estimates with the {zero} command, and true theta", "theta (–)")
    _axes(
        ax_pe,
        "PE level lambda_min(W(t)) per window (log scale)",
        "lambda_min(W) (–)",
        xlabel="t (s): the window's start",
        log=True,
    )
    runs = list(table.trajectories.values())
    if runs:  # on the time axis of the runs above, windows starting after t_final - T absent
        ax_pe.set_xlim(float(runs[0].t[0]), float(runs[0].t[-1]))
    if ax_hat.get_legend_handles_labels()[0]:
        _legend(ax_hat, ncol=2)
    _figure_legend(fig, ax_e, top + 0.035)
    zero_cert = certificates.get(zero)
    zero_row = next((r for r in table.rows if r.get("run") == zero), None)
    if zero_cert is not None and zero_row is not None:
        zero_traj = table.trajectories.get(zero)
        start = "" if zero_traj is None else f"from {zero_traj.parameter_error_norm[0]:.3g} "
        text = (
            f"With the {zero} command ||e|| ends at {zero_row['final_tracking_error']:.3g} and "
            f"||thetatilde|| goes {start}to {zero_row['final_parameter_error']:.3g}; the "
            "regressor is "
            + ("" if zero_cert.persistently_exciting else "not ")
            + f"persistently exciting (alpha = {zero_cert.alpha:.3g}, threshold "
            f"{zero_cert.threshold:.3g}). "
            f"{_windows_text(certificates)} Weakest direction with the {zero} command: v = "
            f"{_g(zero_cert.weakest_direction.tolist(), 3)} over ({', '.join(names)}). "
            f"{zero_cert.explanation[0].upper()}{zero_cert.explanation[1:]}."
        )
    else:
        text = _status_note(table.rows) or f"No run named {zero!r} in the excitation study."
    if not lesson:
        text = without_problem_numbers(text)
    fig.text(0.07, 0.205, _wrap(plain_text(text), 150), fontsize=FONT, va="top", linespacing=1.35)
    return fig


def _threshold(certificate: ExcitationCertificate | None) -> str:
    """The PE threshold a row's alpha was compared with (the certificate's; none: no run)."""
    return _g(None if certificate is None else certificate.threshold)


def _windows_text(certificates: Mapping[str, ExcitationCertificate]) -> str:
    """The PE windows and thresholds of the rows: one of each when they agree (the study checks
    every command against the nominal run's), else each run's."""
    pairs = {(c.window, c.threshold) for c in certificates.values()}
    if len(pairs) == 1:
        window, threshold = next(iter(pairs))
        return (
            f"Every run is checked over windows of T = {window:.3g} s against the threshold "
            f"{threshold:.3g} (both the nominal run's), so the alpha values compare; a finite "
            "check on the recorded data, not a proof for all t."
        )
    return (
        "PE windows and thresholds differ between runs (a given window for some): "
        + ", ".join(
            f"{run}: T = {c.window:.3g} s, threshold {c.threshold:.3g}"
            for run, c in certificates.items()
        )
        + "; a finite check on the recorded data, not a proof for all t."
    )


def draw(table: RunTable, results: ReportResults) -> Figure:
    return zero_command_page(
        table,
        lesson=is_lesson(results.design),
        ran=run_description(results.design, varied="the command r(t), as in the table"),
    )
