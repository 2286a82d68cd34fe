"""Concurrent learning (issue 14): the stack algorithm, the rate bound, noise, the done-when
ratios and the certificate's JSON.

Independent sources: the stack is rebuilt here in plain numpy (``np.polyfit`` for the
derivative, ``np.linalg.eigvalsh`` for every replacement) from the recorded run; the rate bound is
checked against ``scipy.linalg.expm`` of the linear error dynamics a constant stack gives.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

import mrac_analysis as ma
from mrac_analysis.certificates.rank_condition import measured_rate, rank_condition_certificate
from mrac_analysis.certificates.stack_history import stack_history
from mrac_analysis.exceptions import ScenarioError
from mrac_analysis.laws._kernels import law_context
from mrac_analysis.laws.concurrent_kernels import H_COUNT
from mrac_analysis.scenario import design_with

LAW = {"adaptation.law": "concurrent-learning"}
ZERO = {"command.r": "0"}


@pytest.fixture(scope="module")
def zero_cl(lesson: ma.Design) -> tuple[ma.Design, ma.Trajectory]:
    design = design_with(lesson, {**LAW, **ZERO})
    return design, ma.simulate(design)


@pytest.fixture(scope="module")
def nominal_cl(lesson: ma.Design) -> tuple[ma.Design, ma.Trajectory]:
    design = design_with(lesson, LAW)
    return design, ma.simulate(design)


def numpy_stack(design: ma.Design, run: ma.Trajectory) -> list[tuple[float, int]]:
    """Chowdhary & Johnson's algorithm, written again from the law's docstring in numpy: the
    events ``(sample time, slot)`` and the final stack rows ``(t_j, phi_j, Delta_j)``."""
    law = design.law
    size, d, novelty = int(law.stack_size), int(law.delay), law.novelty
    A, b = design.plant.A, design.plant.b
    b_pinv = b / (b @ b)
    t, x, u, phi = run.t, run.x, run.u, run.phi
    rows: list[tuple[float, np.ndarray, float]] = []
    events: list[tuple[float, int]] = []
    last = np.zeros(phi.shape[1])
    lam = 0.0
    for c in range(d, t.shape[0] - 1 - d):  # post_step runs after steps 0 .. N-2
        f = phi[c]
        if not f @ f > 0 or (events and np.sum((f - last) ** 2) < novelty**2 * (f @ f)):
            continue
        last = f.copy()
        window = slice(c - d, c + d + 1)
        xdot = np.array([np.polyfit(t[window] - t[c], x[window, i], 1)[0] for i in range(2)])
        delta = float(b_pinv @ (xdot - A @ x[c]) - u[c])
        if len(rows) < size:
            slot = len(rows)
            rows.append((t[c], f, delta))
        else:
            S = sum(np.outer(r[1], r[1]) for r in rows)
            trials = [
                np.linalg.eigvalsh(S - np.outer(r[1], r[1]) + np.outer(f, f))[0] for r in rows
            ]
            slot = int(np.argmax(trials))
            if not trials[slot] > lam:
                continue
            rows[slot] = (t[c], f, delta)
        events.append((float(t[c]), slot))
        if len(rows) >= 2:
            lam = max(float(np.linalg.eigvalsh(sum(np.outer(r[1], r[1]) for r in rows))[0]), 0.0)
    return events, rows


def test_stack_matches_an_independent_numpy_implementation(zero_cl) -> None:
    """Same events (sample times and slots) and the same final stack; Delta_j to 1e-9 (the
    kernel's slope formula against np.polyfit, both exact for a line)."""
    design, run = zero_cl
    events, rows = numpy_stack(design, run)
    history = stack_history(design, run)
    assert [(ev.sampled, ev.slot) for ev in history.events] == [
        (pytest.approx(t, abs=1e-12), s) for t, s in events
    ]
    assert len(events) > 20  # the stack filled and points were replaced
    np.testing.assert_allclose(history.stack.t, [r[0] for r in rows], atol=1e-12)
    np.testing.assert_allclose(history.stack.phi, [r[1] for r in rows], rtol=1e-14)
    np.testing.assert_allclose(history.stack.delta, [r[2] for r in rows], rtol=1e-9, atol=1e-9)
    # lambda_min never decreases, and equals numpy's at the end
    assert np.all(np.diff(history.lambda_min) >= 0)
    S = sum(np.outer(r[1], r[1]) for r in rows)
    assert history.stack.lambda_min == pytest.approx(np.linalg.eigvalsh(S)[0], rel=1e-12)


def test_the_replay_is_the_stack_the_kernel_used(zero_cl) -> None:
    """The recorded estimate moves as the law does with the replayed stack: the finite
    difference of thetahat over a step against Gamma (phi sigma - gamma_c (S thetahat - v)) at
    its start (RK4 against Euler: agreement to 1 % of the rate, while a missing or extra stack
    point changes the rate by its whole stack term)."""
    design, run = zero_cl
    history = stack_history(design, run)
    event_t = np.array([ev.t for ev in history.events])
    gamma, gc = design.gamma, design.law.gamma_c
    checked = 0
    for k in range(200, 3000, 7):
        # the events at post_step k (time t_k) act from step k + 1 on
        j = int(np.searchsorted(event_t, run.t[k], side="left")) - 1
        if j < 0:
            continue
        S, v = history.S_events[j], history.v_events[j]
        rate = gamma @ (run.phi[k] * run.sigma[k] - gc * (S @ run.theta_hat[k] - v))
        step = (run.theta_hat[k + 1] - run.theta_hat[k]) / (run.t[k + 1] - run.t[k])
        scale = np.linalg.norm(gamma @ (gc * (S @ run.theta_hat[k] - v)))
        assert np.linalg.norm(step - rate) <= 0.01 * max(np.linalg.norm(rate), scale), k
        checked += 1
    assert checked > 300


def test_a_constant_stack_gives_linear_error_dynamics_with_an_eigenvalue_rate() -> None:
    """With sigma = 0 and a fixed stack of exact Delta_j = theta^T phi_j, the update is
    -gamma_c Gamma S thetatilde; its solution decays at the slowest eigenvalue of
    gamma_c Gamma S (expm), which for Gamma = g I is the certificate's guaranteed rate
    gamma_c lambda_min(S) lambda_min(Gamma) (c / 2 with the stack's share of c)."""
    from mrac_analysis.laws.concurrent import ConcurrentLearning

    theta = np.array([1.2, -0.4])
    stack_phi = np.array([[0.7, 0.2], [0.3, -0.5], [0.1, 0.05]])
    law = ConcurrentLearning(stack_size=3, gamma_c=0.7)
    layout = law.layout(2, 2)
    state = law.initial_state(2, 2)
    S = stack_phi.T @ stack_phi
    state[H_COUNT] = 3
    state[layout.s : layout.v] = S.reshape(-1)
    state[layout.v : layout.last] = stack_phi.T @ (stack_phi @ theta)
    g = 8.0
    gamma = g * np.eye(2)
    theta_hat = np.array([0.1, 0.3])
    out = np.empty(2)
    params = law.pack(2)
    law.update(law_context(theta_hat, np.zeros(2), np.zeros(2), 0.0, gamma, params, state=state),
               out)  # fmt: skip
    np.testing.assert_allclose(out, -0.7 * gamma @ S @ (theta_hat - theta), rtol=1e-13)
    M = 0.7 * gamma @ S
    slowest = float(np.min(np.linalg.eigvals(M).real))
    assert slowest == pytest.approx(0.7 * g * np.linalg.eigvalsh(S)[0], rel=1e-12)
    # theta tilde along the slowest eigenvector of the solution decays at exactly that rate
    _, vecs = np.linalg.eigh(S)
    t = np.linspace(0.0, 3.0, 301)
    error = np.array([np.linalg.norm(expm(-M * tk) @ vecs[:, 0]) for tk in t])
    assert measured_rate(t, error + 1e-300, 0.0) == pytest.approx(slowest, rel=1e-9)


def test_done_when_ratios(lesson: ma.Design, zero_cl, nominal_cl) -> None:
    """Issue 14's numbers, estimated derivatives: zero command >= 100x smaller final
    ||thetatilde|| than the gradient law, nominal >= 10x; final tracking error within 2x the
    gradient law's on the nominal lesson, and with zero command within 2x of the ideal
    controller's (thetahat = theta held: with zero command the gradient law's wrong estimate
    makes the loop decay faster than the reference model it is meant to follow)."""
    for (_, run), extra, factor in ((zero_cl, ZERO, 100.0), (nominal_cl, {}, 10.0)):
        gradient = ma.simulate(design_with(lesson, extra)).metrics()
        cl = run.metrics()
        assert cl.final_parameter_error * factor <= gradient.final_parameter_error
        if not extra:
            assert cl.final_tracking_error <= 2.0 * gradient.final_tracking_error
    ideal = design_with(
        lesson,
        {**ZERO, "adaptation.initial_estimate": [1.2, -0.4], "adaptation.gamma": [1e-9, 1e-9]},
    )
    ideal_e = ma.simulate(ideal).metrics().final_tracking_error
    assert zero_cl[1].metrics().final_tracking_error <= 2.0 * ideal_e


@pytest.mark.parametrize("std", [1e-4, 1e-3])
def test_noise_degrades_gracefully(lesson: ma.Design, std: float) -> None:
    """Measurement noise of standard deviation s reaches Delta_j through the derivative as
    s / (dt sqrt(D)), D = d (d + 1) (2 d + 1) / 3 (the least-squares slope's variance), and
    through phi(x_meas) as about ||theta|| s; the final ||thetatilde|| stays below the
    noise-free floor plus (1 / lambda_S) sum_j ||phi_j|| 4 sigma_delta (a 4-sigma bound on every
    |delta_j|), and the estimate still converges."""
    design = design_with(
        lesson, {**LAW, **ZERO, "uncertainty.noise": {"std": [std, std], "seed": 3}}
    )
    run = ma.simulate(design)
    history = stack_history(design, run)
    d, dt = int(design.law.delay), design.simulation.dt
    sigma_delta = std / (dt * math.sqrt(d * (d + 1) * (2 * d + 1) / 3)) + 1.3 * std
    floor = 2e-4  # the noise-free run ends at 1.2e-4
    lam = history.stack.lambda_min
    bound = floor + np.sum(np.linalg.norm(history.stack.phi, axis=1)) * 4 * sigma_delta / lam
    final = run.metrics().final_parameter_error
    assert final <= bound
    assert final < 0.1 * np.linalg.norm(design.plant.theta)  # the gradient law ends at 1.43
    errors = np.abs(history.stack.delta - history.stack.phi @ design.plant.theta)
    assert np.max(errors) <= 4 * sigma_delta + 2e-4


def test_certificate_and_json_keys(tmp_path: Path) -> None:
    """certify --json of a concurrent-learning lesson has the issue's keys, verified, with the
    guaranteed rate below the measured one; a gradient scenario has no such entry."""
    text = (Path(ma.__file__).parent / "scenarios" / "lesson-18-2.toml").read_text()
    path = tmp_path / "cl.toml"
    path.write_text(text.replace('law = "gradient"', 'law = "concurrent-learning"')
                    .replace('r = "0.8*sin(0.7*t) + 0.35*sin(1.9*t)"', 'r = "0"'))  # fmt: skip
    out = subprocess.run(
        [sys.executable, "-m", "mrac_analysis", "certify", str(path), "--json"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    entry = json.loads(out.stdout)["concurrent_learning"]
    for key in ("rank_condition", "lambda_min", "holds_from", "guaranteed_rate",
                "measured_rate", "verified"):  # fmt: skip
        assert key in entry
    assert entry["verified"] and entry["rank_condition"]
    assert 0 < entry["guaranteed_rate"] <= entry["measured_rate"]
    assert entry["lambda_min"] == pytest.approx(entry["lambda_min_cvxpy"], rel=1e-5)


def test_no_rank_condition_entry_for_other_laws(lesson: ma.Design, lesson_run) -> None:
    result = ma.certify(lesson, trajectory=lesson_run)
    assert "rank_condition" not in result.certificates


def test_oracle_certificate_bound(zero_cl) -> None:
    """With exact derivatives the bound has no ball and the run stays below its envelope."""
    design, _ = zero_cl
    oracle = design_with(design, {"adaptation.xdot": "exact"})
    cert = rank_condition_certificate(oracle, ma.simulate(oracle), use_cvxpy=False)
    assert cert.oracle and cert.ball == 0.0 and cert.bound_holds and cert.verified
    assert cert.measured_rate >= cert.guaranteed_rate > 0


# The direct form (wing rock, Lambda = 3 unknown): the stack's unknowns are [w*; 1/Lambda].
WING = {**LAW, "adaptation.gamma_c": 0.3}


@pytest.fixture(scope="module")
def wing() -> ma.Design:
    return ma.load_scenario("wing-rock-direct")


def test_direct_form_oracle_stack_rows_satisfy_the_matching_identity(wing: ma.Design) -> None:
    """Every recorded point of the oracle's stack satisfies psi_j^T [w*; 1/Lambda] = Delta_j,
    i.e. u_j + w*^T omega_j = y_j / Lambda with y_j = b^+ (xdot_j - Am x_j - bm r_j), the
    matching conditions A + b Lambda kx*^T = Am, b Lambda kr* = bm at the plant's true values
    (rounding only: 1e-12 of the row's scale)."""
    design = design_with(wing, {**WING, "adaptation.xdot": "exact"})
    hist = stack_history(design, ma.simulate(design))
    truth = np.append(design.plant.theta, 1.0 / 3.0)
    rows = hist.stack.phi
    assert rows.shape[1] == design.plant.n_parameters + 1
    residual = rows @ truth - hist.stack.delta
    scale = np.abs(rows) @ np.abs(truth) + np.abs(hist.stack.delta)
    assert np.all(np.abs(residual) <= 1e-12 * scale)


def test_direct_form_estimated_rows_against_the_plants_derivative(wing: ma.Design) -> None:
    """With estimated derivatives y_j comes from the least-squares slope of recorded states: it
    differs from the exact y_j = b^+ (f(x_j, u_j) - Am x_j - bm r_j), computed here from the
    declared equations, by the smoother's error only (here under 2 % of max |y|; the state is
    smooth between samples, but u jumps at the first sample and the plant is cubic)."""
    design = design_with(wing, WING)
    run = ma.simulate(design)
    stack = stack_history(design, run).stack
    k = np.searchsorted(run.t, stack.t - 1e-9)
    phi, p = run.x[k, 0], run.x[k, 1]
    L, th = 3.0, (0.2314, 0.6918, -0.6245, 0.0095, 0.0214)
    u = -stack.delta
    pdot = L * (u + th[0] * phi + th[1] * p + th[2] * np.abs(phi) * p + th[3] * np.abs(p) * p
                + th[4] * phi**3)  # fmt: skip
    r = run.r[k]
    y_exact = pdot - (-4.0 * phi - 2.0 * p) - 4.0 * r  # b = [0, 1]: b^+ picks the second row
    y_stack = -stack.phi[:, -1]
    assert np.max(np.abs(y_stack - y_exact)) <= 0.02 * np.max(np.abs(y_exact))


def test_direct_form_converges_without_losing_tracking(wing: ma.Design) -> None:
    """Wing rock with estimated derivatives: the whole estimate [Theta; kx; kr] ends >= 100x
    closer to w* than the gradient law's (measured 182x), the final tracking error is no worse
    than the gradient law's (measured 0.005x), and mu ends within 1 % of 1/Lambda = 1/3."""
    gradient = ma.simulate(wing).metrics()
    design = design_with(wing, WING)
    run = ma.simulate(design)
    cl = run.metrics()
    assert cl.final_parameter_error * 100.0 <= gradient.final_parameter_error
    assert cl.final_tracking_error <= gradient.final_tracking_error
    hist = stack_history(design, run)
    assert hist.mu is not None and hist.mu[-1] == pytest.approx(1.0 / 3.0, rel=0.01)


def test_direct_form_certificate(wing: ma.Design) -> None:
    """The rank condition on [omega; -y] holds, cvxpy agrees, and ||wtilde|| stays under the
    envelope built from V + |Lambda| mutilde^2 / gamma_mu (module docstring of rank_condition)."""
    design = design_with(wing, {**WING, "adaptation.xdot": "exact"})
    cert = rank_condition_certificate(design, ma.simulate(design))
    assert cert.verified and cert.rank_condition and cert.bound_holds
    assert cert.lambda_min_cvxpy == pytest.approx(cert.lambda_min, rel=1e-5)
    assert cert.measured_rate >= cert.guaranteed_rate > 0


def test_direct_form_mu_rate_is_the_gradient_of_the_stack_error() -> None:
    """post_step's mu step is forward Euler of mu_dot = gamma_c gamma_mu sum_j y_j eps_j with
    eps_j = u_j + w^T omega_j - mu y_j, computed here from the stack's rows in numpy."""
    from mrac_analysis.laws.concurrent import ConcurrentLearning
    from mrac_analysis.laws.concurrent_kernels import H_MU, P_DIRECT, P_MODEL, P_N

    rng = np.random.default_rng(4)
    n, p = 2, 3
    law = ConcurrentLearning(stack_size=4, gamma_c=0.5, gamma_mu=2.0)
    law._direct = (1.0, 2.0, p - 1)  # b^+ bm, Lambda, index of -r
    law._model = (np.zeros(n * n), np.array([0.0, 1.0]), np.zeros(p))
    layout = law.layout(n, p)
    params = law.pack(p)
    assert params[P_DIRECT] == 1.0 and params[P_N] == n and params.shape[0] == P_MODEL + 9 + 4
    state = law.initial_state(n, p)
    omega, y, u = rng.normal(size=(4, p)), rng.normal(size=4), rng.normal(size=4)
    psi = np.hstack([omega, -y[:, None]])
    state[H_COUNT] = 4
    state[layout.s : layout.v] = (psi.T @ psi).reshape(-1)
    state[layout.v : layout.last] = psi.T @ (-u)
    state[H_MU] = 0.2
    w = rng.normal(size=p)
    eps = u + omega @ w - 0.2 * y
    expected = 0.2 + 0.01 * 0.5 * 2.0 * float(y @ eps)
    ctx = law_context(w, np.zeros(p), np.zeros(n), 0.0, np.eye(p), params, state=state, step=0.01)
    law.post_step(ctx)
    assert state[H_MU] == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize(
    "extra",
    [
        {
            "simulation.method": "sampled",
            "simulation.sample_period": 0.01,
            "adaptation.gamma_c": 0.1,
        },
        {"uncertainty.noise": {"std": [1e-4, 1e-4], "seed": 3}},
        {"uncertainty.noise": {"std": [1e-3, 1e-3], "seed": 3}},
    ],
    ids=["sampled", "noise-1e-4", "noise-1e-3"],
)
def test_direct_form_in_the_sampled_loop_and_under_noise(wing: ma.Design, extra) -> None:
    """The direct form degrades gracefully: ||w - w*|| ends below 0.05 (measured 0.012-0.019,
    against 1.15 for the gradient law in each setting) and mu within 2 % of 1/Lambda (measured
    within 1.5 %)."""
    design = design_with(wing, {**WING, **extra})
    run = ma.simulate(design)
    assert run.metrics().final_parameter_error <= 0.05
    hist = stack_history(design, run)
    assert hist.mu is not None and hist.mu[-1] == pytest.approx(1.0 / 3.0, rel=0.02)


KNOWN_H = """
name = "lesson-known-h"
title = "The lesson's plant with a known matched term"
[plant]
states = ["x1", "x2"]
inputs = ["u"]
parameters = { theta1 = 1.2, theta2 = -0.4 }
equations = ["x2", "theta1*sin(x1) + theta2*x1*x2 + u + 0.5*x1**2 + cos(x2)"]
initial_state = [0.8, -0.3]
[reference_model]
A = [[0, 1], [-4, -3]]
B = [[0], [4]]
[command]
r = "0.8*sin(0.7*t) + 0.35*sin(1.9*t)"
[adaptation]
law = "concurrent-learning"
gamma = [8, 8]
[simulation]
dt = 0.001
t_final = 20.0
"""


def test_a_known_term_h_enters_the_recorded_model_error(tmp_path: Path) -> None:
    """With h(x) = 0.5 x1^2 + cos(x2) known, Delta_j = b^+ (xdot_j - A x_j - b u_j - b h_j):
    the oracle's rows satisfy phi_j^T theta = Delta_j to rounding (the stack saw h: without
    it the residual would be |h_j| ~ 1), estimated derivatives to the smoother's error, and
    the estimate converges as on the lesson (the control cancels h): final ||thetatilde|| at
    least 1000x below the gradient law's (measured 1.87e-5 against 0.216)."""
    path = tmp_path / "known-h.toml"
    path.write_text(KNOWN_H)
    design = ma.load_scenario(str(path))
    assert str(design.plant.h) == "0.5*x1**2 + cos(x2)"
    oracle = design_with(design, {"adaptation.xdot": "exact"})
    stack = stack_history(oracle, ma.simulate(oracle)).stack
    assert np.max(np.abs(stack.phi @ oracle.plant.theta - stack.delta)) <= 1e-12
    run = ma.simulate(design)
    stack = stack_history(design, run).stack
    assert np.max(np.abs(stack.phi @ design.plant.theta - stack.delta)) <= 1e-3
    gradient = ma.simulate(design_with(design, {"adaptation.law": "gradient"})).metrics()
    assert run.metrics().final_parameter_error * 1000.0 <= gradient.final_parameter_error


def test_refuses_several_inputs_by_name() -> None:
    with pytest.raises(ScenarioError, match=r"concurrent-learning.*one input.*2 inputs \(da, dr\)"):
        design_with(ma.load_scenario("aircraft-lateral-direct"), LAW)


def test_projection_option_keeps_the_ball(lesson: ma.Design) -> None:
    design = design_with(lesson, {**LAW, "adaptation.bound": 1.0})
    run = ma.simulate(design)
    assert np.max(np.linalg.norm(run.theta_hat, axis=1)) <= 1.0 + 1e-12


def test_sampled_loop_runs_and_converges(lesson: ma.Design) -> None:
    design = design_with(
        lesson, {**LAW, **ZERO, "simulation.method": "sampled", "simulation.sample_period": 0.01}
    )
    run = ma.simulate(design)
    assert run.metrics().final_parameter_error < 0.05
    assert stack_history(design, run).stack.lambda_min > 0
