"""Non-ideal conditions in the closed loop (issue 4): actuator saturation in every mode, measurement
noise, the sampled-data method, matched disturbances, projection in a closed-loop run, and the
validation of their scenario keys.

Models compiled here: the lesson (shared with the other test modules) and the robust-variants
scenario with the gradient and projection laws (shared with ``test_variants``). Actuator, noise and
integration settings are run-time inputs of the kernel, so they add no compilation.
"""

from __future__ import annotations

import copy
import math
import re
from typing import Any

import numpy as np
import pytest

import mrac_analysis as ma
from mrac_analysis.exceptions import ScenarioError
from mrac_analysis.scenario import design_with, scenario_text
from mrac_analysis.simulation import Trajectory

# The lesson's peak |u| is 2.57. At 2.0 the actuator saturates about 20 % of the 20 s run and the
# loop stays finite in every mode; at 1.5 it diverges in every mode (the plant's theta2 x1 x2 term
# escapes in finite time once u cannot counter it; scipy's solve_ivp agrees), so 2.0 it is.
LIMIT = 2.0
MODES = ("clip", "freeze", "hedge")
METHODS = ("rk4", "sampled")
SAMPLE_PERIOD = 0.01  # 10 lesson steps of 1e-3
NOISE_STD = [0.01, 0.02]


def sampled(design: ma.Design, period: float = SAMPLE_PERIOD) -> ma.Design:
    return design_with(design, {"simulation.method": "sampled", "simulation.sample_period": period})


def saturating(design: ma.Design, mode: str, method: str) -> ma.Design:
    out = design_with(design, {"actuator.limit": LIMIT, "actuator.mode": mode})
    return sampled(out) if method == "sampled" else out


@pytest.fixture(scope="session")
def saturated_runs(lesson: ma.Design) -> dict[tuple[str, str], Trajectory]:
    return {
        (mode, method): ma.simulate(saturating(lesson, mode, method))
        for mode in MODES
        for method in METHODS
    }


@pytest.fixture(scope="session")
def robust_short() -> ma.Design:
    """robust-variants over 40 s, every step recorded (same compiled model as the full run)."""
    return design_with(
        ma.load_scenario("robust-variants"),
        {"simulation.t_final": 40.0, "simulation.record_every": 1},
    )


def error_model_residual(design: ma.Design, run: Trajectory) -> np.ndarray:
    """``edot - (Am e - b thetatilde^T phi(x))`` at interior samples, central differences for edot.

    The tracking-error equation of lesson section 4. The regressor is evaluated at the true state
    (``Trajectory.phi``), so this holds for noise-free runs.
    """
    dt = design.simulation.dt * design.simulation.record_every
    e = run.e
    edot = (e[2:] - e[:-2]) / (2.0 * dt)
    mismatch = np.einsum("kj,kj->k", run.theta_tilde[1:-1], run.phi[1:-1])
    model = e[1:-1] @ design.reference.Am.T - np.outer(mismatch, design.plant.b)
    return edot - model


# --- actuator saturation -------------------------------------------------------------------------


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("mode", MODES)
def test_actuator_limit_is_respected(saturated_runs, mode: str, method: str) -> None:
    run = saturated_runs[mode, method]
    assert np.all(np.abs(run.u) <= LIMIT)
    # The applied control is the commanded one clipped, bit for bit.
    np.testing.assert_array_equal(run.u, np.clip(run.u_command, -LIMIT, LIMIT))
    m = run.metrics()
    assert m.peak_control <= LIMIT
    assert m.peak_control == LIMIT  # the limit is actually reached...
    assert m.time_saturated > 1.0  # ...for more than a second of the 20 s run
    assert np.all(np.isfinite(run.table()))


