"""The actuator between the saturated control and the plant: delay, lag and input gain.

The kernel (``K_ACTUATOR``) against an integrator written here from the lesson's equations
(``scipy.integrate.solve_ivp``, the delay by the method of steps), the neutral settings
reproducing the kernel without the actuator path bit for bit (one and several inputs, RK4 and
sampled), and the scenario keys' refusals.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import mrac_analysis as ma
from mrac_analysis.exceptions import ScenarioError
from mrac_analysis.margins import Probe
from mrac_analysis.scenario import design_with
from mrac_analysis.simulation.codegen import load_kernel, model_source
from mrac_analysis.simulation.inputs import kernel_inputs
from mrac_analysis.simulation.kernels import kernel_structure
from mrac_analysis.simulation.run import run_kernel, run_raw

SHORT = 2.0


def _actuator_kernel(design: ma.Design):
    structure = replace(kernel_structure(design), actuator=True)
    return load_kernel(model_source(design), design.law.name, structure)


def test_default_actuator_compiles_todays_kernel(lesson: ma.Design) -> None:
    assert not lesson.actuator.dynamics
    assert kernel_structure(lesson).actuator is False
    inputs = kernel_inputs(lesson)
    assert (inputs.actuator_dynamics, inputs.delay_steps, inputs.input_gain) == (False, 0, 1.0)
    assert inputs.bandwidth == np.inf
    # gain 1 and delay 0 written out are still no dynamics: the same kernel
    same = design_with(lesson, {"actuator.gain": 1.0, "actuator.delay": 0.0})
    assert kernel_structure(same) == kernel_structure(lesson)


@pytest.mark.parametrize(
    ("scenario", "changes"),
    [
        ("lesson-18-2", {}),
        ("lesson-18-2", {"simulation.method": "sampled", "simulation.sample_period": 0.01}),
        ("aircraft-lateral-direct", {}),
        (
            "aircraft-lateral-direct",
            {"simulation.method": "sampled", "simulation.sample_period": 0.01},
        ),
    ],
)
def test_neutral_actuator_reproduces_the_run_exactly(scenario: str, changes: dict) -> None:
    """Delay 0, gain 1 and no lag through the K_ACTUATOR kernel: every recorded number equal
    to the kernel without the actuator path (the plant receives 1.0 * u)."""
    design = ma.load_scenario(scenario)
    design = design_with(design, {"simulation.t_final": SHORT, **changes})
    plain = run_raw(design)
    inputs = replace(kernel_inputs(design), actuator_dynamics=True)
    through = run_kernel(_actuator_kernel(design), inputs)
    assert plain.ok and through.ok
    assert np.array_equal(plain.z, through.z)
    assert np.array_equal(plain.aux, through.aux)
    assert np.array_equal(plain.metrics, through.metrics)


def test_structure_mismatch_is_refused(lesson: ma.Design) -> None:
    inputs = kernel_inputs(lesson)  # actuator_dynamics False
    with pytest.raises(ValueError, match="actuator=True"):
        run_kernel(_actuator_kernel(lesson), inputs)


# --- the lesson's loop written here, integrated by solve_ivp -------------------------------


def _lesson_loop(design: ma.Design):
    """The lesson's closed loop from its equations (x1' = x2, x2' = theta1 sin x1 + theta2 x1 x2
    + u; u = kx^T x + kr r - thetahat^T phi, phi = [sin x1, x1 x2]; thetahat' = Gamma phi
    e^T P b), independent of the generated kernel."""
    theta = np.array([1.2, -0.4])
    Am = np.asarray(design.reference.Am)
    bm = np.asarray(design.reference.bm)
    kx = np.asarray(design.gains.kx)
    kr = float(design.gains.kr)
    Pb = np.asarray(design.P) @ np.array([0.0, 1.0])
    gamma = np.asarray(design.gamma)

    def r(t: float) -> float:
        return 0.8 * np.sin(0.7 * t) + 0.35 * np.sin(1.9 * t)

    def control(t: float, z: np.ndarray) -> float:
        x, theta_hat = z[:2], z[4:6]
        phi = np.array([np.sin(x[0]), x[0] * x[1]])
        return float(kx @ x + kr * r(t) - theta_hat @ phi)

    def rhs(t: float, z: np.ndarray, u_plant: float) -> np.ndarray:
        x, xm = z[:2], z[2:4]
        phi = np.array([np.sin(x[0]), x[0] * x[1]])
        dx = np.array([x[1], theta @ phi + u_plant])
        dxm = Am @ xm + bm * r(t)
        sigma = float((x - xm) @ Pb)
        return np.concatenate([dx, dxm, gamma @ phi * sigma])

    z0 = np.concatenate([design.initial_state, design.reference.initial_state, [0.0, 0.0]])
    return z0, control, rhs


def _reference(design: ma.Design, *, delay: float, bandwidth: float, gain: float) -> np.ndarray:
    """[x, xm, thetahat] at t_final: the state with the lag ua' = wa (u(t - delay) - ua),
    ua(0) = 0, u = 0 before t = delay, the plant fed gain * ua; solve_ivp (DOP853, rtol 1e-11)
    segment by segment over [j delay, (j + 1) delay], u(t - delay) from the previous segment's
    dense output (the method of steps)."""
    z0, control, rhs = _lesson_loop(design)
    t_final = design.simulation.t_final

    def augmented(previous):
        def f(t: float, y: np.ndarray) -> np.ndarray:
            past = t - delay
            u = 0.0 if previous is None or past < 0 else control(past, previous(past))
            ua = y[6]
            return np.concatenate([rhs(t, y[:6], gain * ua), [bandwidth * (u - ua)]])

        return f

    y = np.concatenate([z0, [0.0]])
    start, previous = 0.0, None
    while start < t_final - 1e-12:
        stop = min(start + delay, t_final)
        sol = solve_ivp(
            augmented(previous), (start, stop), y, method="DOP853", rtol=1e-11, atol=1e-13,
            dense_output=True,
        )  # fmt: skip
        assert sol.success
        old = previous
        dense = sol.sol

        def previous(t: float, dense=dense, old=old, start=start) -> np.ndarray:
            return dense(t)[:6] if t >= start or old is None else old(t)

        y, start = sol.y[:, -1], stop
    return y[:6]


def test_delay_lag_and_gain_against_an_independent_integrator(lesson: ma.Design) -> None:
    """Delay 50 steps, lag 20 rad/s and gain 1.5: the kernel's final state within 1e-9 of
    solve_ivp's (RK4 at dt = 1e-3 reads the delayed control at the stage values of 50 steps
    earlier; measured 3e-12, the tolerance leaves room for other platforms' libm)."""
    design = design_with(lesson, {"simulation.t_final": SHORT})
    changes = {"actuator.delay": 0.05, "actuator.bandwidth": 20.0, "actuator.gain": 1.5}
    delayed = design_with(design, changes)
    assert delayed.actuator.dynamics and kernel_inputs(delayed).delay_steps == 50
    run = ma.simulate(delayed)
    expected = _reference(design, delay=0.05, bandwidth=20.0, gain=1.5)
    got = np.concatenate([run.x[-1], run.xm[-1], run.theta_hat[-1]])
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)
    # and the perturbation matters: far from the unperturbed run
    plain = ma.simulate(design)
    assert np.max(np.abs(plain.x[-1] - run.x[-1])) > 1e-3


