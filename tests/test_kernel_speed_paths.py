"""The fast paths of issue 6 compute exactly what the slow paths compute.

* the Monte Carlo batch kernel (numba ``prange``, and its serial twin for Dask workers) gives
  bit-identical metrics, final states and statuses to one recorded run per parameter set;
* the kernel's ``P`` (scipy, no ``control`` import) is the certificate's ``control.lyap`` ``P``;
* sweep edits applied to the kernel inputs equal a full ``design_with`` rebuild;
* the generated model shares the plant's and the regressor's transcendental calls without
  changing a bit, the regressor a run records is its exact replay, and a noise of zero
  standard deviation reproduces the noise-free run.

No timing here: speed is shown by ``benchmarks/bench_simulation.py``.
"""

from __future__ import annotations

import dataclasses
import importlib.util

import numpy as np
import pytest

import mrac_analysis as ma
from mrac_analysis.exceptions import ScenarioError
from mrac_analysis.scenario import design_with
from mrac_analysis.simulation import run as R

SHORT = {"simulation.t_final": 3.0}


@pytest.fixture(scope="module")
def short_lesson(lesson):
    return design_with(lesson, SHORT)


def _inputs(design, draws):
    base = R.kernel_inputs(design)
    return [R.edited_inputs(design, changes, base) for changes in draws]


def _assert_batch_matches_single(design, draws, *, parallel=True, threads=2):
    inputs = _inputs(design, draws)
    kernel = R.kernel_for(design)
    batch = R.BatchInputs.stack(inputs)
    result = R.run_batch(kernel, batch, threads=threads, parallel=parallel)
    for j, item in enumerate(inputs):
        raw = R.run_raw(design, item)
        assert result.ok(j) == raw.ok
        np.testing.assert_array_equal(result.status[j], [raw.failed_step, raw.failed_signal])
        np.testing.assert_array_equal(result.metrics[j], raw.metrics)
        if raw.ok:
            np.testing.assert_array_equal(result.final[j], raw.z[-1])
            single = R.run_metrics(design, raw, theta=item.theta)
            t_final = design.simulation.t_final
            assert R.batch_metrics(kernel, batch, result, j, t_final=t_final) == single
    return result


THETA_DRAWS = [
    {"plant.parameters.theta1": 1.2, "plant.parameters.theta2": -0.4},
    {"plant.parameters.theta1": 0.3, "plant.parameters.theta2": 0.9},
    {"plant.parameters.theta1": -2.0, "plant.parameters.theta2": -1.5},
    {"plant.parameters.theta1": 1.7, "plant.parameters.theta2": 0.0},
    {"adaptation.gamma": [30.0, 2.0], "plant.initial_state": [-0.5, 1.0]},
]


@pytest.mark.parametrize("parallel", [True, False], ids=["prange", "serial"])
def test_batch_is_bit_identical_to_single_runs(short_lesson, parallel):
    _assert_batch_matches_single(short_lesson, THETA_DRAWS, parallel=parallel)


def test_batch_results_do_not_depend_on_threads_or_split(short_lesson):
    kernel = R.kernel_for(short_lesson)
    batch = R.BatchInputs.stack(_inputs(short_lesson, THETA_DRAWS))
    whole = R.run_batch(kernel, batch, threads=2)
    one = R.run_batch(kernel, batch, threads=1)
    parts = [R.run_batch(kernel, batch.rows(i, i + 2)) for i in range(0, len(batch), 2)]
    np.testing.assert_array_equal(one.final, whole.final)
    np.testing.assert_array_equal(one.metrics, whole.metrics)
    np.testing.assert_array_equal(np.vstack([p.metrics for p in parts]), whole.metrics)
    np.testing.assert_array_equal(np.vstack([p.final for p in parts]), whole.final)


def test_batch_reports_nonfinite_runs_like_single_runs(short_lesson):
    draws = [{"adaptation.gamma": [1e9, 1e9]}, {"adaptation.gamma": [8.0, 8.0]}]
    design = design_with(short_lesson, {"simulation.dt": 0.01})
    result = _assert_batch_matches_single(design, draws)
    assert not result.ok(0) and result.ok(1)
    status = R.batch_status(design, result, 0)
    raw = R.run_raw(design, _inputs(design, draws)[0])
    error = R.nonfinite_error(design, raw)
    assert status == f"non-finite at t={error.time:.6g} ({error.signal})"


