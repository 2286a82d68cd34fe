"""Page 9: the robust-law comparison, its table and the drift of ``||thetahat||`` per law."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.figure import Figure

from ...experiments.table import RunTable
from ..style import FONT, SMALL, plain_text
from ..style import axes as _axes
from ..style import finite as _finite
from ..style import new_page as _page
from ..style import number as _g
from ..style import positive as _positive
from ..style import run_colors as _run_colors
from ..style import status_note as _status_note
from ..style import table as _table
from ..style import wrap as _wrap

if TYPE_CHECKING:
    from ..results import ReportResults

__all__ = ["draw", "variants_page"]


def variants_page(table: RunTable, *, scenario: str = "") -> Figure:
    """Page 9: the robust-law comparison table and the drift of ``||thetahat||`` per law."""
    fig = _page(
        "variants",
        (f"scenario {scenario}: " if scenario else "")
        + "the same run under "
        + ", ".join(dict.fromkeys(str(row.get("law")) for row in table.rows))
        + " (lesson section 6.1)",
    )
    header = [
        "law",
        "peak\n||e||",
        "final\n||e||",
        "RMS\n||e||",
        "final\n||thetatilde||",
        "max\n||thetahat||",
        "drift rate\n(1/s)",
        "peak\n|u|",
        "status",
    ]
    metrics = (
        "peak_tracking_error",
        "final_tracking_error",
        "rms_tracking_error",
        "final_parameter_error",
        "max_theta_hat_norm",
        "drift_rate",
        "peak_control",
    )
    rows = list(table.rows)
    cells = [
        [_wrap(str(row.get("run", row.get("law"))), 30)]
        + [_g(row.get(m)) for m in metrics]
        + [_wrap(str(row.get("status")), 22)]
        for row in rows
    ]
    failed = [i for i, row in enumerate(rows) if row.get("status") != "ok"]
    bottom = _table(
        fig,
        (0.04, 0.885, 0.92),
        header,
        cells,
        failed_rows=failed,
        font=SMALL,
        col_widths=[0.20, 0.09, 0.09, 0.09, 0.12, 0.11, 0.11, 0.08, 0.11],
        line_height=0.032,
    )
    sentence = " ".join(s for s in (_variants_sentence(rows), _status_note(rows)) if s)
    fig.text(0.04, bottom - 0.015, _wrap(plain_text(sentence), 170), fontsize=FONT, va="top")
    grid = fig.add_gridspec(1, 2, left=0.07, right=0.97, top=bottom - 0.10, bottom=0.16, wspace=0.2)
    ax_th = fig.add_subplot(grid[0])
    ax_e = fig.add_subplot(grid[1])
    colors = _run_colors(table)
    for row in rows:
        label = str(row.get("run", row.get("law")))
        trajectory = table.trajectories.get(label)
        if trajectory is None:
            continue
        color = colors[label]
        ax_th.plot(
            trajectory.t,
            np.linalg.norm(trajectory.theta_hat, axis=1),
            color=color,
            lw=1.2,
            label=plain_text(label),
        )
        ax_e.plot(
            trajectory.t, _positive(trajectory.tracking_error_norm), color=color, lw=0.7, alpha=0.85
        )
    _axes(ax_th, "Estimate norm ||thetahat|| (drift shows as growth)", "||thetahat|| (–)")
    _axes(ax_e, "Tracking-error norm ||e|| (log scale)", "||e|| (–)", log=True)
    handles, labels = ax_th.get_legend_handles_labels()
    if handles:
        fig.legend(
            handles,
            labels,
            loc="lower center",
            bbox_to_anchor=(0.5, 0.045),
            ncol=min(len(labels), 5),
            fontsize=FONT,
            frameon=False,
        )
    return fig


def _variants_sentence(rows: Sequence[Mapping[str, Any]]) -> str:
    ok = [r for r in rows if r.get("status") == "ok" and _finite(r.get("drift_rate"))]
    if not ok:
        return ""
    worst = max(ok, key=lambda r: float(r["max_theta_hat_norm"]))
    calm = min(ok, key=lambda r: abs(float(r["drift_rate"])))
    return (
        f"Largest estimate: {worst.get('run', worst.get('law'))} (max ||thetahat|| = "
        f"{float(worst['max_theta_hat_norm']):.3g}, drift rate {float(worst['drift_rate']):.3g}"
        f" /s over the second half); smallest drift: {calm.get('run', calm.get('law'))} "
        f"({float(calm['drift_rate']):.3g} /s)."
    )


def draw(table: RunTable, results: ReportResults) -> Figure:
    """Page 9 of the comparison, naming the scenario it ran on."""
    return variants_page(table, scenario=str(table.meta.get("scenario", "")))
