"""Decreasing step sizes and sample periods: where the implementation departs from the proof.

Lesson section 8: "the continuous-time proof assumes exact integration"; section 8.1: a
forward-Euler estimator needs a small sample time "because the continuous-time Lyapunov proof does
not directly prove stability of this discrete implementation"; section 8.2: "compare decreasing
sample periods to detect numerical artifacts". :func:`sample_period_study` does both comparisons
for one design:

(a) ``method = "rk4"`` at each step ``dt`` against a much finer RK4 run (the reference): the
    max-norm error of the augmented state ``[x, xm, thetahat]`` on a common time grid, and the
    observed order ``log(err_1 / err_2) / log(dt_1 / dt_2)`` of consecutive steps (about 4);
(b) ``method = "sampled"`` (plant and reference model by RK4 at a fine ``dt``, controller and
    forward-Euler estimator every sample period ``Ts`` with zero-order hold) against the same
    continuous reference: the error is first order in ``Ts`` while ``Ts`` is small, and grows
    faster, then diverges, as ``Ts`` approaches the sampled loop's stability limit.
"""

from __future__ import annotations

import contextlib
import copy
import itertools
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from .._typing import Float2D
from ..design import Design
from ..exceptions import ScenarioError
from ..scenario_build import design_from_document, design_with
from ..simulation import Trajectory, simulate
from ..validation import as_number, describe
from .config import step_sizes
from .discretisation import common_step, fitted_order, nominal_zoh_limit, observed_order, step_list
from .registry import Option, Page, Study, StudyContext
from .runs import METRIC_COLUMNS, run_design
from .sample_period_notes import (
    ROUNDING_FLOOR,
    TRACKING_TOLERANCE,
    departure,
    divergence_results,
    study_notes,
)
from .table import RunTable

if TYPE_CHECKING:
    from .registry import ExperimentsConfig

__all__ = [
    "ASYMPTOTIC_ERROR",
    "DEFAULT_DTS",
    "DEFAULT_SAMPLE_PERIODS",
    "MAX_REFERENCE_STEPS",
    "ROUNDING_FLOOR",
    "SAMPLE_PERIOD",
    "SAMPLE_PERIOD_COLUMNS",
    "STEP_FACTORS",
    "TRACKING_TOLERANCE",
    "SamplePeriodStudy",
    "sample_period_study",
]

DEFAULT_DTS: tuple[float, ...] = (1e-2, 5e-3, 2e-3, 1e-3, 5e-4)
"""RK4 steps of part (a)."""

STEP_FACTORS: tuple[float, ...] = (10.0, 5.0, 2.0, 1.0, 0.5)
"""The report's RK4 steps without ``[experiments.sample_period] dts``: the scenario's own ``dt``
times these (the lesson's 1e-3 gives :data:`DEFAULT_DTS`)."""

MAX_REFERENCE_STEPS = 2_000_000
"""Most steps of the reference run (a tenth of the smallest step over the horizon) for the
study to be in a report's default set; a scenario may still ask for it in ``[experiments]``."""

DEFAULT_SAMPLE_PERIODS: tuple[float, ...] = (1.0, 0.5, 0.2, 0.1, 5e-2, 2e-2, 1e-2, 5e-3, 2e-3, 1e-3)
"""Sample periods of part (b); those that are not whole multiples of the plant step (the smallest
``dt``) or exceed a tenth of the horizon are left out."""


ASYMPTOTIC_ERROR = 0.05
"""Errors above this fraction of the reference's largest state entry are outside the asymptotic
regime and are left out of the fitted orders."""