NONIDEAL = {
    "sampled": {"simulation.method": "sampled", "simulation.sample_period": 0.01},
    "noise": {"uncertainty.noise": {"std": [0.01, 0.02], "seed": 5}},
    "hedge": {"actuator.limit": 2.0, "actuator.mode": "hedge"},
    "projection": {"adaptation.law": "projection", "adaptation.bound": 1.0},
    "sigma": {"adaptation.law": "sigma", "adaptation.sigma": 0.05},
}


@pytest.mark.parametrize("name", list(NONIDEAL))
def test_batch_matches_single_runs_off_the_ideal_path(short_lesson, name):
    design = design_with(short_lesson, NONIDEAL[name])
    _assert_batch_matches_single(design, THETA_DRAWS[:3])


def test_kernel_P_is_the_certificates_P(lesson):
    """Bit-identical when python-control solves with scipy (no slycot installed)."""
    if importlib.util.find_spec("slycot") is not None:
        pytest.skip("with slycot, control.lyap uses SB03MD and may differ at rounding level")
    np.testing.assert_array_equal(R.kernel_lyapunov_matrix(lesson), lesson.P)
    np.testing.assert_allclose(
        R.kernel_lyapunov_matrix(lesson), [[29 / 24, 1 / 8], [1 / 8, 5 / 24]], rtol=1e-14
    )


FAST_EDITS = [
    {"plant.parameters.theta1": 0.7},
    {"plant.parameters.theta2": 3, "plant.parameters.theta1": -1.0},
    {"plant.initial_state": [0.1, 0.2]},
    {"reference_model.initial_state": [0.5, -0.5]},
    {"adaptation.initial_estimate": [1.0, -1.0]},
    {"adaptation.gamma": 3.5},
    {"adaptation.gamma": [2.0, 5.0]},
    {"adaptation.gamma": [[4.0, 1.0], [1.0, 3.0]]},
    {"actuator.limit": 2.5},
]


def _fields_equal(a, b):
    for field in dataclasses.fields(a):
        left, right = getattr(a, field.name), getattr(b, field.name)
        if isinstance(left, np.ndarray):
            np.testing.assert_array_equal(left, right, err_msg=field.name)
        else:
            assert left == right, field.name


@pytest.mark.parametrize("changes", FAST_EDITS, ids=lambda c: ",".join(c))
def test_fast_edit_equals_design_with(lesson, changes):
    fast = R.edited_inputs(lesson, changes)
    assert fast is not None
    _fields_equal(fast, R.kernel_inputs(design_with(lesson, changes)))


LAW_EDITS = [
    ({"adaptation.law": "sigma", "adaptation.sigma": 0.1}, {"adaptation.sigma": 0.4}),
    ({"adaptation.law": "e-mod", "adaptation.mu": 0.1}, {"adaptation.mu": 2}),
    ({"adaptation.law": "projection", "adaptation.bound": 2.0}, {"adaptation.bound": 0.5}),
    ({"adaptation.law": "dead-zone", "adaptation.dead_zone": 0.01}, {"adaptation.smooth": True}),
]


@pytest.mark.parametrize(("law", "changes"), LAW_EDITS, ids=lambda c: ",".join(c))
def test_fast_law_option_edit_equals_design_with(lesson, law, changes):
    design = design_with(lesson, law)
    fast = R.edited_inputs(design, changes)
    assert fast is not None
    _fields_equal(fast, R.kernel_inputs(design_with(design, changes)))


@pytest.mark.parametrize(
    "changes",
    [
        {"command.r": "0"},
        {"adaptation.law": "sigma"},
        {"simulation.dt": 0.002},
        {"adaptation.Q": 2},
    ],
    ids=lambda c: ",".join(c),
)
def test_structural_edits_take_the_slow_path(lesson, changes):
    assert R.edited_inputs(lesson, changes) is None


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"adaptation.gamma": -1.0}, "adaptation.gamma: must be positive definite"),
        ({"adaptation.gamma": [1.0, float("nan")]}, "adaptation.gamma[1]"),
        ({"plant.parameters.theta1": "big"}, "plant.parameters.theta1: expected a number"),
        ({"plant.initial_state": [1.0]}, "plant.initial_state: expected 2 entries"),
        ({"actuator.limit": 0.0}, "actuator.limit: must be > 0"),
    ],
)
def test_fast_edits_validate_like_a_scenario_file(lesson, changes, message):
    with pytest.raises(ScenarioError, match=message.replace("[", r"\[")):
        R.edited_inputs(lesson, changes)
    with pytest.raises(ScenarioError, match=message.replace("[", r"\[")):
        design_with(lesson, changes)


