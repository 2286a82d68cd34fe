"""The sample-period study (lesson sections 8-8.2): RK4 converges at order 4 in dt, the sampled
method (forward-Euler estimator, zero-order hold) at order 1 in Ts, and the study says where the
discrete implementation departs from the continuous proof. All on the lesson's model (one
compiled kernel, shared with the other test modules)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

import mrac_analysis as ma
from mrac_analysis.exceptions import ScenarioError
from mrac_analysis.experiments import METRIC_COLUMNS, sample_period_study
from mrac_analysis.experiments.sample_period import (
    ASYMPTOTIC_ERROR,
    DEFAULT_DTS,
    ROUNDING_FLOOR,
    SAMPLE_PERIOD_COLUMNS,
    nominal_zoh_limit,
)
from mrac_analysis.scenario import design_with


@pytest.fixture(scope="session")
def study(lesson: ma.Design) -> ma.experiments.RunTable:
    """The default study of the lesson: reference RK4 at 5e-5 (400k steps), five RK4 steps, ten
    sample periods from 1 s down to 1 ms on a 5e-4 plant step (about 2 s in all)."""
    return sample_period_study(lesson)


def rows(table: ma.experiments.RunTable, method: str) -> list[dict]:
    return [dict(r) for r in table.rows if r["method"] == method]


def test_rk4_converges_at_order_four(study) -> None:
    """Measured 4.01 (pairs 4.01, 4.01, 4.00). RK4's local error is O(dt^5); the pre-asymptotic
    terms at dt = 1e-2 shift the slope by ~0.01, so [3.8, 4.2] is a safe band."""
    assert 3.8 <= study.meta["rk4_order"] <= 4.2
    scale = study.meta["state_scale"]
    rk4 = rows(study, "rk4")
    assert [r["dt"] for r in rk4] == sorted(DEFAULT_DTS, reverse=True)
    assert rk4[0]["observed_order"] is None
    for coarse, fine in itertools.pairwise(rk4):
        assert fine["error_vs_reference"] < coarse["error_vs_reference"]
        if fine["error_vs_reference"] > ROUNDING_FLOOR * scale:
            assert 3.8 <= fine["observed_order"] <= 4.2, fine
    # At dt = 1e-2 the whole 20 s run is within 1e-8 of the reference (measured 2.1e-9).
    assert rk4[0]["error_vs_reference"] < 1e-8
    assert all(r["sample_period"] is None and r["status"] == "ok" for r in rk4)


def test_sampled_converges_to_rk4_at_order_one(study) -> None:
    """Measured 1.006 over Ts <= 0.05 s (pairs 1.04 ... 1.001). The forward-Euler estimator and
    the zero-order hold both commit an O(Ts) error; the second-order term is visible at
    Ts = 0.05 (1.04), so [0.9, 1.1] for the fit and 1.15 for single pairs."""
    assert 0.9 <= study.meta["sampled_order"] <= 1.1
    scale = study.meta["state_scale"]
    sampled = [r for r in rows(study, "sampled") if r["status"] == "ok"]
    periods = [r["sample_period"] for r in sampled]
    assert periods == sorted(periods, reverse=True) and periods[-1] == 1e-3
    errors = [r["error_vs_reference"] for r in sampled]
    assert all(a > b for a, b in itertools.pairwise(errors))
    for row in sampled[1:]:
        if row["error_vs_reference"] <= ASYMPTOTIC_ERROR * scale:
            assert 0.9 <= row["observed_order"] <= 1.15, row
            # First order with a constant below 1: error <= Ts (measured 0.70 Ts).
            assert row["error_vs_reference"] <= row["sample_period"]
    assert all(r["dt"] == 5e-4 for r in rows(study, "sampled"))


def test_the_study_says_where_the_implementation_departs(study) -> None:
    """Lesson: tracks like the continuous loop up to Ts = 0.2 s, departs at 0.5 s (RMS error 1.36
    times), diverges at 1 s; the nominal loop under ZOH is unstable beyond Ts = 2/3 s exactly
    (Jury: p(-1) = 4 - 6 Ts for the lesson's double integrator with kx = [-4, -3])."""
    meta = study.meta
    assert meta["largest_tracking_sample_period"] == 0.2
    assert meta["first_departing_sample_period"] == 0.5
    assert meta["first_unstable_sample_period"] == 1.0
    assert meta["nominal_zoh_limit"] == pytest.approx(2.0 / 3.0, rel=2e-3)
    (failed,) = [r for r in study.rows if r["status"] != "ok"]
    assert failed["sample_period"] == 1.0
    assert math.isnan(failed["error_vs_reference"])
    assert all(math.isnan(failed[c]) for c in METRIC_COLUMNS)
    notes = " ".join(meta["notes"])
    assert "departs from the continuous proof at Ts = 0.5 s" in notes
    assert "diverges (non-finite) from Ts = 1 s" in notes
    assert "order 4.01" in notes and "order 1.01" in notes


def test_table_layout_and_trajectories(study) -> None:
    assert study.name == "sample_period"
    assert study.columns == SAMPLE_PERIOD_COLUMNS
    assert study.meta["reference_dt"] == pytest.approx(5e-5)
    assert study.meta["grid_step"] == pytest.approx(1e-2)
    assert study.meta["plant_dt"] == 5e-4
    for row in study.rows:
        assert row["experiment"] == "sample_period"
        assert set(study.columns) <= set(row)
    reference = study.trajectories["reference"]
    assert len(reference) == 2001
    np.testing.assert_allclose(np.diff(reference.t), 1e-2, rtol=1e-9)
    assert set(study.trajectories) == {"reference"} | {
        r["run"] for r in study.rows if r["status"] == "ok"
    }
    # The seed's final tracking-error norm (RK4 at 1e-3, shared/reference/README.md); the RK4
    # error at 1e-3 is ~1e-13, so the 5e-5 reference agrees to far better than 1e-9.
    assert study.meta["reference_metrics"]["final_tracking_error"] == pytest.approx(
        0.0091637681892913249, abs=1e-9
    )
    lines = study.to_csv().splitlines()
    assert lines[0] == ",".join(SAMPLE_PERIOD_COLUMNS)
    assert lines[1].startswith("sample_period,rk4 dt=0.01,rk4,0.01,,")


def test_small_studies_and_options(lesson) -> None:
    short = design_with(lesson, {"simulation.t_final": 2.0})
    table = sample_period_study(
        short, dts=(2e-3, 1e-2, 4e-3), reference_dt=1e-4, sample_periods=(), keep_trajectories=False
    )
    assert [r["dt"] for r in table.rows] == [1e-2, 4e-3, 2e-3]
    assert table.trajectories == {}
    assert table.meta["sampled_order"] is None
    assert table.meta["nominal_zoh_limit"] is None
    assert table.meta["grid_step"] == pytest.approx(2e-2)
    assert 3.5 <= table.meta["rk4_order"] <= 4.5


def test_noise_and_kinks_are_noted(lesson) -> None:
    design = design_with(
        lesson,
        {
            "simulation.t_final": 1.0,
            "uncertainty.noise": {"std": [0.01, 0.01], "seed": 1},
            "actuator.limit": 2.0,
        },
    )
    table = sample_period_study(design, dts=(1e-2, 5e-3), sample_periods=(1e-2,))
    notes = " ".join(table.meta["notes"])
    assert "Measurement noise is drawn per integration step" in notes
    assert "not smooth everywhere (the actuator limit (clip))" in notes


def test_nominal_zoh_limit_is_none_when_stable_throughout(lesson) -> None:
    assert nominal_zoh_limit(lesson, up_to=0.5) is None
    assert nominal_zoh_limit(lesson, up_to=5.0) == pytest.approx(2.0 / 3.0, rel=1e-3)


BAD = [
    ({"dts": ()}, r"dts: must list at least one"),
    ({"dts": 1e-3}, r"dts: expected a list"),
    ({"dts": (1e-3, -1e-3)}, r"dts\[1\]: must be > 0"),
    ({"dts": (1e-3, "1e-4")}, r"dts\[1\]: expected a number"),
    ({"dts": (1e-3, 1e-3)}, r"dts: lists a step size twice"),
    ({"dts": (1e-3,), "reference_dt": 1e-3}, r"reference_dt: must be smaller than every dt"),
    ({"dts": (1e-3,), "reference_dt": 0.0}, r"reference_dt: must be > 0"),
    (
        {"dts": (1e-3,), "sample_periods": (1.5e-3,)},
        r"simulation\.sample_period: 0\.0015 is not a whole number of steps",
    ),
    ({"dts": (1e-3,), "sample_periods": (0.0,)}, r"sample_periods\[0\]: must be > 0"),
    ({"dts": (3e-3,)}, r"simulation\.t_final: 1 is not a whole number of steps dt = 0\.0003"),
]


@pytest.mark.parametrize(("kwargs", "message"), BAD)
def test_bad_input_names_the_argument(lesson, kwargs, message) -> None:
    short = design_with(lesson, {"simulation.t_final": 1.0})
    with pytest.raises(ScenarioError, match=message):
        sample_period_study(short, **kwargs)


def test_incommensurate_steps_are_rejected(lesson) -> None:
    short = design_with(lesson, {"simulation.t_final": 0.2})
    with pytest.raises(ScenarioError, match=r"dts: the steps share no time grid"):
        sample_period_study(short, dts=(0.05, 0.04), reference_dt=1e-3)


def test_unknown_keyword_arguments_are_rejected(lesson) -> None:
    with pytest.raises(TypeError):
        sample_period_study(lesson, dt=(1e-3,))  # type: ignore[call-arg]
    with pytest.raises(TypeError):
        sample_period_study(lesson, (1e-3,))  # type: ignore[call-arg]
    with pytest.raises(TypeError):
        nominal_zoh_limit(lesson, 1.0)  # type: ignore[call-arg]