@pytest.mark.parametrize("method", METHODS)
def test_freeze_holds_the_estimate_while_saturated(saturated_runs, method: str) -> None:
    """``freeze`` stops the estimator while ``u != u_cmd``; ``clip`` and ``hedge`` keep adapting."""
    for mode in MODES:
        run = saturated_runs[mode, method]
        saturated = run.u != run.u_command
        if method == "rk4":
            # Saturated at both ends of a step: (almost surely) at all four RK4 stages, so a
            # frozen estimator moves by exactly 0.
            steps = np.flatnonzero(saturated[:-1] & saturated[1:])
            moved = np.any(run.theta_hat[steps + 1] != run.theta_hat[steps], axis=1)
        else:
            # At a sample instant the estimator decides on the control it is about to apply.
            ratio = round(SAMPLE_PERIOD / 1e-3)
            steps = np.flatnonzero(saturated & (np.arange(len(run)) % ratio == 0))
            steps = steps[steps > 0]
            moved = np.any(run.theta_hat[steps] != run.theta_hat[steps - 1], axis=1)
        assert steps.size > 100, (mode, steps.size)
        if mode == "freeze":
            assert not np.any(moved)
        else:
            assert np.mean(moved) > 0.9, mode


def test_hedge_keeps_the_error_dynamics_of_the_proof(lesson, saturated_runs) -> None:
    """Hedging ``xm_dot += b (u - u_cmd)`` keeps ``e_dot = Am e - b thetatilde^T phi``; plain
    clipping adds ``b (u - u_cmd)`` to it (lesson section 8.1: clipping breaks the cancellation).

    Central differences at dt = 1e-3 are exact to ``dt^2 / 6 max|e'''|`` (~1e-6 here), hence 1e-5.
    With clipping ``e''`` jumps where saturation starts or ends, so those samples are left out.
    """
    design = saturating(lesson, "hedge", "rk4")
    hedge = error_model_residual(design, saturated_runs["hedge", "rk4"])
    assert np.max(np.abs(hedge)) < 1e-5

    clip_run = saturated_runs["clip", "rk4"]
    clip = error_model_residual(design, clip_run)
    deficit = np.outer(clip_run.u - clip_run.u_command, design.plant.b)[1:-1]
    saturated = clip_run.u != clip_run.u_command
    steady = (saturated[:-2] == saturated[1:-1]) & (saturated[1:-1] == saturated[2:])
    np.testing.assert_allclose(clip[steady], deficit[steady], rtol=0, atol=1e-5)
    assert np.max(np.abs(clip)) > 0.5


# --- matched disturbance -------------------------------------------------------------------------


def test_matched_disturbance_enters_with_u_through_b(robust_short) -> None:
    """``[uncertainty] matched = d(t, x)`` makes ``e_dot = Am e - b (thetatilde^T phi - d)``.

    Tolerance as in the hedge test (central differences at dt = 2e-3: ~1e-5).
    """
    run = ma.simulate(robust_short)
    x1 = run.x[1:-1, 0]
    t = run.t[1:-1]
    d = 1.0 + 0.5 * np.sin(0.5 * t) + 0.1 * x1**3
    residual = error_model_residual(robust_short, run)
    np.testing.assert_allclose(residual, np.outer(d, robust_short.plant.b), rtol=0, atol=5e-5)


# --- measurement noise ---------------------------------------------------------------------------


def noisy(design: ma.Design, seed: int, std: list[float] = NOISE_STD) -> ma.Design:
    return design_with(design, {"uncertainty.noise": {"std": std, "seed": seed}})


def assert_same_run(a: Trajectory, b: Trajectory) -> None:
    np.testing.assert_array_equal(a.table(), b.table())
    np.testing.assert_array_equal(a.u_command, b.u_command)
    np.testing.assert_array_equal(a.sigma, b.sigma)
    assert a.metrics() == b.metrics()


@pytest.mark.parametrize("method", METHODS)
def test_noise_is_reproducible_from_its_seed(lesson, lesson_run, method: str) -> None:
    base = sampled(lesson) if method == "sampled" else lesson
    first = ma.simulate(noisy(base, seed=7))
    again = ma.simulate(noisy(base, seed=7))
    other = ma.simulate(noisy(base, seed=8))
    assert_same_run(first, again)
    assert np.max(np.abs(first.x - other.x)) > 1e-4
    assert np.max(np.abs(first.theta_hat - other.theta_hat)) > 1e-4
    # Zero standard deviation goes through the noisy code path but must change nothing.
    clean = lesson_run if method == "rk4" else ma.simulate(base)
    assert_same_run(ma.simulate(noisy(base, seed=7, std=[0.0, 0.0])), clean)