def test_fast_edit_checks_the_projection_set(lesson):
    design = design_with(lesson, {"adaptation.law": "projection", "adaptation.bound": 1.0})
    with pytest.raises(ScenarioError, match="outside the projection ball"):
        R.edited_inputs(design, {"adaptation.initial_estimate": [2.0, 0.0]})
    with pytest.raises(ScenarioError, match="outside the projection ball"):
        R.edited_inputs(design, {"adaptation.bound": 0.1, "adaptation.initial_estimate": [0.5, 0]})


def test_shared_calls_keep_the_generated_model_exact(lesson):
    from mrac_analysis.simulation.codegen import model_source

    text = model_source(lesson).text
    assert "calls[0] = math.sin(x[0])" in text
    assert "out[1] = u + theta[0]*calls[0] + theta[1]*x[0]*x[1]" in text
    assert "out[0] = calls[0]" in text
    traj = ma.simulate(lesson)
    np.testing.assert_array_equal(traj.phi[:, 0], np.sin(traj.x[:, 0]))


@pytest.mark.parametrize(
    "changes",
    [{}, {"simulation.method": "sampled", "simulation.sample_period": 0.01}],
    ids=["rk4-recorded", "sampled-replayed"],
)
def test_the_recorded_regressor_is_the_replayed_one(short_lesson, changes):
    """The kernel records phi where its control computed it at the sample (K_RECORD_PHI); an
    exact replay through ``regressor_samples`` over the record is the independent source."""
    design = design_with(short_lesson, changes)
    raw = R.run_raw(design)
    kernel = raw.kernel
    assert (raw.phi is not None) == (not changes)
    x = np.ascontiguousarray(raw.z[:, : design.plant.n_states])
    r = np.ascontiguousarray(raw.aux[:, kernel.AUX_R])
    replay = np.empty((x.shape[0], design.plant.n_parameters))
    kernel.regressor_samples(x, r, np.ascontiguousarray(raw.t), replay)
    traj = ma.simulate(design)
    np.testing.assert_array_equal(traj.phi, replay)
    assert traj.phi.flags.c_contiguous
    if raw.phi is not None:
        np.testing.assert_array_equal(raw.phi, replay)
        assert raw.aux.shape[1] == kernel.N_AUX


@pytest.mark.parametrize("method", ["rk4", "sampled"])
def test_zero_noise_reproduces_the_noise_free_run(short_lesson, method):
    """Guards the kernel's two measurement paths (noise-free reads the state directly)."""
    base = {"simulation.method": method}
    if method == "sampled":
        base["simulation.sample_period"] = 0.01
    clean = ma.simulate(design_with(short_lesson, base))
    zero = {**base, "uncertainty.noise": {"std": [0.0, 0.0], "seed": 1}}
    noisy = ma.simulate(design_with(short_lesson, zero))
    np.testing.assert_array_equal(clean.table(), noisy.table())
    np.testing.assert_array_equal(clean.sigma, noisy.sigma)
    assert clean.metrics() == noisy.metrics()


def test_kernel_source_binds_one_law(lesson):
    source = R.kernel_source_for(lesson)
    assert source.law == "gradient"
    assert "gradient_update" in source.text
    assert "projection_update" not in source.text
    other = R.kernel_source_for(
        design_with(lesson, {"adaptation.law": "e-mod", "adaptation.mu": 1})
    )
    assert other.digest != source.digest


def test_each_structure_has_its_kernel_and_refuses_the_others(lesson):
    """The integrator, actuator mode and noise are compiled in: inputs of another structure are
    refused by the Python wrappers and, as a second line, by the compiled kernel itself."""
    short = design_with(lesson, {"simulation.t_final": 1.0})
    sampled = design_with(short, {"simulation.method": "sampled", "simulation.sample_period": 0.01})
    hedged = design_with(short, {"actuator.limit": 2.0, "actuator.mode": "hedge"})
    noisy = design_with(short, {"uncertainty.noise": {"std": [0.01, 0.01], "seed": 1}})
    digests = {R.kernel_source_for(d).digest for d in (short, sampled, hedged, noisy)}
    assert len(digests) == 4
    kernel = R.kernel_for(short)
    for other in (sampled, hedged, noisy):
        inputs = R.kernel_inputs(other)
        with pytest.raises(ValueError, match="the kernel was compiled for"):
            R.check_structure(kernel, inputs)
        with pytest.raises(ValueError, match="do not match the structure"):
            kernel.run(
                *inputs.arguments(),
                np.empty(200),
                np.empty((200, 6)),
                np.empty((200, kernel.N_AUX)),
                np.zeros(kernel.N_METRICS),
                np.zeros(2, dtype=np.int64),
            )
        with pytest.raises(ValueError, match="the kernel was compiled for"):
            R.run_batch(kernel, R.BatchInputs.stack([inputs]))