def test_lag_alone_against_an_independent_integrator(lesson: ma.Design) -> None:
    """No delay (u arrives at once, per RK4 stage), lag 5 rad/s, gain 0.7: within 1e-9."""
    design = design_with(lesson, {"simulation.t_final": SHORT})
    z0, control, rhs = _lesson_loop(design)

    def f(t: float, y: np.ndarray) -> np.ndarray:
        ua = y[6]
        return np.concatenate([rhs(t, y[:6], 0.7 * ua), [5.0 * (control(t, y[:6]) - ua)]])

    sol = solve_ivp(f, (0, SHORT), np.concatenate([z0, [0.0]]), method="DOP853", rtol=1e-12,
                    atol=1e-14)  # fmt: skip
    run = ma.simulate(design_with(design, {"actuator.bandwidth": 5.0, "actuator.gain": 0.7}))
    got = np.concatenate([run.x[-1], run.xm[-1], run.theta_hat[-1]])
    np.testing.assert_allclose(got, sol.y[:6, -1], rtol=0, atol=1e-9)


def test_scenario_keys_and_probe_agree(lesson: ma.Design) -> None:
    """A delay set in the scenario and the same delay given to a probe: the same peak ||e||."""
    design = design_with(lesson, {"simulation.t_final": SHORT})
    delayed = design_with(design, {"actuator.delay": 0.1})
    via_scenario = ma.simulate(delayed).metrics().peak_tracking_error
    via_probe = Probe(design).run(delay_steps=100).peak_error
    assert via_scenario == via_probe


def test_several_inputs_see_the_delay() -> None:
    """Two inputs, a delay of 30 steps: nothing reaches the plant before t = 30 dt (whatever
    the input gain, the first 31 samples of x are the same), though the controller commands a
    nonzero u from the start; later the gain matters."""
    design = design_with(ma.load_scenario("aircraft-lateral-direct"), {"simulation.t_final": 1.0})
    delay = 30 * design.simulation.dt
    one = ma.simulate(design_with(design, {"actuator.delay": delay}))
    other = ma.simulate(design_with(design, {"actuator.delay": delay, "actuator.gain": 5.0}))
    assert np.abs(one.u[:30]).max() > 1e-3
    assert np.array_equal(one.x[:31], other.x[:31])
    assert np.abs(one.x[60] - other.x[60]).max() > 1e-6
    plain = ma.simulate(design)
    assert np.abs(plain.x[10] - one.x[10]).max() > 0


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"actuator.delay": 0.0015}, r"actuator\.delay: 0\.0015 s is not a multiple of"),
        ({"actuator.delay": -0.01}, r"actuator\.delay: must be >= 0"),
        ({"actuator.delay": 30.0}, r"actuator\.delay: 30 s is longer than simulation\.t_final"),
        ({"actuator.bandwidth": 0.0}, r"actuator\.bandwidth: must be > 0"),
        ({"actuator.bandwidth": 5000.0}, r"actuator\.bandwidth: .*outside RK4's stability"),
        ({"actuator.gain": -1.0}, r"actuator\.gain: must be > 0"),
        ({"actuator.gain": "two"}, r"actuator\.gain: expected a number"),
        ({"actuator.dealy": 0.01}, r"did you mean 'delay'"),
    ],
)
def test_refusals_name_the_key(lesson: ma.Design, changes: dict, message: str) -> None:
    with pytest.raises(ScenarioError, match=message):
        design_with(lesson, changes)