def test_noise_is_added_to_the_measured_state_only(lesson) -> None:
    """The controller's ``sigma = (x + n - xm)^T P b``: minus the true ``e^T P b`` it is ``n^T P b``
    with standard deviation ``sqrt(sum (Pb_i std_i)^2)``. Over 20001 independent samples the
    sample standard deviation is within 0.5 % (1 / sqrt(2N)) and the mean within
    ``std / sqrt(N)`` = 0.7 % of it; 5 % and 5 standard errors leave a wide margin.
    """
    design = noisy(lesson, seed=3)
    run = ma.simulate(design)
    Pb = design.P @ design.plant.b
    difference = run.sigma - run.e @ Pb
    expected = math.sqrt(float(np.sum((Pb * np.asarray(NOISE_STD)) ** 2)))
    assert np.std(difference) == pytest.approx(expected, rel=0.05)
    assert abs(np.mean(difference)) < 5 * expected / math.sqrt(len(run))
    # Plant and reference model are integrated noise-free: the recorded x is the true state.
    # Its first equation x1' = x2 holds on the samples whatever u is: the trapezoid rule gives
    # x1(t+dt) - x1(t) = dt (x2(t) + x2(t+dt)) / 2 + O(dt^3) (x2 is smooth within each step),
    # measured ~1e-9 per step here, so 1e-6 per step. Had the noise (std 0.01 / 0.02) reached
    # the recorded or integrated state, the residual would be of the noise's size, ~1e-2.
    dt = design.simulation.dt
    x1, x2 = run.x[:, 0], run.x[:, 1]
    kinematics = np.diff(x1) - 0.5 * dt * (x2[1:] + x2[:-1])
    assert np.max(np.abs(kinematics)) < 1e-6


# --- sampled-data method -------------------------------------------------------------------------


@pytest.fixture(scope="session")
def sampled_run(lesson) -> tuple[ma.Design, Trajectory]:
    design = sampled(lesson)
    return design, ma.simulate(design)


def test_sampled_control_and_estimate_are_held_between_samples(sampled_run) -> None:
    design, run = sampled_run
    ratio = design.simulation.sample_ratio
    assert ratio == 10
    k = np.arange(len(run))
    last_sample = k - k % ratio
    np.testing.assert_array_equal(run.u, run.u[last_sample])
    np.testing.assert_array_equal(run.theta_hat, run.theta_hat[last_sample])
    assert np.any(run.u[1:] != run.u[:-1]) and np.any(run.x[1:] != run.x[:-1])


def test_sampled_estimator_is_forward_euler_and_the_control_uses_the_new_estimate(
    sampled_run,
) -> None:
    """Section 8.1: ``thetahat_{k+1} = thetahat_k + Ts Gamma phi(x_k) e_k^T P b``, then (flowchart
    of section 8) the control ``u_k = kx^T x_k + kr r_k - thetahat_{k+1}^T phi(x_k)``; the record at
    ``t_k`` holds ``thetahat_{k+1}``. Both are a handful of floating-point operations: 1e-15.
    """
    design, run = sampled_run
    ratio = design.simulation.sample_ratio
    idx = np.arange(0, len(run), ratio)
    ts = design.simulation.sample_period
    sigma = run.e[idx] @ (design.P @ design.plant.b)
    np.testing.assert_allclose(run.sigma[idx], sigma, rtol=0, atol=1e-15)
    step = run.theta_hat[idx[1:]] - run.theta_hat[idx[:-1]]
    euler = ts * (run.phi[idx[1:]] @ design.gamma.T) * sigma[1:, None]
    np.testing.assert_allclose(step, euler, rtol=0, atol=1e-15)
    assert np.max(np.abs(step)) > 1e-3
    control = (
        run.x[idx] @ design.gains.kx
        + design.gains.kr * run.r[idx]
        - np.einsum("kj,kj->k", run.theta_hat[idx], run.phi[idx])
    )
    np.testing.assert_allclose(run.u_command[idx], control, rtol=0, atol=1e-14)


