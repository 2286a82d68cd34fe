"""Problem 7: the same initial conditions and command for several adaptation gains ``Gamma``.

The lesson asks to compare ``Gamma = diag(2,2)``, ``diag(8,8)`` and ``diag(30,30)`` by peak
tracking error, final tracking error and peak control magnitude: a larger gain changes the
transient faster but "does not guarantee a uniformly better response". :func:`gain_sweep` runs
the design once per gain, changing nothing else, and returns one row per gain; a run that becomes
non-finite is a row with its status, not the end of the sweep.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from .._typing import Float2D
from ..design import Design
from ..exceptions import ScenarioError
from ..scenario_build import design_with
from ..scenario_direct import gamma_changes, input_gamma
from ..validation import as_positive_definite, describe
from .registry import Option, Page, Study, StudyContext
from .runs import RUN_COLUMNS, run_design
from .table import RunTable

if TYPE_CHECKING:
    from .registry import ExperimentsConfig

__all__ = [
    "COMPARED_METRICS",
    "DEFAULT_GAMMAS",
    "GAIN_FACTORS",
    "GAIN_SWEEP",
    "GAIN_SWEEP_COLUMNS",
    "MARK_RESOLUTION",
    "GainSweepStudy",
    "clear_best",
    "gain_sweep",
    "gamma_label",
    "validate_gammas",
]

DEFAULT_GAMMAS: tuple[tuple[float, ...], ...] = ((2, 2), (8, 8), (30, 30))
"""The gains of lesson problem 7 (diagonal entries)."""

GAIN_FACTORS: tuple[float, ...] = (0.25, 1.0, 3.75)
"""The report's gain sweep without ``[experiments.gain_sweep] gammas``: the scenario's own
``Gamma`` times these (the lesson's ``diag(8, 8)`` gives problem 7's 2, 8 and 30)."""

GAIN_SWEEP_COLUMNS: tuple[str, ...] = RUN_COLUMNS
"""Columns of the :func:`gain_sweep` table."""


MARK_RESOLUTION = 0.01
"""A gain is the best of a metric only when it beats every other finished run by more than this
fraction of the larger value: differences below it (peak ``||e||`` set by the initial condition,
0.8681 against 0.8684) are ties, not wins."""

COMPARED_METRICS: tuple[str, ...] = (
    "peak_tracking_error",
    "final_tracking_error",
    "rms_tracking_error",
    "peak_control",
    "final_parameter_error",
)
"""The metrics the gain-sweep page compares (smaller is better for each)."""


def clear_best(
    rows: Sequence[Mapping[str, Any]],
    metrics: Sequence[str] = COMPARED_METRICS,
    *,
    resolution: float = MARK_RESOLUTION,
) -> dict[str, str | None]:
    """``{metric: run label}`` of the finished run that is smallest by more than ``resolution``
    (relative) against every other one; ``None`` for a metric where the best is within it of
    another run (a tie) or fewer than two runs finished."""
    finished = [row for row in rows if row.get("status") == "ok"]
    out: dict[str, str | None] = {}
    for metric in metrics:
        values = sorted(
            ((float(row[metric]), str(row["run"])) for row in finished), key=lambda v: v[0]
        )
        if len(values) < 2:
            out[metric] = None
            continue
        (best, label), (second, _) = values[0], values[1]
        scale = max(abs(best), abs(second))
        out[metric] = label if second - best > resolution * scale else None
    return out


def validate_gammas(gammas: Any, *, key: str, size: int) -> list[Float2D]:
    """Each entry of ``gammas`` as a symmetric positive-definite ``size x size`` matrix.

    An entry may be a number (``g I``), a list of ``size`` diagonal entries or a full matrix,
    exactly as ``[adaptation] gamma`` in a scenario. Errors name the entry, e.g. ``gammas[1]``.
    """
    if isinstance(gammas, (str, bytes)) or not isinstance(gammas, Sequence):
        raise ScenarioError(
            f"{key}: expected a list of gains such as [[2, 2], [8, 8]], got {describe(gammas)}"
        )
    if not gammas:
        raise ScenarioError(f"{key}: must list at least one gain")
    return [
        as_positive_definite(_plain(g), key=f"{key}[{i}]", size=size)[0]
        for i, g in enumerate(gammas)
    ]


def _plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def gamma_label(gamma: Float2D) -> str:
    """``diag(2, 2)`` for a diagonal gain, else the matrix rows. A diagonal of more than
    :data:`LABEL_ENTRIES` entries writes a run of equal ones once with its count
    (``diag(0.5, 0.25 x5)``), so a table cell or legend stays one short line."""
    if np.array_equal(gamma, np.diag(np.diag(gamma))):
        values = [f"{v:g}" for v in np.diag(gamma)]
        if len(values) <= LABEL_ENTRIES:
            return "diag(" + ", ".join(values) + ")"
        runs: list[list[Any]] = []
        for value in values:
            if runs and runs[-1][0] == value:
                runs[-1][1] += 1
            else:
                runs.append([value, 1])
        return "diag(" + ", ".join(v if k == 1 else f"{v} x{k}" for v, k in runs) + ")"
    return "[" + "; ".join(", ".join(f"{v:g}" for v in row) for row in gamma) + "]"


LABEL_ENTRIES = 4
"""Diagonal entries a gain's label lists one by one (the lesson's ``diag(2, 2)``)."""


def gain_sweep(
    design: Design,
    gammas: Sequence[Any] = DEFAULT_GAMMAS,
    *,
    keep_trajectories: bool = True,
) -> RunTable:
    """Run ``design`` once per adaptation gain (lesson problem 7).

    Parameters
    ----------
    design : Design
        The base design; only ``adaptation.gamma`` changes between runs (same initial
        conditions, command, law, integrator and horizon).
    gammas : sequence
        Gains to compare; each a number, a list of diagonal entries or a full matrix. Default
        ``diag(2,2)``, ``diag(8,8)``, ``diag(30,30)``.
    keep_trajectories : bool, default True
        Keep each finished run's :class:`~mrac_analysis.simulation.Trajectory` in
        ``table.trajectories`` under its ``run`` label (for overlaid figures).

    Returns
    -------
    RunTable
        ``name = "gain_sweep"``; one row per gain with ``experiment = "gain_sweep"``, ``run``
        (``"diag(8, 8)"``), ``law``, ``gamma`` (diagonal entries), ``dt``, the metrics of
        :data:`~mrac_analysis.experiments.METRIC_COLUMNS` (``peak_tracking_error``,
        ``final_tracking_error``, ``peak_control``, ...) and ``status``. ``meta["gammas"]`` holds
        the gain matrices, ``meta["best"]`` the ``run`` label minimising each problem-7 metric
        over the finished runs, ``meta["clear_best"]`` that of each of
        :data:`COMPARED_METRICS` where it wins by more than :data:`MARK_RESOLUTION`
        (:func:`clear_best`; None: a tie).

    Raises
    ------
    ScenarioError
        If a gain is not symmetric positive definite of the right size (naming ``gammas[i]``).
    """
    matrices = validate_gammas(gammas, key="gammas", size=design.plant.n_parameters)
    rows: list[dict[str, Any]] = []
    trajectories: dict[str, Any] = {}
    labels: list[str] = []
    for matrix in matrices:
        label = gamma_label(input_gamma(design.plant, matrix))
        if label in labels:
            raise ScenarioError(f"gammas: the gain {label} is listed twice")
        labels.append(label)
        variant = design_with(design, gamma_changes(design.plant, matrix))
        row, trajectory = run_design(
            variant,
            experiment="gain_sweep",
            run=label,
            law=variant.law.name,
            gamma=[float(v) for v in np.diag(input_gamma(design.plant, matrix))],
            dt=variant.simulation.dt,
        )
        rows.append(row)
        if keep_trajectories and trajectory is not None:
            trajectories[label] = trajectory
    finished = [row for row in rows if row["status"] == "ok"]
    best = {
        metric: min(finished, key=lambda row: row[metric])["run"] if finished else None
        for metric in ("peak_tracking_error", "final_tracking_error", "peak_control")
    }
    return RunTable(
        name="gain_sweep",
        columns=GAIN_SWEEP_COLUMNS,
        rows=tuple(rows),
        meta={"gammas": matrices, "best": best, "clear_best": clear_best(rows)},
        trajectories=trajectories,
    )


def _gammas_option(value: Any, *, key: str, n_parameters: int, **_: Any) -> tuple[Any, ...]:
    validate_gammas(value, key=key, size=n_parameters)
    return tuple(value)


class GainSweepStudy(Study):
    """Problem 7 as a study: ``[experiments.gain_sweep] gammas``, one page.

    Its runs share the nominal kernel (only ``Gamma`` changes), so it has no designs to compile.
    """

    name = "gain_sweep"
    title = "Adaptation-gain sweep"
    options = (Option("gammas", DEFAULT_GAMMAS, _gammas_option),)
    pages = (
        Page(
            "gain_sweep",
            title,
            "mrac_analysis.report.pages.gain_sweep:draw",
            lesson_title="Problem 7: adaptation-gain sweep",
        ),
    )

    def gammas(self, design: Design, config: ExperimentsConfig) -> list[Any]:
        """The gains the report sweeps: the table's ``gammas``, else the design's own ``Gamma``
        times :data:`GAIN_FACTORS`."""
        if "gammas" in config.values:
            return list(config.gammas)
        return [(factor * design.gamma).tolist() for factor in GAIN_FACTORS]

    def run(self, design: Design, config: ExperimentsConfig, context: StudyContext) -> RunTable:
        return gain_sweep(design, self.gammas(design, config))


GAIN_SWEEP = GainSweepStudy()
"""The registered gain-sweep study."""