SAMPLE_PERIOD_COLUMNS: tuple[str, ...] = (
    "experiment",
    "run",
    "method",
    "dt",
    "sample_period",
    "error_vs_reference",
    "error_at_final",
    "observed_order",
    *METRIC_COLUMNS,
    "status",
)
"""Columns of the :func:`sample_period_study` table.

``error_vs_reference`` is ``max_k ||z(t_k) - z_ref(t_k)||_inf`` over the common grid,
``error_at_final`` the same at ``t_final``, with ``z = [x, xm, thetahat]``; ``observed_order``
compares a row with the previous (coarser) row of the same method. With the sampled method the
estimate recorded at a sample instant ``t_k`` is ``thetahat_{k+1}``, the one the controller holds
from ``t_k`` on; that one-sample shift is part of its ``O(Ts)`` error.
"""


def _with_simulation(design: Design, label: str, **settings: Any) -> Design:
    """``design`` with its ``[simulation]`` table replaced (validated like a scenario file)."""
    document = copy.deepcopy(design.document)
    document["simulation"] = {"t_final": design.simulation.t_final, **settings}
    return design_from_document(document, origin=label)


def _state(trajectory: Trajectory) -> Float2D:
    return np.hstack([trajectory.x, trajectory.xm, trajectory.estimates])


