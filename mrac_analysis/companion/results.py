"""Problems 5 and 7 of lesson section 14, read from the studies that compute them.

Nothing is simulated here: problem 5's numbers are the excitation study's zero-command row
(:mod:`mrac_analysis.experiments.excitation`) with the regressor and the adaptive law evaluated
at the origin, problem 7's the gain-sweep study's rows (:mod:`mrac_analysis.experiments.gain_sweep`)
with its own resolution-aware comparison (``meta["clear_best"]``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
import sympy

from ..equations import adaptive_law
from ..expressions.printing import to_text
from .answer import AnswerLine, ProblemAnswer

if TYPE_CHECKING:
    from ..design import Design
    from ..experiments.table import RunTable

__all__ = [
    "LESSON_GAINS",
    "ZERO_COMMAND",
    "gain_problem",
    "lesson_gains_in",
    "zero_command_problem",
    "zero_command_run",
]

ZERO_COMMAND = "0"
"""Problem 5's command."""

LESSON_GAINS: tuple[tuple[float, ...], ...] = ((2.0, 2.0), (8.0, 8.0), (30.0, 30.0))
"""Problem 7's gains (diagonal entries)."""

_METRICS = (
    ("peak_tracking_error", "peak ||e||"),
    ("final_tracking_error", "final ||e||"),
    ("peak_control", "peak |u|"),
)


def zero_command_run(table: RunTable | None) -> str | None:
    """The ``run`` label of the excitation table's finished zero-command row, if any."""
    if table is None:
        return None
    for row in table.rows:
        if str(row.get("command", "")).strip() == ZERO_COMMAND and row.get("status") == "ok":
            return str(row["run"])
    return None


def lesson_gains_in(table: RunTable | None) -> bool:
    """Whether the gain-sweep ``table`` ran exactly problem 7's gains, every run finished."""
    if table is None:
        return False
    ran = [tuple(float(v) for v in row.get("gamma", ())) for row in table.rows]
    finished = all(row.get("status") == "ok" for row in table.rows)
    return finished and sorted(ran) == sorted(LESSON_GAINS) and len(ran) == len(LESSON_GAINS)


def _g(value: Any) -> str:
    return f"{float(value):.4g}"


def zero_command_problem(design: Design, table: RunTable | None) -> ProblemAnswer:
    """Problem 5: ``phi(0) = 0`` and the law at the origin, computed; the zero command's final
    ``||e||``, ``||thetatilde||`` and PE ``alpha`` from the excitation study's ``table``."""
    plant = design.plant
    origin = {x: 0 for x in plant.states}
    phi0 = [sympy.simplify(p.subs(origin)) for p in plant.regressor]
    law0 = [sympy.simplify(v.subs(origin)) for v in adaptive_law(design)]
    phi_zero = all(v == 0 for v in phi0)
    law_zero = all(v == 0 for v in law0)
    lines = [
        AnswerLine(
            "phi(0) = [" + ", ".join(to_text(v) for v in phi0) + "]^T and at x = 0 the "
            "adaptive law gives thetahat_dot = [" + ", ".join(to_text(v) for v in law0) + "]^T "
            "for every e and thetahat (sympy)"
        )
    ]
    values: dict[str, Any] = {"phi0": phi0, "law0": law0}
    run = zero_command_run(table)
    if table is None or run is None:
        lines.append(AnswerLine("the zero-command run is not available (excitation study)"))
        return ProblemAnswer(5, tuple(lines), "no zero-command run to compare with", None, values)
    rows = {str(row["run"]): row for row in table.rows}
    row = rows[run]
    certificates: Mapping[str, Any] = table.meta.get("certificates", {})
    certificate = certificates.get(run)
    trajectory = table.trajectories.get(run)
    start = (
        float(trajectory.parameter_error_norm[0])
        if trajectory is not None
        else float(np.linalg.norm(design.initial_estimate - plant.theta))
    )
    final_e, final_p = float(row["final_tracking_error"]), float(row["final_parameter_error"])
    alpha = float(row["pe_alpha"])
    threshold = float(certificate.threshold) if certificate is not None else float("nan")
    window = float(row["pe_window"])
    values.update(
        run=run,
        final_tracking_error=final_e,
        initial_parameter_error=start,
        final_parameter_error=final_p,
        pe_alpha=alpha,
        pe_threshold=threshold,
        pe_window=window,
        persistently_exciting=row.get("persistently_exciting"),
    )
    lines.append(
        AnswerLine(
            f"r = 0 (excitation study, run '{run}'): final ||e|| = {_g(final_e)}; ||thetatilde|| "
            f"goes from {_g(start)} to {_g(final_p)}; PE alpha = {_g(alpha)} against the threshold "
            f"{_g(threshold)} over windows of T = {_g(window)} s: "
            + ("persistently exciting" if row.get("persistently_exciting") else "not PE")
        )
    )
    nominal = rows.get("nominal")
    if nominal is not None and nominal.get("status") == "ok":
        lines.append(
            AnswerLine(
                f"the lesson's own command, same window and threshold: PE alpha = "
                f"{_g(nominal['pe_alpha'])}, final ||thetatilde|| = "
                f"{_g(nominal['final_parameter_error'])}"
            )
        )
    stuck = final_p > 0.1 * start
    agrees = phi_zero and law_zero and row.get("persistently_exciting") is False and stuck
    check = (
        "phi(0) = 0 stops adaptation at the origin, the regressor is not PE, ||e|| converges "
        f"while ||thetatilde|| ends at {final_p / start:.2g} times its initial value: the "
        "lesson's answer (no, the parameters need not be identified)"
        if agrees
        else "the zero-command run does not show what the lesson states"
    )
    return ProblemAnswer(5, tuple(lines), check, agrees, values)