# --- projection in a closed-loop run -------------------------------------------------------------


def loop_norm(theta: np.ndarray) -> float:
    """The summation order of the projection's own loop, so "inside" means the same thing."""
    acc = 0.0
    for value in theta:
        acc += float(value) * float(value)
    return math.sqrt(acc)


PROJECTION_SETS: list[tuple[str, dict[str, Any]]] = [
    ("ball smooth", {"bound": 1.5}),
    ("ball exact", {"bound": 1.5, "method": "exact"}),
    ("box smooth", {"lower": [-0.5, -1.0], "upper": [1.5, 0.5]}),
    ("box exact", {"lower": [-0.5, -1.0], "upper": [1.5, 0.5], "method": "exact"}),
]


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize(("label", "options"), PROJECTION_SETS, ids=[s[0] for s in PROJECTION_SETS])
def test_projection_never_leaves_its_set_in_closed_loop(
    robust_short, label: str, options: dict[str, Any], method: str
) -> None:
    """On robust-variants the gradient estimate drifts past 4 within 40 s; projected, every step
    (RK4, or a coarse 0.05 s forward-Euler estimator) stays in the set, exactly."""
    changes: dict[str, Any] = {"adaptation.law": "projection"}
    changes.update({f"adaptation.{k}": v for k, v in options.items()})
    design = design_with(robust_short, changes)
    if method == "sampled":
        design = sampled(design, period=0.05)
    run = ma.simulate(design)
    theta = run.theta_hat
    if "bound" in options:
        bound = options["bound"]
        norms = np.array([loop_norm(th) for th in theta])
        assert np.all(norms <= bound)
        assert run.metrics().max_theta_hat_norm <= bound
        assert norms.max() > 0.99 * bound  # the set is reached: the projection is active
    else:
        lower, upper = np.asarray(options["lower"]), np.asarray(options["upper"])
        assert np.all((lower <= theta) & (theta <= upper))
        assert theta[:, 0].max() > upper[0] - 0.01 * (upper[0] - lower[0])


# --- bad input through the scenario loader -------------------------------------------------------

DELETE = object()