def sample_period_study(
    design: Design,
    *,
    dts: Sequence[float] = DEFAULT_DTS,
    reference_dt: float | None = None,
    sample_periods: Sequence[float] | None = None,
    keep_trajectories: bool = True,
) -> RunTable:
    """RK4 convergence in ``dt`` and sampled-data convergence in ``Ts`` (lesson sections 8-8.2).

    Parameters
    ----------
    design : Design
        The scenario; only ``[simulation]`` changes between runs (method, ``dt``,
        ``sample_period``, ``record_every``), so every run shares one compiled kernel.
        ``t_final`` must be a whole number of every step.
    dts : sequence of float
        RK4 steps of part (a) (default :data:`DEFAULT_DTS`).
    reference_dt : float, optional
        Step of the reference RK4 run; default a tenth of the smallest ``dt``. Must be smaller
        than every ``dt``.
    sample_periods : sequence of float, optional
        Sample periods of part (b), each a whole multiple of the smallest ``dt``, which is the
        plant step of the sampled runs. Default :data:`DEFAULT_SAMPLE_PERIODS` (filtered, see
        there); an empty sequence skips part (b).
    keep_trajectories : bool, default True
        Keep every finished run's trajectory (recorded on the common grid) in
        ``table.trajectories`` under its ``run`` label, and the reference under ``"reference"``.

    Returns
    -------
    RunTable
        ``name = "sample_period"``; rows of :data:`SAMPLE_PERIOD_COLUMNS` (``experiment =
        "sample_period"``, ``method`` ``"rk4"`` or ``"sampled"``, coarsest first within each
        method). ``meta`` holds ``rk4_order`` and ``sampled_order`` (least-squares slopes of
        log error against log step over the rows in the asymptotic regime, see
        :data:`ROUNDING_FLOOR` and :data:`ASYMPTOTIC_ERROR`; None with fewer than two such rows),
        ``reference_dt``, ``grid_step``, ``plant_dt``, ``largest_tracking_sample_period``,
        ``first_departing_sample_period``, ``first_unstable_sample_period``,
        ``nominal_zoh_limit`` (see :func:`nominal_zoh_limit`), the reference run's metrics,
        ``notes``: sentences on where the discrete implementation departs from the continuous
        proof, ``results``: a sentence for every sampled run that diverged (the study's
        result, see :func:`divergence_results`), and ``rounding_orders``: the runs whose
        ``observed_order`` compares an error at the rounding floor (:data:`ROUNDING_FLOOR`), so
        it measures rounding, not the method.

    Raises
    ------
    ScenarioError
        For invalid or incommensurate steps, a ``reference_dt`` not below every ``dt``, a sample
        period that is not a whole multiple of the plant step, or a ``t_final`` that is not a
        whole number of a step (naming the key).
    NonFiniteSimulationError
        When the reference run itself becomes non-finite.
    """
    steps = step_list(dts, key="dts")
    fine = steps[-1]
    if reference_dt is None:
        reference = fine / 10.0
    else:
        reference = as_number(reference_dt, key="reference_dt", positive=True)
        if reference >= fine:
            raise ScenarioError(
                f"reference_dt: must be smaller than every dt (smallest {fine:g}), "
                f"got {reference:g}"
            )
    t_final = design.simulation.t_final
    if sample_periods is None:
        periods = [
            ts
            for ts in DEFAULT_SAMPLE_PERIODS
            if ts >= fine and ts <= t_final / 10 and abs(ts / fine - round(ts / fine)) < 1e-9
        ]
    elif isinstance(sample_periods, Sequence) and not isinstance(sample_periods, str):
        periods = step_list(sample_periods, key="sample_periods") if sample_periods else []
    else:
        raise ScenarioError(
            f"sample_periods: expected a list of sample periods, got {describe(sample_periods)}"
        )
    # Every run records at plant steps, so the sample periods do not constrain the grid.
    grid = common_step([*steps, reference], key="dts")
    if grid > t_final / 2:
        raise ScenarioError(
            f"dts: the steps share no time grid finer than t_final / 2 (common step {grid:g} s, "
            f"t_final {t_final:g} s); use steps that divide each other, such as 1e-2, 5e-3, 1e-3"
        )

    def record_every(h: float) -> int:
        return round(grid / h)

    reference_design = _with_simulation(
        design,
        f"reference (rk4 dt={reference:g})",
        dt=reference,
        method="rk4",
        record_every=record_every(reference),
    )
    reference_run = simulate(reference_design)
    z_ref = _state(reference_run)
    scale = max(float(np.max(np.abs(z_ref))), np.finfo(float).tiny)
    reference_rms = reference_run.metrics().rms_tracking_error

    rows: list[dict[str, Any]] = []
    trajectories: dict[str, Any] = {"reference": reference_run} if keep_trajectories else {}

    def run(method: str, h: float, ts: float | None) -> dict[str, Any]:
        if method == "rk4":
            label = f"rk4 dt={h:g}"
            settings: dict[str, Any] = {"dt": h, "method": "rk4"}
        else:
            label = f"sampled Ts={ts:g}"
            settings = {"dt": h, "method": "sampled", "sample_period": ts}
        variant = _with_simulation(design, label, record_every=record_every(h), **settings)
        row, trajectory = run_design(
            variant, experiment="sample_period", run=label, method=method, dt=h, sample_period=ts
        )
        if trajectory is None:
            row["error_vs_reference"] = row["error_at_final"] = float("nan")
        else:
            difference = np.abs(_state(trajectory) - z_ref)
            row["error_vs_reference"] = float(np.max(difference))
            row["error_at_final"] = float(np.max(difference[-1]))
            if keep_trajectories:
                trajectories[label] = trajectory
        return row

    rk4_rows = [run("rk4", h, None) for h in steps]
    sampled_rows = [run("sampled", fine, ts) for ts in periods]
    for method_rows, key in ((rk4_rows, "dt"), (sampled_rows, "sample_period")):
        for i, row in enumerate(method_rows):
            row["observed_order"] = (
                None
                if i == 0
                else observed_order(
                    (method_rows[i - 1][key], method_rows[i - 1]["error_vs_reference"]),
                    (row[key], row["error_vs_reference"]),
                )
            )
        rows.extend(method_rows)

    def asymptotic(method_rows: list[dict[str, Any]], key: str) -> list[tuple[float, float]]:
        return [
            (row[key], row["error_vs_reference"])
            for row in method_rows
            if ROUNDING_FLOOR * scale < row["error_vs_reference"] <= ASYMPTOTIC_ERROR * scale
        ]

    rk4_order = fitted_order(asymptotic(rk4_rows, "dt"))
    sampled_order = fitted_order(asymptotic(sampled_rows, "sample_period"))
    tracking, departing, unstable = departure(sampled_rows, reference_rms)
    zoh_limit = nominal_zoh_limit(design, up_to=10.0 * max(periods)) if periods else None
    notes = study_notes(
        design,
        rk4_rows=rk4_rows,
        sampled_rows=sampled_rows,
        rk4_order=rk4_order,
        sampled_order=sampled_order,
        tracking=tracking,
        departing=departing,
        unstable=unstable,
        zoh_limit=zoh_limit,
        reference_rms=reference_rms,
    )
    return RunTable(
        name="sample_period",
        columns=SAMPLE_PERIOD_COLUMNS,
        rows=tuple(rows),
        meta={
            "scenario": design.name,
            "scenario_hash": design.scenario_hash,
            "rk4_order": rk4_order,
            "sampled_order": sampled_order,
            "reference_dt": reference,
            "grid_step": grid,
            "plant_dt": fine,
            "state_scale": scale,
            "reference_metrics": reference_run.metrics().to_dict(),
            "largest_tracking_sample_period": tracking,
            "first_departing_sample_period": departing,
            "first_unstable_sample_period": unstable,
            "nominal_zoh_limit": zoh_limit,
            "notes": notes,
            "results": divergence_results(sampled_rows, zoh_limit),
            "rounding_orders": [
                str(row["run"])
                for method_rows in (rk4_rows, sampled_rows)
                for previous, row in itertools.pairwise(method_rows)
                if min(previous["error_vs_reference"], row["error_vs_reference"])
                <= ROUNDING_FLOOR * scale
            ],
        },
        trajectories=trajectories,
    )