def gain_problem(table: RunTable | None) -> ProblemAnswer:
    """Problem 7: the gain-sweep study's peak and final ``||e||`` and peak ``|u|`` for
    ``Gamma = 2I, 8I, 30I``, and which gain wins each metric beyond its resolution."""
    if not lesson_gains_in(table):
        return ProblemAnswer(
            7,
            (AnswerLine("the gain sweep over diag(2,2), diag(8,8), diag(30,30) is not available"),),
            "no sweep to compare with",
            None,
        )
    assert table is not None
    rows = sorted(table.rows, key=lambda row: float(row["gamma"][0]))
    lines = [
        AnswerLine(
            f"Gamma = {row['run']}: "
            + ",  ".join(f"{label} = {_g(row[metric])}" for metric, label in _METRICS)
        )
        for row in rows
    ]
    best: Mapping[str, Any] = table.meta.get("clear_best", {})
    largest = str(rows[-1]["run"])
    verdicts = [
        f"{label}: {best[metric]}" if best.get(metric) else f"{label}: a tie (within 1%)"
        for metric, label in _METRICS
    ]
    wins = [label for metric, label in _METRICS if best.get(metric) == largest]
    ties = [label for metric, label in _METRICS if not best.get(metric)]
    lost = [label for metric, label in _METRICS if best.get(metric) not in (None, largest)]
    lines.append(AnswerLine("smallest beyond the numbers' resolution — " + "; ".join(verdicts)))
    parts = [
        f"smallest in {', '.join(wins)}" if wins else "",
        f"tied in {', '.join(ties)}" if ties else "",
        f"beaten in {', '.join(lost)}" if lost else "",
    ]
    check = (
        f"the largest gain {largest} is "
        + "; ".join(p for p in parts if p)
        + (": better on every metric" if len(wins) == len(_METRICS) else ": not uniformly better")
        + ", as the lesson's guidance says to check (a larger gain does not guarantee a "
        "uniformly better response; compare all three metrics)"
    )
    values = {
        str(row["run"]): {metric: float(row[metric]) for metric, _ in _METRICS} for row in rows
    }
    return ProblemAnswer(7, tuple(lines), check, None, {"rows": values, "clear_best": dict(best)})