def edited(document: dict[str, Any], changes: dict[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(document)
    for dotted, value in changes.items():
        *tables, leaf = dotted.split(".")
        node = out
        for table in tables:
            node = node.setdefault(table, {})
        if value is DELETE:
            node.pop(leaf, None)
        else:
            node[leaf] = value
    return out


NAN, INF = float("nan"), float("inf")
SIGMA = {"adaptation.law": "sigma"}
EMOD = {"adaptation.law": "e-mod"}
DEADZONE = {"adaptation.law": "dead-zone"}
PROJ = {"adaptation.law": "projection"}
SAMPLED = {"simulation.method": "sampled"}
BAD_INPUT: list[tuple[dict[str, Any], str]] = [
    *[({**SIGMA, "adaptation.sigma": v}, "adaptation.sigma") for v in (-0.1, NAN, "0.1", True)],
    ({**SIGMA}, "adaptation.sigma"),
    *[({**EMOD, "adaptation.mu": v}, "adaptation.mu") for v in (-1.0, INF, "1")],
    *[({**DEADZONE, "adaptation.dead_zone": v}, "adaptation.dead_zone") for v in (-0.1, NAN)],
    *[({**PROJ, "adaptation.bound": v}, "adaptation.bound") for v in (0.0, -2.0, INF, "2")],
    ({**PROJ, "adaptation.lower": [0.0, 0.0], "adaptation.upper": [1.0, 0.0]}, "adaptation.upper"),
    ({**PROJ, "adaptation.lower": [2.0, 0.0], "adaptation.upper": [1.0, 1.0]}, "adaptation.upper"),
    ({**PROJ, "adaptation.lower": [0.0, 0.0]}, "adaptation.upper"),
    (
        {**PROJ, "adaptation.bound": 0.5, "adaptation.initial_estimate": [1.0, 0.0]},
        "adaptation.initial_estimate",
    ),
    # A law's parameter given to another law is an error, never ignored.
    ({"adaptation.sigma": 0.1}, "adaptation.sigma"),
    ({**SIGMA, "adaptation.sigma": 0.1, "adaptation.bound": 2.0}, "adaptation.bound"),
    ({**PROJ, "adaptation.bound": 2.0, "adaptation.mu": 0.5}, "adaptation.mu"),
    ({**DEADZONE, "adaptation.dead_zone": 0.1, "adaptation.sigma": 0.1}, "adaptation.sigma"),
    ({**EMOD, "adaptation.mu": 0.5, "adaptation.dead_zone": 0.1}, "adaptation.dead_zone"),
    ({"adaptation.law": "sigm"}, "adaptation.law"),
    *[({"actuator.limit": v}, "actuator.limit") for v in (0.0, -1.0, NAN, INF, "5", True)],
    ({"actuator.limit": 2.0, "actuator.mode": "saturate"}, "actuator.mode"),
    ({"actuator.mode": "hedge"}, "actuator.mode"),
    ({"actuator.limit": 2.0, "actuator.rate": 1.0}, "actuator.rate"),
    ({**SAMPLED, "simulation.sample_period": 0.0015}, "simulation.sample_period"),
    ({**SAMPLED, "simulation.sample_period": 0.0005}, "simulation.sample_period"),
    ({**SAMPLED, "simulation.sample_period": 0.0}, "simulation.sample_period"),
    ({**SAMPLED}, "simulation.sample_period"),
    ({"simulation.sample_period": 0.01}, "simulation.sample_period"),
    ({"simulation.method": "euler"}, "simulation.method"),
    ({"simulation.record_every": 0}, "simulation.record_every"),
    ({"uncertainty.noise": 0.01}, "uncertainty.noise"),
    ({"uncertainty.noise": {"std": [0.01, -0.01]}}, "uncertainty.noise.std"),
    ({"uncertainty.noise": {"std": [0.01]}}, "uncertainty.noise.std"),
    *[
        ({"uncertainty.noise": {"std": [0.01, 0.01], "seed": v}}, "uncertainty.noise.seed")
        for v in (-1, 1.5, True)
    ],
    ({"uncertainty.noise": {"std": [0.01, 0.01], "mean": 0.0}}, "uncertainty.noise.mean"),
    ({"uncertainty.unmatched": ["0"]}, "uncertainty.unmatched"),
    ({"uncertainty.matched": "theta1*x1"}, "uncertainty.matched"),
    ({"uncertainty.matched": "u*x1"}, "uncertainty.matched"),
    ({"uncertainty.matched": "sin(x1"}, "uncertainty.matched"),
    ({"uncertainty.additive": "0"}, "uncertainty.additive"),
]


SHORT_BOX = pytest.param(
    {**PROJ, "adaptation.lower": [0.0], "adaptation.upper": [1.0]},
    "adaptation.lower",
    id="adaptation.lower-short-box",
)


@pytest.mark.parametrize(
    ("changes", "key"),
    [
        *[pytest.param(c, k, id=f"{k}-{i}") for i, (c, k) in enumerate(BAD_INPUT)],
        SHORT_BOX,
    ],
)
def test_bad_input_names_the_key(lesson, changes: dict[str, Any], key: str) -> None:
    with pytest.raises(ScenarioError, match=rf"{re.escape(key)}\b"):
        ma.load_scenario(edited(lesson.document, changes))


def test_bad_input_in_a_toml_file_names_the_file_and_the_key(tmp_path) -> None:
    text, _ = scenario_text()
    path = tmp_path / "saturated.toml"
    path.write_text(text + '\n[actuator]\nlimit = 2.0\nmode = "hedging"\n')
    with pytest.raises(ScenarioError, match=r"saturated\.toml: actuator\.mode: .*'hedge'"):
        ma.load_scenario(path)


def test_unknown_law_has_a_did_you_mean(lesson) -> None:
    with pytest.raises(ScenarioError, match=r"did you mean 'dead-zone'"):
        ma.load_scenario(edited(lesson.document, {"adaptation.law": "deadzone"}))