class SamplePeriodStudy(Study):
    """Lesson section 8.2 as a study: ``[experiments.sample_period] dts``, one page.

    The RK4 runs share the nominal kernel; the sampled estimator has one of its own.
    """

    name = "sample_period"
    title = "Sample-period study"
    options = (Option("dts", DEFAULT_DTS, step_sizes),)
    pages = (Page("sample_period", title, "mrac_analysis.report.pages.sample_period:draw"),)
    summary_columns = ("sample_period", "error_vs_reference")

    def designs(self, design: Design, config: ExperimentsConfig, prepared: Any) -> list[Design]:
        if design.simulation.method == "sampled":
            return []
        sampled = {"simulation.method": "sampled", "simulation.sample_period": design.simulation.dt}
        with contextlib.suppress(ScenarioError):  # the study reports why it does not apply
            return [design_with(design, sampled)]
        return []

    def dts(self, design: Design, config: ExperimentsConfig) -> tuple[float, ...]:
        """The RK4 steps the report compares: the table's ``dts``, else the design's own
        ``dt`` times :data:`STEP_FACTORS`."""
        if "dts" in config.values:
            return tuple(config.dts)
        return tuple(design.simulation.dt * factor for factor in STEP_FACTORS)

    def applies(self, design: Design, config: ExperimentsConfig) -> str | None:
        if design.uncertainty.noise is not None:
            return (
                "measurement noise is drawn per integration step, so runs with different dt or "
                "Ts see different noise and the errors would measure the noise"
            )
        steps = self.dts(design, config)
        reference = min(steps) / 10.0
        n_steps = design.simulation.t_final / reference
        if n_steps > MAX_REFERENCE_STEPS:
            return (
                f"its reference run (RK4 at dt = {reference:g} s over {design.simulation.t_final:g}"
                f" s) would take {n_steps:.3g} steps, more than {MAX_REFERENCE_STEPS:.3g}; list "
                "it in [experiments] run with longer dts to have it"
            )
        try:
            grid = common_step([*steps, reference], key="dts")
        except ScenarioError as exc:
            return str(exc)
        if grid > design.simulation.t_final / 2:
            return f"the steps {', '.join(f'{h:g}' for h in steps)} share no time grid"
        return None

    def run(self, design: Design, config: ExperimentsConfig, context: StudyContext) -> RunTable:
        if context.background is not None:  # a kernel a worker is compiling: not twice
            context.background.wait_for(self.designs(design, config, context.prepared))
        return sample_period_study(design, dts=self.dts(design, config))


SAMPLE_PERIOD = SamplePeriodStudy()
"""The registered sample-period study."""
